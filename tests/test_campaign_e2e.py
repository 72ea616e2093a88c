"""A synthetic campaign (3 configurations x 3 repetitions) rendered and processed by one command.

Every stage is real (lines, track, velocity, numbers, stats, report); the aggregates are checked
against the ground truth the renderer wrote (``truth/params.json``, ``truth/intruder.csv``).
Recordings are tiny (560 x 260 px, 150 frames at 260 frames/s); the display step, the MSD ranges
and the windows scale with them (``flume.statistics.analysis``).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

data_synthetic = pytest.importorskip("data_synthetic")

# configuration -> tan(alpha); repetitions -> (start depth in d_s, plateau s, seed)
CONFIGS = {"Sh1W2r2.5": 0.30, "Sh2W2r2.5": 0.34, "Sh2W2r3": 0.40}
REPS = {1: (1.2, 0.06, 11), 2: (1.45, 0.09, 12), 3: (1.6, 0.12, 13)}
# initial-depth windows of the t_end statistics, in d_s below the detected bed line. The depths
# are drawn below the mean top of the packing, 0.1 d_s above the half-solid-fraction line; the
# detected line is 0.0-0.12 d_s above the latter (docs/validation.md), so a drawn depth D is
# D - 0.1 to D below it: reps 2 and 3 (1.45, 1.6 d_s drawn) inside, rep 1 (1.2) outside
WINDOWS = {"Sh1": (1.3, 1.8), "Sh2": (1.3, 1.8)}

STATS_TOML = """
[processing.velocity]
pairs = 6

