"""How the bed-line definition moves the bed line, u_b, lambda and the intruder's initial depth.

    python benchmarks/bench_bed_definition.py [--frames 120] [--presets ...]

Per preset (rendered in memory): the bed line by both definitions of ``processing.lines``
(``half-solid-fraction``, the default, and the thesis' ``enduring-contact``) against the
renderer's half-solid-fraction truth [d_s]; the exponential fit of the velocity profile (one
optical-flow accumulation, the profile referred to each line) and the same fit of the material
truth referred to the true line; the initial depth of the intruder (its true centre row referred
to each line) against the truth's [d_s].

``u_b_true_line/truth`` is the fit of the measured profile referred to the true line: the part of
the u_b error that is the velocity measurement's, not the bed line's.

t_end and the initial depth as the stats stage reports them (``--t-end``): the renderer's true
trajectory of the intruder, continued until it reaches the surface (``--t-end-frames``), goes
through :func:`flume.statistics.analysis.analyse_trajectory` once with each line (detected and
true), with the same bed-reach tolerance (``--reach-tol-ds``; the true track has no position
noise, and the synthetic intruder stops at the mean top of the packing, up to 0.2 d_s above the
half-solid-fraction line). ``t_end_err_steps``: detected minus true t_end in display steps of the
true-line analysis; ``depth0_stats_err_ds``: its initial depth detected minus true [d_s]. This is
the bed line's share of those errors; the tracker's is ``bench_track_accuracy.py``'s.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import tomllib

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from data_synthetic import Scene, preset
from data_synthetic.presets import THESIS_TABLE_IV1, sweep_names
from data_synthetic.writer import experiment_toml
from flume.calibration import Calibration
from flume.config import experiment_from_dict
from flume.io import ArrayRecording
from flume.lines.measure import measure_lines
from flume.velocity.flowfield import accumulate_vectors, default_gaps, flow_params
from flume.velocity.profile import (
    default_fit_range,
    fit_velocity_profile,
    profile_options,
    velocity_profile,
)


def end_stats(name: str, exp, line_rows: dict[str, float], n_frames: int, tol_ds: float) -> dict:
    """t_end and initial depth of the true trajectory against each bed line (module docstring)."""
    from flume.statistics.analysis import analyse_trajectory

    scene = Scene(preset(name, n_frames=n_frames, seed=0))
    ti = scene.truth_intruder()
    surface = ti.index[ti["stage"] == "surface"]
    traj = ti.loc[: surface[0] - 1] if len(surface) else ti
    st = dataclasses.replace(exp.processing.stats, bed_reach_tol_ds=tol_ds)
    exp_t = dataclasses.replace(exp, processing=dataclasses.replace(exp.processing, stats=st))
    res = {}
    for key, row in line_rows.items():
        lines = {"h_b_mm": float(scene._z_mm(row))}
        df = traj[["frame", "t_s", "x_mm", "z_mm", "visible_fraction"]]
        a = analyse_trajectory(df, lines, None, exp_t)
        res[key] = a.summary
    d = exp.grains.d_s_mm
    true, det = res["true"], res["new"]
    step = true["position_step_s"]
    return {
        "t_end_true_s": true["t_end_s"],
        "t_end_err_steps": (det["t_end_s"] - true["t_end_s"]) / step,
        "step_s": step,
        "depth0_stats_err_ds": (det["initial_depth_mm"] - true["initial_depth_mm"]) / d,
        "end_reason": det["end_reason"],
    }


def one(name: str, n_frames: int, t_end: bool = False, t_end_frames: int = 4000, tol_ds=0.25):
    p = preset(name, n_frames=n_frames, seed=0)
    scene = Scene(p)
    exp = experiment_from_dict(tomllib.loads(experiment_toml(p, "frames")))
    frames = [scene.frame(i) for i in range(n_frames)]
    rec = ArrayRecording(frames)
    half = scene.half_solid_fraction_row
    d = p.d_s_px
    s = exp.processing.velocity
    acc = accumulate_vectors(
        rec,
        flow_params(exp, s),
        gaps=default_gaps(n_frames, s.max_gap, min_pairs=s.min_pairs_gap),
        step_px=s.grid_step_px,
    )
    start_row = float(scene.truth_intruder()["y_px"].iloc[0])
    out = {"preset": name}

    def fit_at(bed_row: float):
        cal = Calibration.from_experiment(exp, p.width_px, bed_row_px=bed_row)
        prof = velocity_profile(acc, cal, **profile_options(exp, s))
        rng = default_fit_range(prof, p.d_s_mm, s.fit_min_depth_ds)
        return prof, fit_velocity_profile(prof, depth_range_mm=rng), rng

    prof_t, fit_meas_true, rng_t = fit_at(half)
    y = prof_t["y_px"].to_numpy(float)
    truth = scene.truth_material_profile(scene._z_mm(y))
    truth = truth.assign(depth_mm=(y - half) * p.mm_per_px, reliable=prof_t["reliable"].to_numpy())
    fit_truth = fit_velocity_profile(truth, depth_range_mm=rng_t)
    out["u_b_truth"] = fit_truth.u_b_m_s
    out["lambda_truth_ds"] = fit_truth.lambda_mm / p.d_s_mm
    out["u_b_true_line/truth"] = fit_meas_true.u_b_m_s / fit_truth.u_b_m_s
    rows = {"true": half}
    for label in ("half-solid-fraction", "enduring-contact"):
        lset = dataclasses.replace(exp.processing.lines, bed_definition=label)
        row = measure_lines(rec, exp, lset).lines["bed_line"]["row_mean"]
        _, fit, _ = fit_at(row)
        key = "new" if label == "half-solid-fraction" else "old"
        out[f"bed_{key}_ds"] = (row - half) / d
        out[f"u_b_{key}/truth"] = fit.u_b_m_s / fit_truth.u_b_m_s
        out[f"lambda_{key}/truth"] = fit.lambda_mm / fit_truth.lambda_mm
        out[f"depth0_{key}_ds"] = ((start_row - row) - (start_row - half)) / d
        rows[key] = row
    if t_end:
        out.update(end_stats(name, exp, rows, t_end_frames, tol_ds))
    return out


def frame_cost(name: str = "Sh2W2r2.5", n_frames: int = 100, repeats: int = 5) -> dict:
    """CPU time per frame of :meth:`FrameMoments.add` with and without the opaque-bead exclusion,
    on the preset's frames (1024 x 500), in the same process, best of ``repeats``."""
    import time

    from flume.lines.bedline import FrameMoments

    p = preset(name, n_frames=n_frames, seed=0)
    scene = Scene(p)
    frames = [scene.frame(i) for i in range(n_frames)]
    exp = experiment_from_dict(tomllib.loads(experiment_toml(p, "frames")))
    grey = exp.processing.track.max_transmission * float(
        np.median(frames[0][: int(p.water_row_px)])
    )
    best = {}
    for label, kw in (
        ("plain", {}),
        ("opaque_left_out", {"opaque_grey": grey, "opaque_px": float(exp.d_l_px)}),
    ):
        times = []
        for _ in range(repeats):
            m = FrameMoments(frames[0].shape, n_frames, 8, **kw)
            t0 = time.process_time()
            for f in frames:
                m.add(f)
            times.append((time.process_time() - t0) / n_frames * 1e3)
        best[label] = min(times)
    return {
        "preset": name,
        "shape": frames[0].shape,
        "plain_ms_per_frame": best["plain"],
        "opaque_ms_per_frame": best["opaque_left_out"],
        "extra_ms_per_frame": best["opaque_left_out"] - best["plain"],
        "ratio": best["opaque_left_out"] / best["plain"],
    }


def main(argv=None) -> int:
    names = [r[0] for r in THESIS_TABLE_IV1] + ["occluded", "bimodal2d", *sweep_names()]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--presets", nargs="+", default=names)
    ap.add_argument("--t-end", action="store_true", help="t_end and initial depth (docstring)")
    ap.add_argument("--t-end-frames", type=int, default=4000)
    ap.add_argument("--reach-tol-ds", type=float, default=0.25)
    ap.add_argument("--cost", action="store_true", help="only the per-frame cost (frame_cost)")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    if a.cost:
        print(frame_cost())
        return 0
    rows = []
    for n in a.presets:
        rows.append(one(n, a.frames, a.t_end, a.t_end_frames, a.reach_tol_ds))
        print(pd.DataFrame(rows[-1:]).round(3).to_string(index=False, header=len(rows) == 1))
    df = pd.DataFrame(rows)
    print("\nbed_*_ds: detected - true half-solid-fraction line [d_s, + deeper]; u_b, lambda: fit")
    print("at the detected line / fit of the material truth at the true line; depth0: error [d_s]")
    with pd.option_context("display.width", 200):
        print(df.round(3).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
