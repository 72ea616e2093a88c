"""Progress output: tqdm bars on a terminal, one log line per 10 % elsewhere, nothing with -q."""

import logging

import pytest

from flume import progress as prog


@pytest.fixture
def fast_clock(monkeypatch):
    """Every step counts as long (no quiet start), so the 10 % lines are all logged."""
    monkeypatch.setattr(prog, "QUIET_FOR_S", 0.0)
    monkeypatch.setattr(prog, "LONG_STEP_S", 0.0)


def test_log_lines_every_ten_percent(caplog, fast_clock):
    prog.show_progress_lines(True)
    with caplog.at_level(logging.INFO, logger="flume.progress"):
        out = list(prog.progress_bar(range(1000), 1000, True, "track", terminal=False))
    assert out == list(range(1000))
    lines = [r.getMessage() for r in caplog.records if r.name == "flume.progress"]
    assert len(lines) == 10  # 10 % ... 90 %, and the final line
    assert lines[0].startswith("track: 10 % (100/1000 frames), ") and "frames/s" in lines[0]
    assert "left" in lines[0] and "done in" in lines[-1]


def test_rounded_steps_give_nine_marks_and_the_end(caplog, fast_clock):
    """883 pairs in steps of 88: the 10th step (880) is not a mark; 9 marks and the end."""
    prog.show_progress_lines(True)
    with caplog.at_level(logging.INFO, logger="flume.progress"):
        bar = prog.progress_bar(None, 883, True, "velocity", unit="pair", terminal=False)
        for _ in range(883):
            bar.update(1)
        bar.close()
    lines = [r.getMessage() for r in caplog.records if r.name == "flume.progress"]
    assert len(lines) == 10 and lines[-2].startswith("velocity: 90 %") and "done" in lines[-1]


def test_short_step_logs_only_its_end(caplog):
    prog.show_progress_lines(True)
    with caplog.at_level(logging.INFO, logger="flume.progress"):
        bar = prog.progress_bar(None, 50, True, "velocity", unit="pair", terminal=False)
        for _ in range(50):
            bar.update(1)
        bar.close()
        bar.close()
    lines = [r.getMessage() for r in caplog.records if r.name == "flume.progress"]
    assert len(lines) == 1 and lines[0].startswith("velocity: 100 % (50/50 pairs)")


def test_terminal_gets_tqdm_and_disabled_gets_nothing(capsys, caplog):
    from tqdm.auto import tqdm

    bar = prog.progress_bar(range(3), 3, True, "lines", terminal=True)
    assert isinstance(bar, tqdm)
    assert list(bar) == [0, 1, 2]
    with caplog.at_level(logging.INFO, logger="flume.progress"):
        assert list(prog.progress_bar(range(3), 3, False, "lines")) == [0, 1, 2]
    assert not [r for r in caplog.records if r.name == "flume.progress"]
    assert prog.on_terminal(object()) is False  # a stream without isatty


def test_quiet_silences_the_lines(caplog, fast_clock):
    prog.show_progress_lines(False)
    try:
        with caplog.at_level(logging.DEBUG):
            list(prog.progress_bar(range(100), 100, True, "track", terminal=False))
        assert not [r for r in caplog.records if r.name == "flume.progress"]
    finally:
        prog.show_progress_lines(True)


def test_a_step_projected_short_logs_its_end_only(caplog, monkeypatch):
    """Past the quiet start, a step whose rate says it ends within LONG_STEP_S logs no mark."""
    monkeypatch.setattr(prog, "QUIET_FOR_S", 0.0)
    prog.show_progress_lines(True)
    with caplog.at_level(logging.INFO, logger="flume.progress"):
        list(prog.progress_bar(range(1000), 1000, True, "lines", terminal=False))
    lines = [r.getMessage() for r in caplog.records if r.name == "flume.progress"]
    assert len(lines) == 1 and "done in" in lines[0]
