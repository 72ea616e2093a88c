"""report.html for a run and a campaign: content, relative links, rendering in headless Chromium."""

from __future__ import annotations

import importlib.util
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from flume import report
from flume.plots import FIGURES
from flume.rundir import RunDir
from flume.stages import stats
from tests.test_stats import H_B, make_exp, rising_trajectory

ROOT = Path(__file__).resolve().parents[1]


def make_run(tmp_path) -> RunDir:
    run = RunDir(tmp_path / "run")
    run.write_csv("intruder.csv", rising_trajectory(3, plateau_s=10.0, after_s=20.0))
    run.write_json("lines.json", {"h_b_mm": H_B, "h_w_mm": 11.0})
    run.write_json("numbers.json", {"Shields": 0.13, "Re": 8100.0, "warnings": ["<b>demo</b>"]})
    run.update_summary(
        {
            "name": "Sh1W1r2.5-rep1",
            "finished": True,
            "inertial_band": {"depth_I_s_0p01_mm": 4.0, "depth_I_s_0p001_mm": 8.0},
        }
    )
    stats.run(make_exp(), run)
    return run


def test_run_report_content(tmp_path):
    run = make_run(tmp_path)
    path = report.write_run_report(run)
    html = path.read_text()
    assert html.startswith("<!DOCTYPE html>")
    assert "Sh1W1r2.5-rep1" in html and "tan(alpha)" in html
    assert "&lt;b&gt;demo&lt;/b&gt;" in html  # escaped, never injected
    srcs = re.findall(r"<img src='([^']+)'", html)
    assert "figures/stats_z_t.png" in srcs and len(srcs) == 4
    assert all((run.path / s).is_file() for s in srcs)  # relative links that resolve
    assert "http://" not in html and "https://" not in html  # offline
    assert FIGURES["stats_z_x"][1] in html  # captions from the one registry


def test_every_figure_of_a_run_and_a_campaign_has_a_registered_caption(tmp_path):
    """Figures written by the demo, the real-frame tests and the campaign (file stems) all have
    a caption; numbered overlays name their frame, unregistered stems get none."""
    from flume.plots import caption, figure_stems
    from flume.stages import STAGES

    assert {stage for stage, _ in FIGURES.values()} == set(STAGES) - {"numbers"} | {
        "campaign",
        "model",
    }
    assert figure_stems("track") == ["track_overlay", "trajectory"]
    assert caption("track_overlay_000123").endswith("; frame 123")
    assert caption("velocity_roi") == FIGURES["velocity_roi"][1]
    assert caption("not_a_figure") is None
    run = RunDir(tmp_path / "run")
    for stem in ("track_overlay_000010", "lines_overlay", "stray_plot"):
        (run.figures_dir / f"{stem}.png").write_bytes(b"")
    html = report.write_run_report(run).read_text()
    assert html.index("lines_overlay.png") < html.index("track_overlay_000010.png")
    assert html.index("track_overlay_000010.png") < html.index("stray_plot.png")
    assert caption("track_overlay_000010") in html and ">stray plot<" in html


def _write_model_outputs(folder, *, fit: bool) -> None:
    (folder / "figures").mkdir(parents=True)
    for stem in ("model_z_x", "model_z_t", *(("fit_z_x",) if fit else ())):
        (folder / "figures" / f"{stem}.png").write_bytes(b"")
    RunDir(folder).write_json(
        "prediction.json",
        {
            "parameters": {"closure": "rousseau", "beta": 0.9},
            "slope_dz_dx": 0.3125,
            "duration_s": 41.5,
            "reached_bed_line": True,
            "warnings": ["<i>extrapolated</i>"],
            "inputs": {"start": {"source": "measured"}, "mean_measured_slope_dz_dx": 0.29},
        },
    )
    if fit:
        RunDir(folder).write_json(
            "fit.json",
            {
                "closure": "rousseau",
                "estimates": {"beta": 0.87},
                "stderr": {"beta": 0.04},
                "n_runs": 3,
                "uncertainty_method": "bootstrap",
            },
        )


def test_run_report_shows_the_model_beside_the_measurement(tmp_path):
    run = make_run(tmp_path)
    assert "Intruder model" not in report.write_run_report(run).read_text()
    _write_model_outputs(run.path / "model", fit=True)
    html = report.write_run_report(run).read_text()
    s = run.read_json("summary.json")
    model = html[html.index("<h2>Intruder model</h2>") :]
    row = re.search(r"rise slope dz/dx</th><td>([^<]+)</td><td>([^<]+)</td>", model)
    assert row and row.groups() == (f"{s['tan_alpha']:.4g}", "0.3125")
    row = re.search(r"time to the bed line</th><td>([^<]+)</td><td>([^<]+)</td>", model)
    assert row and row.groups() == (f"{s['segregation_time_s']:.4g}", "41.5")
    assert "&lt;i&gt;extrapolated" in model and "0.87 ± 0.04" in model
    srcs = re.findall(r"<img src='([^']+)'", model)
    assert srcs == [
        "model/figures/model_z_x.png",
        "model/figures/model_z_t.png",
        "model/figures/fit_z_x.png",
    ]
    assert FIGURES["model_z_x"][1] in model


def test_campaign_report_orders_the_chapter_iv_figures_and_shows_a_fit(tmp_path):
    out = tmp_path / "campaign"
    (out / "figures").mkdir(parents=True)
    for stem in ("campaign_z_t", "campaign_linear", "campaign_slope", "campaign_t_end"):
        (out / "figures" / f"{stem}.png").write_bytes(b"")
    html = report.write_campaign_report(out).read_text()
    srcs = re.findall(r"<img src='([^']+)'", html)
    assert [Path(p).stem for p in srcs] == [
        "campaign_t_end",
        "campaign_slope",
        "campaign_linear",
        "campaign_z_t",
    ]
    assert "Intruder model" not in html
    _write_model_outputs(out / "model", fit=True)
    html = report.write_campaign_report(out).read_text()
    assert "Fit of beta (3 repetition(s)" in html and "model/figures/fit_z_x.png" in html


@pytest.mark.skipif(shutil.which("chromium") is None, reason="chromium not installed")
def test_report_renders_in_headless_chromium(tmp_path):
    spec = importlib.util.spec_from_file_location(
        "crr", ROOT / "benchmarks" / "check_report_render.py"
    )
    crr = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(crr)
    run = make_run(tmp_path)
    html = report.write_run_report(run)
    shot = crr.screenshot(html, tmp_path / "shot.png", width=1000, height=1600)
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[0] == 1600 and img.shape[1] == 1000
    # not a blank page: text and figures give many distinct grey levels
    grey = img[..., :3].mean(axis=2)
    assert grey.std() > 0.05 and len(np.unique(np.round(grey, 2))) > 20
