"""The bad-input catalogue: every broken input, run through the command line, fails clearly.

Each case runs ``python -m flume ...`` in-process (:func:`flume.cli.main`) on a copy of one tiny
synthetic recording (320 x 240 px, a few frames) broken in one way, and asserts three things:

1. the exit status (2: error, 1: partial result);
2. a message that names the file, the key or the frame at fault (and says what was expected);
3. that nothing written before is lost or overwritten: every file of the run directory from
   before is byte-for-byte the same afterwards, and no temporary ``.part`` file is left.

``docs/validation.md`` (section "Bad input") prints the message each case checks.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from flume import cli

N_FRAMES = 16
EARLIER = {"name": "an earlier run", "kept": [1, 2, 3]}


# --------------------------------------------------------------------------------------------------
# The recording and the run directory
# --------------------------------------------------------------------------------------------------


def _params(**overrides):
    import data_synthetic as ds

    p = ds.preset("Sh2W2r2.5", n_frames=N_FRAMES, seed=3)
    small = {"width_px": 320, "height_px": 240, "water_row_px": 60.0, "start_x_frac": 0.35}
    return dataclasses.replace(p, **(small | overrides))


def _render(out: Path, **overrides) -> Path:
    import data_synthetic as ds

    ds.write_recording(_params(**overrides), out, fmt="png", progress=False, force=True)
    return out


@pytest.fixture(scope="session")
def tiny(tmp_path_factory) -> Path:
    """One valid recording (frames/ + experiment.toml), rendered once per session."""
    return _render(tmp_path_factory.mktemp("tiny") / "rec")


@pytest.fixture(scope="session")
def tiny_no_intruder(tmp_path_factory) -> Path:
    return _render(tmp_path_factory.mktemp("nointruder") / "rec", intruder=False)


@pytest.fixture
def rec(tiny, tmp_path) -> Path:
    """A private copy of the recording, to break."""
    dst = tmp_path / "rec"
    shutil.copytree(tiny, dst)
    return dst


def _earlier_run(run: Path) -> dict[str, bytes]:
    """A run directory holding results of an earlier run; returns its content."""
    run.mkdir(parents=True, exist_ok=True)
    (run / "summary.json").write_text(json.dumps(EARLIER))
    (run / "notes.txt").write_text("written by hand, must survive\n")
    return _snapshot(run)


def _snapshot(run: Path) -> dict[str, bytes]:
    return {str(p.relative_to(run)): p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()}


def _assert_nothing_lost(run: Path, before: dict[str, bytes]) -> None:
    after = _snapshot(run)
    for name, data in before.items():
        assert name in after, f"{name} was deleted"
        assert after[name] == data, f"{name} was overwritten"
    assert not [n for n in after if n.endswith(".part")], "a temporary file was left behind"


def _run(argv, capsys) -> tuple[int, str]:
    status = cli.main([*map(str, argv), "--no-progress"])
    out = capsys.readouterr()
    return status, out.out + out.err


def _set_toml(toml: Path, pattern: str, repl: str) -> None:
    text = toml.read_text()
    new, n = re.subn(pattern, repl, text, count=1, flags=re.M)
    assert n == 1, f"{pattern!r} not in {toml}"
    toml.write_text(new)


# --------------------------------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------------------------------


def _frame(rec: Path, i: int) -> Path:
    return sorted((rec / "frames").glob("*.png"))[i]


def _empty(rec):
    _frame(rec, 5).write_bytes(b"")
    return _frame(rec, 5).name


def _corrupt(rec):
    _frame(rec, 5).write_bytes(np.random.default_rng(0).bytes(4000))
    return _frame(rec, 5).name


def _truncated(rec):
    f = _frame(rec, 5)
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 3])
    return f.name


def _wrong_size(rec):
    import cv2

    f = _frame(rec, 5)
    cv2.imwrite(str(f), cv2.imread(str(f), cv2.IMREAD_UNCHANGED)[:200, :300])
    return f.name


def _mixed_depth(rec):
    import cv2

    f = _frame(rec, 5)
    img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(f), img.astype(np.uint16) * 257)
    return f.name


def _missing_frame(rec):
    f = _frame(rec, 7)
    f.unlink()
    return f.name


def _missing_folder(rec):
    shutil.rmtree(rec / "frames")
    return "frames"


def _no_frames(rec):
    for f in (rec / "frames").glob("*.png"):
        f.unlink()
    return "holds no image file"


FRAME_CASES = {
    "missing_frame": (_missing_frame, "missing"),
    "missing_folder": (_missing_folder, "does not exist"),
    "no_frames": (_no_frames, "expected the frames"),
    "empty_frame": (_empty, "cannot be read"),
    "corrupt_frame": (_corrupt, "cannot be read"),
    "truncated_frame": (_truncated, "cannot be read"),
    "wrong_size_frame": (_wrong_size, "expected 320x240"),
    "mixed_bit_depth": (_mixed_depth, "16-bit"),
}


@pytest.mark.parametrize("case", list(FRAME_CASES))
def test_broken_frames(case, rec, tmp_path, capsys):
    breaker, expected = FRAME_CASES[case]
    named = breaker(rec)
    run = tmp_path / "run"
    before = _earlier_run(run)
    status, msg = _run(["lines", rec / "experiment.toml", "--out", run], capsys)
    assert status == 2, msg
    assert named in msg and expected in msg, msg
    assert not (run / "lines.json").exists()
    _assert_nothing_lost(run, before)


# --------------------------------------------------------------------------------------------------
# The experiment file
# --------------------------------------------------------------------------------------------------

CONFIG_CASES = {
    # name: (pattern, replacement, words the message must hold)
    "not_toml": (r"^\[flume\]", "[flume", ["not valid TOML"]),
    "wrong_type": (r"^fps = .*$", 'fps = "fast"', ["recording.fps", "must be a number"]),
    "unit_in_value": (r"^fps = .*$", 'fps = "260 Hz"', ["recording.fps", "[frames/s]"]),
    "metres_for_mm": (r"^d_s_mm = .*$", "d_s_mm = 0.002", ["grains.d_s_mm", "px"]),
    "out_of_range": (r"^slope = .*$", "slope = 1.5", ["flume.slope", "out of range"]),
    "negative": (r"^mm_per_px = .*$", "mm_per_px = -0.1", ["recording.mm_per_px", "> 0"]),
    "unknown_key": (r"^fps = ", "fsp = 1\nfps = ", ["recording.fsp", "unknown key"]),
    "missing_key": (r"^fps = .*$", "", ["recording.fps", "missing required key"]),
    "bad_roi": (r"^roi = .*$", "roi = [0, 0, 320]", ["recording.roi"]),
    "roi_outside_frame": (r"^roi = .*$", "roi = [0, 0, 640, 240]", ["ROI", "320x240"]),
    "stats_step": (
        r"\Z",
        "\n[processing.stats]\nposition_step_s = -1.0\n",
        ["processing.stats.position_step_s", "out of range"],
    ),
    "stats_tau_edges": (
        r"\Z",
        "\n[processing.stats]\nmsd_tau_edges_s = [5.0, 0.5]\n",
        ["processing.stats.msd_tau_edges_s", "increasing"],
    ),
    "stats_unknown": (
        r"\Z",
        "\n[processing.stats]\nposition_step = 0.5\n",
        ["processing.stats.position_step", "unknown key"],
    ),
}


@pytest.mark.parametrize("case", list(CONFIG_CASES))
def test_broken_experiment_file(case, rec, tmp_path, capsys):
    pattern, repl, words = CONFIG_CASES[case]
    toml = rec / "experiment.toml"
    _set_toml(toml, pattern, repl)
    run = tmp_path / "run"
    before = _earlier_run(run)
    status, msg = _run(["lines", toml, "--out", run], capsys)
    assert status == 2, msg
    assert "experiment.toml" in msg or "frames" in msg, msg
    for w in words:
        assert w in msg, (w, msg)
    assert not (run / "lines.json").exists()
    _assert_nothing_lost(run, before)


def test_results_are_not_overwritten_without_force(rec, tmp_path, capsys):
    run = tmp_path / "run"
    assert _run(["lines", rec / "experiment.toml", "--out", run], capsys)[0] == 0
    before = _snapshot(run)
    status, msg = _run(["lines", rec / "experiment.toml", "--out", run], capsys)
    assert status == 2 and "lines.json" in msg and "--force" in msg, msg
    _assert_nothing_lost(run, before)
    assert _snapshot(run) == before


def test_missing_experiment_file(tmp_path, capsys):
    status, msg = _run(["lines", tmp_path / "nope.toml", "--out", tmp_path / "run"], capsys)
    assert status == 2 and "nope.toml" in msg and "does not exist" in msg, msg


# --------------------------------------------------------------------------------------------------
# Run directories of another layout, full disk
# --------------------------------------------------------------------------------------------------


def _old_intruder(run: Path):
    (run / "lines.json").write_text(json.dumps({"h_b_mm": 30.0, "h_w_mm": 9.0}))
    (run / "intruder.csv").write_text("frame,t_s,x_px,y_px\n0,0.0,10.0,20.0\n1,0.01,10.1,20.0\n")
    return ["intruder.csv", "x_mm", "z_mm"]


def _summary_not_object(run: Path):
    (run / "lines.json").write_text(json.dumps({"h_b_mm": 30.0, "h_w_mm": 9.0}))
    (run / "intruder.csv").write_text("frame,t_s,x_mm,z_mm\n0,0.0,1.0,20.0\n")
    (run / "summary.json").write_text("[1, 2, 3]\n")
    return ["summary.json", "JSON object"]


def _lines_not_json(run: Path):
    (run / "lines.json").write_text("h_b_mm: 30\n")
    (run / "intruder.csv").write_text("frame,t_s,x_mm,z_mm\n0,0.0,1.0,20.0\n")
    return ["lines.json", "not valid JSON"]


def _lines_without_bed(run: Path):
    (run / "lines.json").write_text(json.dumps({"h_w_mm": 9.0}))
    (run / "intruder.csv").write_text("frame,t_s,x_mm,z_mm\n0,0.0,1.0,20.0\n")
    return ["lines.json", "h_b_mm"]


def _intruder_above_bed(run: Path):
    (run / "lines.json").write_text(json.dumps({"h_b_mm": 30.0, "h_w_mm": 9.0}))
    (run / "intruder.csv").write_text("frame,t_s,x_mm,z_mm\n0,0.0,1.0,31.0\n1,0.01,1.1,31.0\n")
    return ["intruder.csv", "frame 0", "starts at or above the bed line"]


def _intruder_csv_empty(run: Path):
    (run / "lines.json").write_text(json.dumps({"h_b_mm": 30.0, "h_w_mm": 9.0}))
    (run / "intruder.csv").write_text("")
    return ["no intruder found", "ROI [0, 0, 320, 240] px", "intruder.csv"]


RUNDIR_CASES = {
    "intruder_above_bed_line": _intruder_above_bed,
    "intruder_csv_empty": _intruder_csv_empty,
    "older_intruder_columns": _old_intruder,
    "summary_not_an_object": _summary_not_object,
    "lines_not_json": _lines_not_json,
    "lines_without_bed_line": _lines_without_bed,
}


@pytest.mark.parametrize("case", list(RUNDIR_CASES))
def test_run_directory_of_another_layout(case, rec, tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    words = RUNDIR_CASES[case](run)
    # the outputs of the stages stats needs, so that none is run again
    (run / "tracks.csv").write_text("frame,particle,x_px,y_px\n0,0,10.0,20.0\n")
    (run / "velocity_profile.csv").write_text("depth_mm,I_s\n0,0.1\n")
    before = _snapshot(run)
    status, msg = _run(["stats", rec / "experiment.toml", "--out", run], capsys)
    assert status == 2, msg
    for w in words:
        assert w in msg, (w, msg)
    _assert_nothing_lost(run, before)


def test_full_disk_leaves_no_half_file(rec, tmp_path, capsys, monkeypatch):
    """ENOSPC while lines.json is written: a clear error, no partial file, the rest untouched."""
    import flume.rundir

    run = tmp_path / "run"
    before = _earlier_run(run)
    real_fsync = os.fsync

    def full(fd):
        real_fsync(fd)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(flume.rundir.os, "fsync", full)
    status, msg = _run(["lines", rec / "experiment.toml", "--out", run], capsys)
    monkeypatch.undo()
    assert status == 2, msg
    assert "No space left on device" in msg and "lines.json" in msg, msg
    assert not (run / "lines.json").exists()
    _assert_nothing_lost(run, before)


# --------------------------------------------------------------------------------------------------
# Whole runs: no intruder, no water line, no bed, a bed line outside the ROI
# --------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_no_intruder_process(tiny_no_intruder, tmp_path, capsys):
    """Exit 1, one line saying no intruder was found and where, every other stage written."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "notes.txt").write_text("kept\n")
    before = _snapshot(run)
    status, msg = _run(["process", tiny_no_intruder / "experiment.toml", "--out", run], capsys)
    assert status == 1, msg
    lines = [ln for ln in msg.splitlines() if "no intruder" in ln.lower()]
    assert lines, msg
    line = lines[0]
    assert f"{N_FRAMES} frames" in line and "ROI" in line and "frames" in line, line
    for name in ("lines.json", "velocity_profile.csv", "numbers.json", "report.html"):
        assert (run / name).is_file(), name
    summary = json.loads((run / "summary.json").read_text())
    assert summary["finished"] is False and "stats" in summary["stage_errors"]
    assert "cannot convert" not in msg
    _assert_nothing_lost(run, before)


