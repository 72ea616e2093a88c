"""How the bed-line definition moves the bed line, u_b, lambda and the intruder's initial depth.

    python benchmarks/bench_bed_definition.py [--frames 120] [--presets ...]

Per preset (rendered in memory): the bed line by both definitions of ``processing.lines``
(``half-solid-fraction``, the default, and the thesis' ``enduring-contact``) against the
renderer's half-solid-fraction truth [d_s]; the exponential fit of the velocity profile (one
optical-flow accumulation, the profile referred to each line) and the same fit of the material
truth referred to the true line; the initial depth of the intruder (its true centre row referred
to each line) against the truth's [d_s].
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
from pathlib import Path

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


def one(name: str, n_frames: int) -> dict:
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

    prof_t, _, rng_t = fit_at(half)
    y = prof_t["y_px"].to_numpy(float)
    truth = scene.truth_material_profile(scene._z_mm(y))
    truth = truth.assign(depth_mm=(y - half) * p.mm_per_px, reliable=prof_t["reliable"].to_numpy())
    fit_truth = fit_velocity_profile(truth, depth_range_mm=rng_t)
    out["u_b_truth"] = fit_truth.u_b_m_s
    out["lambda_truth_ds"] = fit_truth.lambda_mm / p.d_s_mm
    for label in ("half-solid-fraction", "enduring-contact"):
        lset = dataclasses.replace(exp.processing.lines, bed_definition=label)
        row = measure_lines(rec, exp, lset).lines["bed_line"]["row_mean"]
        _, fit, _ = fit_at(row)
        key = "new" if label == "half-solid-fraction" else "old"
        out[f"bed_{key}_ds"] = (row - half) / d
        out[f"u_b_{key}/truth"] = fit.u_b_m_s / fit_truth.u_b_m_s
        out[f"lambda_{key}/truth"] = fit.lambda_mm / fit_truth.lambda_mm
        out[f"depth0_{key}_ds"] = ((start_row - row) - (start_row - half)) / d
    return out


def main(argv=None) -> int:
    names = [r[0] for r in THESIS_TABLE_IV1] + ["occluded", "bimodal2d", *sweep_names()]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--presets", nargs="+", default=names)
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    rows = []
    for n in a.presets:
        rows.append(one(n, a.frames))
        print(pd.DataFrame(rows[-1:]).round(3).to_string(index=False, header=len(rows) == 1))
    df = pd.DataFrame(rows)
    print("\nbed_*_ds: detected - true half-solid-fraction line [d_s, + deeper]; u_b, lambda: fit")
    print("at the detected line / fit of the material truth at the true line; depth0: error [d_s]")
    with pd.option_context("display.width", 200):
        print(df.round(3).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
