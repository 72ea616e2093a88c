"""Long unattended runs: SIGTERM during a stage ends it cleanly, the same command resumes, the
result is that of an uninterrupted run; a run with other settings is refused, naming them; an
unreadable frame is a gap with ``bad_frames = "skip"``."""

from __future__ import annotations

import hashlib
import importlib.util
import logging
import os
import signal
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _compare_runs():
    spec = importlib.util.spec_from_file_location(
        "compare_runs", ROOT / "benchmarks" / "compare_runs.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def short_recording(tmp_path_factory):
    """48 frames of the demo configuration, with the demo's statistics settings."""
    import data_synthetic
    from flume.pipeline import DEMO_PRESET, demo_stats_settings

    root = tmp_path_factory.mktemp("resume")
    p = data_synthetic.preset(DEMO_PRESET, n_frames=48, seed=3)
    toml = data_synthetic.write_recording(p, root / "rec", fmt="png", progress=False)
    with open(toml, "a", encoding="utf-8") as fh:
        fh.write(demo_stats_settings(p.fps))
    return root, Path(toml)


@pytest.fixture(scope="module")
def reference_run(short_recording):
    """The uninterrupted ``process`` of the short recording."""
    from flume import pipeline

    root, toml = short_recording
    pipeline.process(toml, root / "reference", progress=False)
    return root / "reference"


@pytest.mark.slow
def test_sigterm_during_velocity_then_the_same_command_resumes(
    short_recording, reference_run, monkeypatch, caplog
):
    from flume import pipeline
    from flume.io import FrameSequence
    from flume.stages import STAGES

    root, toml = short_recording
    reference = reference_run

    # SIGTERM (a batch system's wall time) a few frames into the velocity stage
    in_velocity = {"on": False}
    original_run = STAGES["velocity"].run
    original_iter = FrameSequence.iter_frames

    def velocity_run(*args, **kwargs):
        in_velocity["on"] = True
        try:
            return original_run(*args, **kwargs)
        finally:
            in_velocity["on"] = False

    def iter_frames(self, *args, **kwargs):
        for k, item in enumerate(original_iter(self, *args, **kwargs)):
            if in_velocity["on"] and k == 5:
                os.kill(os.getpid(), signal.SIGTERM)
            yield item

    monkeypatch.setattr(STAGES["velocity"], "run", velocity_run)
    monkeypatch.setattr(FrameSequence, "iter_frames", iter_frames)
    run = root / "run"
    with pytest.raises(pipeline.StageInterrupted) as info:
        pipeline.process(toml, run, progress=False)
    message = info.value.args[0]
    assert "SIGTERM during the velocity stage" in message
    assert "Finished: lines, track" in message and "again to resume" in message
    assert info.value.signum == signal.SIGTERM
    assert not (run / "velocity_profile.csv").exists()
    assert not list(run.glob(".*.part"))  # no half file
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handler is given back
    monkeypatch.undo()

    def state(name: str) -> tuple[int, str]:
        """Modification time and content hash: a file rewritten with the same bytes changes
        the first, one rewritten in the same nanosecond the second."""
        path = run / name
        return path.stat().st_mtime_ns, hashlib.sha256(path.read_bytes()).hexdigest()

    finished = ("lines.json", "tracks.csv", "intruder.csv")
    kept = {f: state(f) for f in finished}
    # the finished stages' files are the uninterrupted run's (the interruption damaged none)
    for f in finished:
        assert (run / f).read_bytes() == (reference / f).read_bytes()
    calls = []
    for name in ("lines", "track"):
        monkeypatch.setattr(STAGES[name], "run", lambda *a, _n=name, **k: calls.append(_n) or {})
    with caplog.at_level(logging.INFO):
        pipeline.process(toml, run, progress=False)  # the same command again
    assert calls == []  # lines and track not recomputed
    assert {f: state(f) for f in kept} == kept
    said = caplog.text
    assert "lines kept (finished" in said and "track kept (finished" in said
    assert "velocity kept" not in said  # the interrupted stage ran again
    assert (run / "velocity_profile.csv").exists() and (run / "report.html").exists()
    # every CSV and JSON value equals the uninterrupted run's (compare_runs exits 1 otherwise)
    assert _compare_runs().main([str(reference), str(run)]) == 0


def test_other_settings_are_refused_naming_them(tmp_path, write_experiment):
    from flume import pipeline
    from flume.config import load_experiment
    from flume.rundir import OutputExistsError, RunDir

    exp = load_experiment(write_experiment())
    run = RunDir(tmp_path / "run")
    run.write_json("lines.json", {"h_w_mm": 11.0})
    other = load_experiment(write_experiment(extra="[processing.lines]\nn_frames = 77\n"))
    run.record_stage("lines", {}, other)
    with pytest.raises(
        OutputExistsError,
        match=r"lines were run with other settings.*"
        r"processing\.lines\.n_frames: 77 -> \d+.*--force",
    ):
        pipeline.process(exp, run.path, progress=False)
    # the same settings: the finished stage is kept
    run.record_stage("lines", {}, exp)
    assert pipeline._finished_stages(run, exp, force=False) == {
        "lines": run.read_json("settings.json")["stages"]["lines"]["finished_at"]
    }
    assert pipeline._finished_stages(run, exp, force=True) == {}


@pytest.mark.slow
def test_one_truncated_frame_skipped_as_a_gap(short_recording, reference_run):
    """A copy of the recording with frame 20 truncated: with the default policy the run fails
    naming the frame; with ``bad_frames = "skip"`` it gives the intact run's trajectory and
    u(z) within the noise of one frame, and names the frame in settings, summary and report."""
    import shutil

    import numpy as np
    import pandas as pd

    from flume import pipeline

    root, toml = short_recording
    bad = root / "damaged"
    shutil.copytree(toml.parent, bad)
    frame = sorted((bad / "frames").iterdir())[20]
    frame.write_bytes(frame.read_bytes()[:100])
    summary = pipeline.process(bad / toml.name, root / "fail", progress=False)
    assert not summary["finished"] and frame.name in summary["stage_errors"]["lines"]
    text = (bad / toml.name).read_text()
    (bad / toml.name).write_text(
        text.replace("[recording]\n", '[recording]\nbad_frames = "skip"\n')
    )
    summary = pipeline.process(bad / toml.name, root / "skip", progress=False)
    assert summary["finished"], summary["stage_errors"]
    assert summary["bad_frames"]["frames"] == [20] and summary["bad_frames"]["count"] == 1
    settings = pd.read_json(root / "skip" / "settings.json", typ="series")
    assert "20" in settings["bad_frames"]["reasons"] and frame.name in str(settings["bad_frames"])
    assert "unreadable frame(s) left out" in (root / "skip" / "report.html").read_text()
    ref = pd.read_csv(reference_run / "intruder.csv")
    got = pd.read_csv(root / "skip" / "intruder.csv")
    assert 20 not in set(got["frame"]) and len(got) >= len(ref) - 1  # bridged, not lost
    both = ref.merge(got, on="frame", suffixes=("", "_skip"))
    assert np.abs(both["z_mm"] - both["z_mm_skip"]).max() < 0.05
    u_ref = pd.read_csv(reference_run / "velocity_profile.csv")
    u_bad = pd.read_csv(root / "skip" / "velocity_profile.csv")
    assert len(u_ref) == len(u_bad)
    # two of the ~47 pairs per gap left out: u(z) within a few per cent of its surface value
    u_scale = float(u_ref["u_m_s"].abs().max())
    assert np.nanmax(np.abs(u_ref["u_m_s"] - u_bad["u_m_s"])) < 0.05 * u_scale


@pytest.mark.slow
def test_200_frames_with_frame_100_truncated_give_the_intact_statistics(tmp_path):
    """``benchmarks/bench_bad_frames.py``: 200 frames, frame 100 truncated. The default policy
    fails naming the frame; ``skip`` finishes, names it in settings, summary and report, and
    gives the intact run's tan(alpha) within its standard error, the same t_end and u(z) within
    the noise of one frame."""
    spec = importlib.util.spec_from_file_location(
        "bench_bad_frames", ROOT / "benchmarks" / "bench_bad_frames.py"
    )
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    r = bench.compare(200, 100, 0, tmp_path)
    assert r["intact_finished"] and r["default_policy_failed"] and r["default_error_names_frame"]
    assert r["skip_finished"] and not r["skip_errors"]
    assert r["bad_frames_summary"]["frames"] == [100]
    assert r["named_in_settings"] and r["named_in_report"]
    assert not r["bad_frame_has_position"] and r["max_dz_mm"] < 0.05
    assert r["tan_alpha_intact"] is not None and r["tan_alpha_diff_in_se"] < 1.0
    assert r["t_end_s_skip"] == pytest.approx(r["t_end_s_intact"], abs=1.0 / 260.0)
    assert r["max_du_m_s"] < 0.01 * r["u_surface_m_s"]