[processing.stats]
# the display step, the windows and the MSD lags scale with the recording
# (flume.statistics.analysis); the synthetic intruder stops rising at the mean top of the packing,
# 0.1 d_s above the half-solid-fraction line, and the detected line is within 0.12 d_s of the
# latter on these recordings (docs/validation.md): its centre ends 0.1 d_s above to 0.02 d_s below
# the detected line; accept the bed line within 0.15 d_s
bed_reach_tol_ds = 0.15
"""

#: the bed_reach_tol_ds above [d_s]
REACH_TOL_DS = 0.15
#: largest |detected - half-solid-fraction truth| of the bed line [d_s] measured on these nine
#: recordings with the intruder left out of the mean log image: 0.12 (0.11 without an intruder at
#: all, the estimator's own error on that packing; 0.65 before, when the intruder's streak stayed
#: in the image)
BED_TOL_DS = 0.15


def render_campaign(root: Path) -> dict[str, dict]:
    truth = {}
    for conf, tan in CONFIGS.items():
        for rep, (depth_ds, plateau_s, seed) in REPS.items():
            name = f"{conf}-rep{rep}"
            p = data_synthetic.preset(
                conf,
                n_frames=150,
                seed=seed,
                width_px=560,
                height_px=260,
                water_row_px=40.0,
                u_b_m_s=0.10,
                start_depth_ds=depth_ds,
                plateau_s=plateau_s,
                tan_alpha=tan,
            )
            p = dataclasses.replace(p, name=name)
            toml = data_synthetic.write_recording(p, root / name, fmt="png", progress=False)
            toml.write_text(toml.read_text() + STATS_TOML)
            ti = pd.read_csv(root / name / "truth" / "intruder.csv")
            params = json.loads((root / name / "truth" / "params.json").read_text())
            half = params["half_solid_fraction_row_px"]  # the bed line by its definition
            ds_px = p.d_s_mm / p.mm_per_px
            crossed = ti.index[ti["y_px"] <= half + REACH_TOL_DS * ds_px]
            surface = ti.index[ti["stage"] == "surface"]
            truth[name] = {
                "half_row_px": half,
                "t_end_half_frame": int(ti.loc[crossed[0], "frame"]) if len(crossed) else None,
                "intruder": ti,
                "y0_px": float(ti["y_px"].iloc[0]),
                "tan_alpha": tan,
                "plateau_s": plateau_s,
                "depth_ds": depth_ds,
                "t_end_frame": int(ti.loc[surface[0] - 1, "frame"]) if len(surface) else None,
                "fps": p.fps,
                "r": p.d_l_mm / p.d_s_mm,
                "bed_row_px": json.loads((root / name / "truth" / "lines.json").read_text())[
                    "bed_line"
                ]["row_mean"],
                "ds_px": p.d_s_mm / p.mm_per_px,
            }
    return truth


@pytest.mark.slow
def test_synthetic_campaign_end_to_end(tmp_path):
    from flume.campaign import aggregate
    from flume.cli import main

    root = tmp_path / "campaign"
    truth = render_campaign(root)
    (root / "Sh2W2r9-rep1.toml").write_text("name = 'Sh2W2r9-rep1'\n[recording]\nfps = -1\n")
    out = tmp_path / "out"
    args = ["campaign", str(root), "--out", str(out), "-j", "2", "--no-progress"]
    for g, (lo, hi) in WINDOWS.items():
        args += ["--depth-window", f"{g}={lo}:{hi}"]
    assert main(args) == 1  # the broken file is reported, the others are processed

    table = pd.read_csv(out / "campaign.csv").set_index("name")
    assert len(table) == 9
    for name, t in truth.items():
        row = table.loc[name]
        summary = json.loads((out / "runs" / name / "summary.json").read_text())
        if not bool(row["reached_bed_line"]):
            # a fast repetition may leave the 560 px frame before it reaches the line: t_end is
            # then a lower bound, its checks do not apply
            assert summary["end_reason"] == "left_roi", name
            continue
        lines = json.loads((out / "runs" / name / "lines.json").read_text())
        assert lines["bed_line"]["definition"] == "half-solid-fraction"
        line = lines["bed_line"]["row_mean"]
        # the detected line against the half-solid-fraction truth: the intruder (opaque) is left
        # out of the mean log image, so its streak in these short (150 frames) recordings no
        # longer raises the line (docs/validation.md)
        err_ds = (line - t["half_row_px"]) / t["ds_px"]
        assert abs(err_ds) <= BED_TOL_DS, name
        assert lines["method"]["bed_opaque"]["opaque_bed_beads"] is False, name
        # t_end: the truth's centre reaching the detected line (within the tolerance), to one
        # display step
        ti = t["intruder"]
        crossed = ti.index[ti["y_px"] <= line + REACH_TOL_DS * t["ds_px"]]
        step_frames = summary["position_step_s"] * t["fps"]
        t_cross = int(ti.loc[crossed[0], "frame"]) - 1
        assert abs(row["t_end_s"] * t["fps"] - t_cross) <= step_frames + 1.01, name
        assert row["tan_alpha"] == pytest.approx(t["tan_alpha"], rel=0.05), name
        assert row["plateau_end_s"] == pytest.approx(t["plateau_s"], abs=0.03), name
        # the initial depth is the true start below the detected line, to 0.1 d_s
        depth_ds = (t["y0_px"] - line) / t["ds_px"]
        assert row["initial_depth_ds"] == pytest.approx(depth_ds, abs=0.1), name
        assert row["r"] == pytest.approx(t["r"])
        assert np.isfinite(row["Shields"])
    agg = pd.read_csv(out / "configurations.csv").set_index("configuration")
    for conf, tan in CONFIGS.items():
        a = agg.loc[conf]
        reached = all(bool(table.loc[f"{conf}-rep{r}", "reached_bed_line"]) for r in REPS)
        if reached:  # a repetition that left the frame early rose over a shorter stretch
            assert a["tan_alpha_mean"] == pytest.approx(tan, rel=0.05)
        assert a["n_t_end"] == 2  # reps 2 and 3 inside the window
        ends = [table.loc[f"{conf}-rep{r}", "t_end_s"] for r in (2, 3)]
        assert a["t_end_mean_s"] == pytest.approx(np.mean(ends))
        assert a["t_end_min_s"] == pytest.approx(min(ends))
    # aggregate() on the written table reproduces the file
    again = aggregate(pd.read_csv(out / "campaign.csv"), depth_windows=WINDOWS)
    assert np.allclose(
        again.set_index("configuration").loc[list(CONFIGS), "tan_alpha_mean"],
        agg.loc[list(CONFIGS), "tan_alpha_mean"],
    )
    for fig in (
        "campaign_z_t",
        "campaign_z_x",
        "campaign_approach",
        "campaign_t_end",
        "campaign_slope",
        "campaign_linear",
        "campaign_msd",
    ):
        assert (out / "figures" / f"{fig}.png").is_file(), fig
    summ = json.loads((out / "campaign_summary.json").read_text())
    assert list(summ["failed"]) == ["Sh2W2r9-rep1"]
    assert (out / "report.html").is_file()
    assert (out / "runs" / "Sh2W2r3-rep2" / "report.html").is_file()
