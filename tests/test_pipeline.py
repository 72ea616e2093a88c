"""The whole toolkit end to end: ``flume demo`` (render, process every stage, run the model)."""

import json

import pandas as pd
import pytest

from flume.cli import main
from flume.pipeline import demo

RUN_FILES = [
    "settings.json",
    "lines.json",
    "tracks.csv",
    "intruder.csv",
    "velocity_profile.csv",
    "numbers.json",
    "summary.json",
    "report.html",
]


@pytest.fixture(scope="module")
def demo_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    return out, demo(out, n_frames=48, seed=3, progress=False)


def test_demo_writes_every_output_of_the_run_directory(demo_result):
    out, result = demo_result
    run = out / "run"
    for name in RUN_FILES:
        assert (run / name).is_file(), name
    summary = json.loads((run / "summary.json").read_text())
    assert summary["finished"] is True and summary["stage_errors"] == {}
    assert {"lines", "track", "velocity", "numbers", "stats"} <= set(summary["stage_seconds"])
    settings = json.loads((run / "settings.json").read_text())
    assert {"lines", "track", "velocity"} <= set(settings["stages"])
    assert settings["experiment"]["grains"]["d_l_mm"] > 0
    assert list((run / "figures").glob("*.png")) and list((run / "figures").glob("*.pdf"))
    assert (run / "model" / "prediction.csv").is_file() and result["model_status"] == 0


def test_demo_measures_the_truth(demo_result):
    out, result = demo_result
    assert result["intruder_frames_found"] == result["frames"] == 48
    assert result["intruder_median_error_px"] < 0.15
    intruder = pd.read_csv(out / "run" / "intruder.csv")
    truth = pd.read_csv(out / "recording" / "truth" / "intruder.csv")
    merged = intruder.merge(truth, on="frame", suffixes=("", "_true"))
    # physical coordinates follow the truth's convention (z up, x downstream); without a visible
    # flume bottom z is measured from the detected bed line, itself within 0.25 d_s of the truth
    d_s_mm = json.loads((out / "run" / "settings.json").read_text())["experiment"]["grains"][
        "d_s_mm"
    ]
    assert (merged.z_mm - merged.z_mm_true).abs().median() < 0.25 * d_s_mm
    assert (merged.x_mm - merged.x_mm_true).abs().median() < 0.05
    assert merged.z_mm.diff().mean() * merged.z_mm_true.diff().mean() >= 0


def test_process_refuses_to_overwrite_a_finished_run(demo_result, capsys):
    out, _ = demo_result
    status = main(
        ["process", str(out / "recording" / "experiment.toml"), "--out", str(out / "run")]
    )
    assert status == 2
    assert "--force" in capsys.readouterr().err


def test_demo_refuses_to_overwrite(demo_result):
    out, _ = demo_result
    assert main(["demo", "--out", str(out), "--frames", "10", "--no-progress"]) == 2
