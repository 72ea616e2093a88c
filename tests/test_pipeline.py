"""The whole toolkit end to end: ``flume demo`` (render, process every stage, run the model)."""

import json

import pandas as pd
import pytest

from flume.cli import main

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


@pytest.fixture
def demo_result(demo_run):
    return demo_run


@pytest.mark.slow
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
    assert (run / "model" / "prediction.csv").is_file() and result["model"]["slope_dz_dx"] > 0
    # the report, rewritten after the model ran, shows its figures and numbers
    html = (run / "report.html").read_text()
    model = html[html.index("<h2>Intruder model</h2>") :]
    assert "model/figures/model_z_x.png" in model and "model/figures/model_z_t.png" in model
    assert f"{result['model']['slope_dz_dx']:.4g}" in model


@pytest.mark.slow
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


@pytest.mark.slow
def test_process_refuses_to_overwrite_a_finished_run(demo_result, capsys):
    out, _ = demo_result
    status = main(
        ["process", str(out / "recording" / "experiment.toml"), "--out", str(out / "run")]
    )
    assert status == 2
    assert "--force" in capsys.readouterr().err


@pytest.mark.slow
def test_demo_refuses_to_overwrite(demo_result):
    out, _ = demo_result
    assert main(["demo", "--out", str(out), "--frames", "10", "--no-progress"]) == 2


# -- the stage registry and the dependency resolution ---------------------------------------------

STAGE_INTERFACE = (
    "NAME",
    "NEEDS",
    "OUTPUTS",
    "HELP",
    "DESCRIPTION",
    "add_arguments",
    "options_from_args",
    "run",
    "console_summary",
)


def test_every_stage_defines_the_interface_and_its_needs_are_stages():
    from flume.stages import STAGES

    assert list(STAGES) == ["lines", "track", "velocity", "numbers", "stats"]
    for name, stage in STAGES.items():
        missing = [a for a in STAGE_INTERFACE if not hasattr(stage, a)]
        assert not missing, (name, missing)
        assert stage.NAME == name and stage.OUTPUTS
        assert set(stage.NEEDS) <= set(STAGES) - {name}


def test_resolve_orders_the_needs_once():
    from flume.pipeline import resolve
    from flume.stages import STAGES

    assert resolve(["lines"]) == ["lines"]
    assert resolve(["stats"]) == ["lines", "track", "velocity", "stats"]
    assert resolve(["numbers", "track"]) == ["lines", "track", "numbers"]
    assert resolve(STAGES) == list(STAGES)
    with pytest.raises(ValueError, match=r"unknown stage.*trak"):
        resolve(["trak"])


def _numbers_exp(tmp_path):
    from flume.config import experiment_from_dict

    return experiment_from_dict(
        {
            "name": "no-frames",
            "recording": {"source": str(tmp_path / "missing" / "*.png"), "fps": 130.0,
                          "mm_per_px": 0.2},
            "flume": {"width_mm": 15.0, "slope": 0.1},
            "flow": {"water_discharge_l_s": 0.075},
            "grains": {"d_s_mm": 5.0, "d_l_mm": 6.0},
        }
    )  # fmt: skip


def test_run_stage_runs_only_missing_prerequisites(tmp_path):
    from flume.pipeline import run_stage
    from flume.rundir import RunDir
    from flume.stages import numbers

    exp = _numbers_exp(tmp_path)
    # the stage itself never runs another: without lines.json it names the file and its stage
    with pytest.raises(FileNotFoundError, match=r"lines\.json.*lines stage"):
        numbers.run(exp, RunDir(tmp_path / "a"))
    # a given depth needs no lines: the missing recording is not even opened
    out = run_stage(exp, RunDir(tmp_path / "b"), "numbers", water_depth_mm=11.0)
    assert round(out["Re"]) == 8108
    # lines.json present: the lines stage is not run again
    run_dir = RunDir(tmp_path / "c")
    run_dir.write_json("lines.json", {"h_w_mm": 11.0, "h_w_std_mm": None})
    assert round(run_stage(exp, run_dir, "numbers")["Re"]) == 8108
    # lines.json missing: the lines stage runs first, and its error (no frames) is not hidden
    with pytest.raises((FileNotFoundError, ValueError), match="missing"):
        run_stage(exp, RunDir(tmp_path / "d"), "numbers")
    assert not (tmp_path / "d" / "numbers.json").exists()


def test_every_registered_stage_is_a_sub_command_with_its_options(capsys):
    from flume.cli import build_parser
    from flume.stages import STAGES

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == {*STAGES, "process", "demo", "campaign", "settings"}
    args = parser.parse_args(["velocity", "e.toml", "--out", "r", "--gaps", "1,2,4"])
    assert STAGES["velocity"].options_from_args(args) == {"pairs": None, "gaps": [1, 2, 4]}
    with pytest.raises(SystemExit):
        parser.parse_args(["velocity", "e.toml", "--out", "r", "--gaps", "0"])
    assert "expected gaps >= 1" in capsys.readouterr().err


def test_the_stage_table_of_the_architecture_page_matches_the_registry():
    import re
    from pathlib import Path

    from flume.stages import STAGES

    page = (Path(__file__).resolve().parents[1] / "docs" / "architecture.md").read_text()
    rows = dict(re.findall(r"^\| `(\w+)` \| ([^|]+) \| `", page, flags=re.MULTILINE))
    for name, stage in STAGES.items():
        needs = re.sub(r"\(.*?\)", "", rows[name]).replace("–", "")
        assert {n.strip() for n in needs.split(",") if n.strip()} == set(stage.NEEDS), name
        outputs = re.search(rf"^\| `{name}` \| [^|]+ \| ([^|]+) \|", page, flags=re.MULTILINE)
        assert set(re.findall(r"`([^`]+)`", outputs.group(1))) == set(stage.OUTPUTS), name
