"""Campaign discovery, resumable parallel processing, aggregation, failures and the report.

The other stages are replaced by a fake ``pipeline.process`` that writes the run directory from a
known trajectory (``tests/test_stats.py`` generator), so the aggregates have an exact ground truth.
The end-to-end campaign on rendered recordings is in ``test_campaign_e2e.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from flume import campaign as C
from flume import pipeline, report
from flume.config import load_experiment
from flume.rundir import RunDir
from flume.stages import stats
from tests.test_stats import H_B, rising_trajectory

# configuration -> (d_s_mm, d_l_mm, tan_alpha, plateau_s per repetition, depth0_mm per repetition,
#                   u_b_mm_s of the synthetic advection)
TRUTH = {
    "Sh1W1r1.7": (5.0, 8.6, 0.30, [10.0, 20.0, 30.0], [9.0, 10.0, 11.0], 20.0),
    "Sh1W1r2.5": (5.0, 12.7, 0.36, [15.0, 25.0, 35.0], [8.0, 10.0, 13.0], 20.0),
    "Sh2W2r3": (2.0, 6.0, 0.40, [5.0, 8.0, 12.0], [5.4, 6.0, 7.6], 5.0),
}

TOML = """name = "{name}"
[recording]
source = "frames"
fps = 130.0
mm_per_px = 0.2
[flume]
width_mm = 15.0
slope = 0.1
[flow]
water_discharge_l_s = 0.075
[grains]
d_s_mm = {d_s}
d_l_mm = {d_l}
"""


def write_campaign(root: Path, *, broken: bool = True, confs=tuple(TRUTH)) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "frames").mkdir(exist_ok=True)
    for conf in confs:
        d_s, d_l, *_rest = TRUTH[conf]
        for rep in (1, 2, 3):
            name = f"{conf}-rep{rep}"
            (root / f"{name}.toml").write_text(TOML.format(name=name, d_s=d_s, d_l=d_l))
    if broken:
        (root / "Sh1W1r9-rep1.toml").write_text("name = 'Sh1W1r9-rep1'\n[recording\nfps = ")
    return root


def fake_process(exp_path, out_dir, *, force=False, progress=True, figures=True):
    """Stand-in for the lead's pipeline: writes the other stages' outputs from the truth."""
    exp = load_experiment(exp_path)
    conf, rep = C.parse_name(exp.name)
    _, _, tan, plateaus, depths, u_b = TRUTH[conf]
    run = RunDir(out_dir)
    if not force and run.exists("summary.json") and run.read_json("summary.json").get("finished"):
        raise FileExistsError(out_dir)
    if force:
        run.write_json("summary.json", {})
    df = rising_trajectory(
        rep,
        plateau_s=plateaus[rep - 1],
        tan_alpha=tan,
        depth0_mm=depths[rep - 1],
        u_b_mm_s=u_b,
        after_s=25.0,
    )
    run.write_csv("intruder.csv", df)
    run.write_json("lines.json", {"h_b_mm": H_B, "h_w_mm": 11.0})
    run.write_json(
        "numbers.json",
        {
            "Shields": 0.13 if conf.startswith("Sh1") else 0.25,
            "Re": 8000.0,
            "Fr": 1.4,
            "Rouse": 4.0,
            "U_w": 0.45,
        },
    )
    run.update_summary(
        {
            "velocity_fit": {"u_b_m_s": 0.02, "lambda_mm": 3.5},
            "inertial_band": {"depth_I_s_0p01_mm": 4.0, "depth_I_s_0p001_mm": 8.0},
        }
    )
    stats.run(exp, run, force=True, figures=figures)
    report.write_run_report(run)
    return run.update_summary({"name": exp.name, "finished": True, "stage_errors": {}})


@pytest.fixture
def fake_pipeline(monkeypatch):
    monkeypatch.setattr(pipeline, "process", fake_process)


@pytest.fixture
def fake_pipeline_no_figures(monkeypatch):
    monkeypatch.setattr(pipeline, "process", lambda *a, **k: fake_process(*a, **k, figures=False))


def test_parse_name():
    assert C.parse_name("Sh1W1r2.5-rep3") == ("Sh1W1r2.5", 3)
    assert C.parse_name("Sh2W2r4.3_rep12") == ("Sh2W2r4.3", 12)
    assert C.parse_name("mybed repetition 2") == ("mybed", 2)
    assert C.parse_configuration("Sh2W2r4.3") == {
        "shields_group": "Sh2",
        "width_group": "W2",
        "r_nominal": 4.3,
    }
    with pytest.raises(ValueError, match=r"Sh1W1r2\.5-rep3"):
        C.parse_name("no repetition here")


def test_discover_reports_broken_and_duplicates(tmp_path):
    root = write_campaign(tmp_path / "camp")
    (root / "dup.toml").write_text(TOML.format(name="Sh2W2r3-rep1", d_s=2.0, d_l=6.0))
    entries = C.discover(root)
    bad = {e.name: e.error for e in entries if e.error}
    assert len(entries) == 11
    assert "Sh1W1r9-rep1" in bad and "TOML" in bad["Sh1W1r9-rep1"]
    assert any("duplicate" in v for v in bad.values())
    with pytest.raises(FileNotFoundError, match="no experiment file"):
        C.discover(tmp_path / "camp" / "frames")


def test_discover_explicit_table(tmp_path):
    root = write_campaign(tmp_path / "camp", broken=False)
    pd.DataFrame(
        {
            "experiment": ["Sh1W1r1.7-rep1.toml", "Sh2W2r3-rep2.toml"],
            "configuration": ["A", "B"],
            "repetition": [7, 8],
        }
    ).to_csv(root / "campaign.csv", index=False)
    entries = C.discover(root)
    assert [(e.configuration, e.repetition) for e in entries] == [("A", 7), ("B", 8)]


def test_aggregate_depth_window_and_slopes():
    df = pd.DataFrame(
        {
            "name": list("abcd"),
            "configuration": ["Sh1W1r2"] * 3 + ["Sh2W2r3"],
            "shields_group": ["Sh1"] * 3 + ["Sh2"],
            "width_group": ["W1"] * 3 + ["W2"],
            "r": [2.0] * 3 + [3.0],
            "W_ds": [3.0] * 4,
            "Shields": [0.13] * 3 + [0.25],
            "tan_alpha": [0.3, 0.4, np.nan, 0.2],
            "tan_alpha_r2": [0.99, 0.95, np.nan, 0.5],
            "initial_depth_ds": [2.0, 2.4, 3.0, 3.0],
            "t_end_s": [100.0, 200.0, 900.0, 50.0],
            "reached_bed_line": [True, True, True, False],
            "depth_window_lo_ds": [np.nan] * 4,
            "depth_window_hi_ds": [np.nan] * 4,
        }
    )
    agg = C.aggregate(df).set_index("configuration")
    a = agg.loc["Sh1W1r2"]
    assert a["n_slopes"] == 2 and a["tan_alpha_mean"] == pytest.approx(0.35)
    assert a["tan_alpha_std"] == pytest.approx(np.std([0.3, 0.4], ddof=1))
    assert a["n_t_end"] == 2 and a["t_end_mean_s"] == 150 and a["t_end_max_s"] == 200
    assert agg.loc["Sh2W2r3", "n_t_end"] == 0  # never reached the bed line
    wide = C.aggregate(df, depth_windows={"Sh1": (1.0, 4.0)}).set_index("configuration")
    assert wide.loc["Sh1W1r2", "t_end_max_s"] == 900
    lin = C.overall_slope(df)
    assert lin["n"] == 2 and lin["tan_alpha_mean"] == pytest.approx(0.35)


def test_campaign_end_to_end_fake_stages(tmp_path, fake_pipeline):
    root = write_campaign(tmp_path / "camp")
    out = tmp_path / "out"
    # jobs=1: the fake stages are patched into this process only (workers are fresh processes);
    # the parallel path runs the real stages in test_campaign_e2e.py
    jobs = 1
    res = C.process_campaign(root, out, jobs=jobs, progress=False)
    # The broken file is named; the nine others are processed.
    assert list(res.failed) == ["Sh1W1r9-rep1"]
    assert len(res.processed) == 9 and len(res.table) == 9
    table = pd.read_csv(out / "campaign.csv").set_index("name")
    for conf, (d_s, d_l, tan, plateaus, depths, _) in TRUTH.items():
        for rep in (1, 2, 3):
            row = table.loc[f"{conf}-rep{rep}"]
            assert row["tan_alpha"] == pytest.approx(tan, rel=0.02)
            assert row["plateau_end_s"] == pytest.approx(plateaus[rep - 1], abs=0.2)
            assert row["initial_depth_ds"] == pytest.approx(depths[rep - 1] / d_s, abs=0.02)
            assert row["r"] == pytest.approx(d_l / d_s)
            assert bool(row["reached_bed_line"])
    agg = pd.read_csv(out / "configurations.csv").set_index("configuration")
    for conf, (d_s, _, tan, _, depths, _) in TRUTH.items():
        assert agg.loc[conf, "tan_alpha_mean"] == pytest.approx(tan, rel=0.02)
        assert agg.loc[conf, "n_slopes"] == 3
        # t_end only over the repetitions in the depth window of the Shields level
        lo, hi = C.DEFAULT_DEPTH_WINDOWS_DS[conf[:3]]
        inside = [f"{conf}-rep{r}" for r in (1, 2, 3) if lo <= depths[r - 1] / d_s <= hi]
        assert agg.loc[conf, "n_t_end"] == len(inside)
        assert inside and (conf == "Sh1W1r1.7" or len(inside) < 3)  # the window selects
        if inside:
            assert agg.loc[conf, "t_end_mean_s"] == pytest.approx(
                table.loc[inside, "t_end_s"].mean()
            )
            assert agg.loc[conf, "t_end_min_s"] == pytest.approx(table.loc[inside, "t_end_s"].min())
    for fig in (
        "campaign_z_t",
        "campaign_z_x",
        "campaign_approach",
        "campaign_t_end",
        "campaign_slope",
        "campaign_linear",
        "campaign_msd",
    ):
        assert (out / "figures" / f"{fig}.png").stat().st_size > 5000
        assert (out / "figures" / f"{fig}.pdf").is_file()
    html = (out / "report.html").read_text()
    assert "Sh1W1r9-rep1" in html and "campaign_t_end.png" in html
    assert "runs/Sh1W1r2.5-rep1/report.html" in html
    assert (out / "runs" / "Sh1W1r2.5-rep1" / "report.html").is_file()
    summ = json.loads((out / "campaign_summary.json").read_text())
    assert summ["linear_trajectories"]["n"] == 9

    # Resumable: a second call processes nothing and keeps every finished run.
    before = (out / "runs" / "Sh2W2r3-rep1" / "summary.json").stat().st_mtime_ns
    res2 = C.process_campaign(root, out, jobs=jobs, progress=False)
    assert res2.processed == [] and len(res2.skipped) == 9 and len(res2.table) == 9
    assert (out / "runs" / "Sh2W2r3-rep1" / "summary.json").stat().st_mtime_ns == before


def test_campaign_cli_exit_status_and_unfinished_redo(tmp_path, fake_pipeline_no_figures, capsys):
    from flume.cli import main

    root = write_campaign(tmp_path / "camp", confs=("Sh1W1r1.7",))
    out = tmp_path / "out"
    # a half-done run (not finished) is redone; a finished one is kept
    half = RunDir(out / "runs" / "Sh1W1r1.7-rep1")
    half.write_json("summary.json", {"finished": False})
    status = main(
        [
            "campaign",
            str(root),
            "--out",
            str(out),
            "-j",
            "1",
            "--no-progress",
            "--depth-window",
            "Sh1=1.0:3.0",
        ]
    )
    text = capsys.readouterr().out
    assert status == 1
    assert "Sh1W1r9-rep1" in text and "FAILED" in text
    assert json.loads((half.path / "summary.json").read_text())["finished"] is True
    summ = json.loads((out / "campaign_summary.json").read_text())
    assert summ["depth_windows_ds"]["Sh1"] == [1.0, 3.0]
    (root / "Sh1W1r9-rep1.toml").unlink()
    assert main(["campaign", str(root), "--out", str(out), "--no-progress"]) == 0


def test_failing_recording_does_not_stop_others(tmp_path, monkeypatch):
    def flaky(exp_path, out_dir, **kw):
        if "r1.7-rep2" in str(exp_path):
            raise RuntimeError("intruder not found in frame 17")
        return fake_process(exp_path, out_dir, figures=False, **kw)

    monkeypatch.setattr(pipeline, "process", flaky)
    root = write_campaign(tmp_path / "camp", broken=False, confs=("Sh1W1r1.7",))
    res = C.process_campaign(root, tmp_path / "out", jobs=1, progress=False)
    assert list(res.failed) == ["Sh1W1r1.7-rep2"]
    assert "frame 17" in res.failed["Sh1W1r1.7-rep2"]
    assert len(res.table) == 2


def test_dask_missing_message(tmp_path, fake_pipeline, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_dask(name, *a, **kw):
        if name.startswith("dask"):
            raise ImportError("no dask")
        return real_import(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    root = write_campaign(tmp_path / "camp", broken=False, confs=("Sh2W2r3",))
    with pytest.raises(ImportError, match=r"pip install \.\[dask\]"):
        C.process_campaign(root, tmp_path / "out", scheduler="tcp://127.0.0.1:1", progress=False)