@pytest.mark.slow
def test_intruder_leaving_the_roi_keeps_the_sound_results(tmp_path, capsys, caplog):
    """Carried out of the frame before it rises: a named end, the initial depth kept, warned."""
    rec = _render(tmp_path / "rec", start_x_frac=0.75, intruder_u_m_s=0.2)
    run = tmp_path / "run"
    status, msg = _run(["process", rec / "experiment.toml", "--out", run], capsys)
    assert status == 0, msg
    s = json.loads((run / "summary.json").read_text())
    assert s["end_reason"] == "left_roi" and s["reached_bed_line"] is False
    assert s["initial_depth_ds"] == pytest.approx(2.0, abs=0.1)
    assert s["tan_alpha"] is None
    assert any("left_roi" in w for w in s["stats_warnings"])
    assert "left_roi" in caplog.text  # logged: on the console too


def _uniform_frames(rec: Path):
    import cv2

    for f in (rec / "frames").glob("*.png"):
        cv2.imwrite(str(f), np.full((240, 320), 200, np.uint8))


def _roi_above_bed(rec: Path):
    # rows 0-120 hold only air, water line and water: the bed line (row ~150) is outside
    _set_toml(rec / "experiment.toml", r"^roi = .*$", "roi = [0, 0, 320, 120]")


