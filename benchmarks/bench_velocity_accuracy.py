"""Velocity-profile accuracy against the synthetic truth, band by band below the bed line.

    python benchmarks/bench_velocity_accuracy.py [--frames 300] [--seeds 0 1] [--presets ...]

Renders each preset and seed in memory, runs the velocity stage's measurement
(:func:`flume.velocity.profile.measure_profile`) with the true bed row (so the bed-line detection, measured
in ``bench_lines.py``, does not enter), and prints per depth band the largest relative error of
the reliable profile rows against two truths:

- ``centre``: the exponential law the renderer moves bead *centres* with (the issue's criterion);
- ``material``: the velocity of the grain material at that height, the chord-weighted mean of the
  centre velocities of the beads crossing it (:meth:`data_synthetic.Scene.truth_material_profile`),
  which is what an image of rigid beads shows.

Within half a grain of the bed line no bead centre lies, so the material there is the top of beads
centred deeper; the two truths differ by up to a third when lambda < d_s. Also printed: the fitted
lambda against the truth.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

BANDS_DS = [0.0, 0.25, 0.5, 1.0, 2.0, 3.0, 5.0]


def one(
    name: str, seed: int, n_frames: int, detected_bed: bool = False, position: str = "feature"
) -> dict:
    from data_synthetic import Scene, preset
    from data_synthetic.writer import experiment_toml
    from flume.config import load_experiment
    from flume.io import ArrayRecording
    from flume.lines.measure import detect_lines
    from flume.velocity.profile import measure_profile

    p = preset(name, n_frames=n_frames, seed=seed, intruder=False)
    scene = Scene(p)
    with tempfile.TemporaryDirectory() as tmp:  # the experiment file the writer would write
        (Path(tmp) / "frames").mkdir()
        (Path(tmp) / "experiment.toml").write_text(experiment_toml(p, "frames/"))
        exp = load_experiment(Path(tmp) / "experiment.toml")
    rec = ArrayRecording(scene.frame, n_frames=p.n_frames)
    s = dataclasses.replace(exp.processing.velocity, pairs=0, vector_position=position)
    bed = scene.bed_row
    if detected_bed:
        bed = detect_lines(rec, exp)["bed_line"]["row_mean"]
    m = measure_profile(exp, rec, bed_row_px=bed, settings=s)
    # rows flagged reliable (velocity_profile.csv column): measured by a gap with a trackable
    # displacement; the others are the weak fallback of a recording too short for that depth
    prof = m.profile[np.isfinite(m.profile["u_m_s"]) & m.profile["reliable"]]
    # truths at the measured rows; with the detected bed line, the centre law is evaluated at the
    # depth the toolkit reports (what a user compares with)
    y = m.calibration.row_of_z(prof["z_mm"].to_numpy())
    depth = prof["depth_mm"].to_numpy() if detected_bed else (y - scene.bed_row) * p.mm_per_px
    centre = pd.DataFrame({"depth_mm": depth, "u_m_s": p.velocity_m_s(depth)})
    material = scene.truth_material_profile(scene._z_mm(y))
    dds = centre["depth_mm"].to_numpy() / p.d_s_mm
    row = {
        "preset": name,
        "seed": seed,
        "lambda_err": m.fit.lambda_mm / p.lambda_mm - 1,
        "bed_err_ds": (bed - scene.bed_row) / p.d_s_px,
    }
    for label, truth in (("centre", centre), ("material", material)):
        rel = np.abs(prof["u_m_s"].to_numpy() / truth["u_m_s"].to_numpy() - 1)
        row |= band_maxima(rel, dds, f"{label} ")
    return row


def band_maxima(rel: np.ndarray, depth_ds: np.ndarray, prefix: str = "") -> dict:
    """Largest relative error of the rows in each depth band of :data:`BANDS_DS` [d_s]."""
    out = {}
    for lo, hi in itertools.pairwise(BANDS_DS):
        sel = (depth_ds >= lo) & (depth_ds < hi)
        out[f"{prefix}{lo:g}-{hi:g}"] = float(np.nanmax(rel[sel])) if sel.any() else np.nan
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--presets", nargs="+", default=["Sh2W2r2.5", "Sh1W1r2.5", "bimodal2d"])
    ap.add_argument(
        "--detected-bed",
        action="store_true",
        help="use the detected bed line (the full pipeline: depths as velocity_profile.csv "
        "reports them) instead of the true bed row",
    )
    ap.add_argument("--vector-position", default="feature", choices=["feature", "window-centroid"])
    a = ap.parse_args(argv)
    rows = [
        one(n, s, a.frames, a.detected_bed, a.vector_position) for n in a.presets for s in a.seeds
    ]
    df = pd.DataFrame(rows).set_index(["preset", "seed"])
    with pd.option_context("display.width", 200, "display.max_columns", 50):
        print(
            f"largest |u / u_truth - 1| per depth band [d_s below the bed line], {a.frames} frames"
        )
        for label in ("centre", "material"):
            cols = [c for c in df.columns if c.startswith(label)]
            print(f"\n{label} truth")
            print(df[cols].rename(columns=lambda c: c.split()[1]).round(3).to_string())
        print("\nfitted lambda / truth - 1, bed line error [d_s, + is deeper]")
        print(df[["lambda_err", "bed_err_ds"]].round(4).to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