SCENE_CASES = {
    "no_water_line_no_bed": (_uniform_frames, ["lines"], ["frame 0", "water surface"]),
    "bed_line_outside_roi": (_roi_above_bed, ["lines"], ["no bed", "ROI"]),
}


@pytest.mark.parametrize("case", list(SCENE_CASES))
def test_scene_without_lines(case, rec, tmp_path, capsys):
    breaker, _stages, words = SCENE_CASES[case]
    breaker(rec)
    run = tmp_path / "run"
    before = _earlier_run(run)
    status, msg = _run(["lines", rec / "experiment.toml", "--out", run], capsys)
    assert status == 2, msg
    for w in words:
        assert w in msg, (w, msg)
    _assert_nothing_lost(run, before)


@pytest.mark.slow
def test_no_bed_scene(tmp_path, capsys):
    rec = _render(tmp_path / "rec", bed_area_fraction=0.0, intruder=False)
    run = tmp_path / "run"
    before = _earlier_run(run)
    status, msg = _run(["lines", rec / "experiment.toml", "--out", run], capsys)
    assert status == 2, msg
    assert "bed" in msg, msg
    _assert_nothing_lost(run, before)


# --------------------------------------------------------------------------------------------------
# Campaigns: one broken or interrupted experiment
# --------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_campaign_goes_on_and_resumes(tiny, tmp_path, capsys):
    camp = tmp_path / "campaign"
    for folder, rep in (("good", 1), ("broken", 2)):
        shutil.copytree(tiny, camp / folder)
        _set_toml(camp / folder / "experiment.toml", r"^name = .*$", f'name = "Sh2W2r2.5-rep{rep}"')
    named = _corrupt(camp / "broken")
    out = tmp_path / "out"
    status, msg = _run(["campaign", camp, "--out", out], capsys)
    assert status == 1, msg
    assert "Sh2W2r2.5-rep2" in msg and "FAILED" in msg and named in msg, msg
    good = out / "runs" / "Sh2W2r2.5-rep1" / "summary.json"
    assert json.loads(good.read_text())["finished"] is True
    good_before = good.read_bytes()
    # repaired, the campaign resumes: the broken one is processed, the finished one kept
    shutil.copy(_frame(tiny, 5), _frame(camp / "broken", 5))
    status, msg = _run(["campaign", camp, "--out", out], capsys)
    assert status == 0 and "(1 processed now, 1 finished before)" in msg, msg
    assert good.read_bytes() == good_before
    # an interrupted run (its summary not marked finished) is taken up again
    broken = out / "runs" / "Sh2W2r2.5-rep2" / "summary.json"
    s = json.loads(broken.read_text())
    s["finished"] = False
    broken.write_text(json.dumps(s))
    status, msg = _run(["campaign", camp, "--out", out], capsys)
    assert status == 0 and "(1 processed now, 1 finished before)" in msg, msg
