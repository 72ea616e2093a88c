"""Velocity-profile accuracy against the material truth, side by side with OpyFlow.

    python benchmarks/bench_velocity_accuracy.py                      # every preset + real frames
    python benchmarks/bench_velocity_accuracy.py --frames 201 --presets Sh2W2r2.5 Sh1W1r1
    python benchmarks/bench_velocity_accuracy.py --no-real --bands    # + band-by-band errors

Each preset (every Table IV.1 configuration, ``occluded``, ``bimodal2d`` and the nuisance sweep)
is rendered in memory without its intruder; the same frames go to the velocity stage's
measurement (:func:`flume.velocity.profile.measure_profile`, with the true bed line, so the bed-line
detection measured in ``bench_lines.py`` does not enter) and to OpyFlow run as in the thesis'
appendix B (``benchmarks/opyflow_baseline.py``: consecutive pairs, its filters, VTK's Gaussian
interpolation, the row mean B.3). Rendering is not timed.

The truth is the material velocity at each height: the chord-weighted mean of the centre
velocities of the beads crossing it (:meth:`data_synthetic.Scene.truth_material_profile`), what
an image of rigid beads shows, the decided definition of u^s(z). Printed per case:

- ``med3``: median over the rows of the top 3 d_s below the bed line of ``|u / u_truth - 1|``;
- ``band``: the worst 0.25 d_s band of the top 2 d_s, ``|mean u / mean u_truth - 1|`` over the
  rows of the band;
- ``t_ratio``: OpyFlow's wall-clock time over the project's on the same frames (the ratio is
  noisy on a shared machine; both run in this process one after the other).

Only rows where both methods give a value (and the project's row is ``reliable``) are compared.

The real frames (``--real DIR``, default the shared BeadTracking folder, 22 frames of a
one-bead-wide flume) are compared with the particle tracking of their opaque beads (the pipeline's
``track --mode all``, binned by :func:`flume.velocity.ptv.ptv_profile`): both profiles are interpolated at
the PTV bin heights.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import logging
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))
from opyflow_baseline import OpyflowResult, opyflow_profile

REAL_DIR = Path(__file__).resolve().parents[2] / "shared" / "real" / "beadtracking-2d-flume"
if not REAL_DIR.exists():
    REAL_DIR = Path("/work/shared/real/beadtracking-2d-flume")

REAL_TOML = """name = "real-bimodal"
[recording]
source = "{glob}"
fps = 130.0
mm_per_px = 0.2056
flow = "right-to-left"
bottom_row = 297
[flume]
width_mm = 6.5
slope = 0.1
[flow]
water_discharge_l_s = 0.1
[grains]
d_s_mm = 4.0
d_l_mm = 6.0
[processing.track]
mode = "all"
max_speed_m_s = 0.83
"""


def scores(u: np.ndarray, truth: np.ndarray, depth_ds: np.ndarray) -> dict[str, float]:
    """``med3`` and ``band`` (module docstring) of a profile against its truth."""
    ok = np.isfinite(u) & np.isfinite(truth) & (truth > 0)
    top3 = ok & (depth_ds >= 0) & (depth_ds <= 3.0)
    med3 = float(np.median(np.abs(u[top3] / truth[top3] - 1))) if top3.any() else np.nan
    worst = np.nan
    for lo in np.arange(0.0, 2.0, 0.25):
        sel = ok & (depth_ds >= lo) & (depth_ds < lo + 0.25)
        if sel.sum() >= 1:
            e = abs(u[sel].mean() / truth[sel].mean() - 1)
            worst = e if not np.isfinite(worst) else max(worst, e)
    return {"med3": med3, "band": float(worst)}


#: set by --no-opyflow: the project alone (quick checks)
SKIP_OPYFLOW = False
#: set by --opyflow KEY=VALUE: elements of OpyFlow swapped for the project's (ablation)
OPYFLOW_OPTIONS: dict = {}


def opyflow_on(frames, exp, s, *, sigma_px: float, y_offset: int = 0):
    if SKIP_OPYFLOW:
        h = frames[0].shape[0]
        y = np.arange(0, h, s.grid_step_px) + y_offset
        return OpyflowResult(y, np.full(len(y), np.nan), 0, len(frames) - 1, np.nan)

    from flume.velocity.flowfield import flow_params

    fp = flow_params(exp, s)
    return opyflow_profile(
        frames,
        sigma_px=sigma_px,
        max_corners=fp.max_corners,
        quality_level=fp.quality_level,
        min_distance_px=fp.min_distance_px,
        block_size_px=fp.block_size_px,
        fb_max_px=fp.fb_max_px,
        max_displacement_px=fp.max_displacement_px,
        radius_px=fp.isolated_radius_px,
        min_neighbours=fp.isolated_min_neighbours,
        max_deviation=fp.deviation_tolerance,
        step_px=s.grid_step_px,
        y_offset=y_offset,
        **OPYFLOW_OPTIONS,
    )


def one_preset(name: str, seed: int, n_frames: int) -> tuple[dict, pd.DataFrame]:
    from data_synthetic import Scene, preset
    from data_synthetic.writer import experiment_toml
    from flume.config import load_experiment
    from flume.io import ArrayRecording
    from flume.velocity.profile import kernel_sigma_px, measure_profile

    p = preset(name, n_frames=n_frames, seed=seed, intruder=False)
    scene = Scene(p)
    with tempfile.TemporaryDirectory() as tmp:  # the experiment file the writer would write
        (Path(tmp) / "frames").mkdir()
        (Path(tmp) / "experiment.toml").write_text(experiment_toml(p, "frames/"))
        exp = load_experiment(Path(tmp) / "experiment.toml")
    frames = [scene.frame(i) for i in range(p.n_frames)]
    rec = ArrayRecording(frames)
    s = _settings(exp)
    bed = truth_bed_row(scene)
    t0 = time.perf_counter()
    m = measure_profile(exp, rec, bed_row_px=bed, settings=s)
    t_project = time.perf_counter() - t0
    opy = opyflow_on(frames, exp, s, sigma_px=kernel_sigma_px(exp, s))
    prof = m.profile.set_index("y_px")
    y = prof.index.to_numpy(float)
    u_opy = pd.Series(opy.u_px_frame, index=opy.y_px).reindex(y).to_numpy()
    u_opy = m.calibration.u_m_s(u_opy)
    u_pro = np.where(prof["reliable"], prof["u_m_s"], np.nan)
    truth = scene.truth_material_profile(scene._z_mm(y))["u_m_s"].to_numpy()
    depth_ds = (y - bed) / p.d_s_px
    both = np.isfinite(u_pro) & (np.isfinite(u_opy) | SKIP_OPYFLOW)
    row = {"case": name, "seed": seed}
    for label, u in (("project", u_pro), ("opyflow", u_opy)):
        row |= {
            f"{label} {k}": v for k, v in scores(np.where(both, u, np.nan), truth, depth_ds).items()
        }
    row["t_ratio"] = opy.seconds / t_project
    bands = pd.DataFrame(
        {"depth_ds": depth_ds, "project": u_pro / truth - 1, "opyflow": u_opy / truth - 1}
    )
    return row, bands


#: velocity settings set on the command line
OVERRIDES: dict = {}


def _settings(exp):
    over = {k: v for k, v in OVERRIDES.items() if v is not None}
    return dataclasses.replace(exp.processing.velocity, pairs=0, **over)


def truth_bed_row(scene) -> float:
    """The bed line of the truth: the half-solid-fraction row when the renderer gives it."""
    half = getattr(scene, "half_solid_fraction_row", None)
    return float(half) if half is not None else float(scene.bed_row)


def one_real(folder: Path) -> dict:
    from flume.config import load_experiment
    from flume.io import ArrayRecording, open_recording
    from flume.pipeline import run_stage
    from flume.rundir import RunDir
    from flume.velocity.profile import kernel_sigma_px, measure_profile
    from flume.velocity.ptv import ptv_profile, track_steps

    with tempfile.TemporaryDirectory() as tmp:
        toml = Path(tmp) / "real.toml"
        toml.write_text(REAL_TOML.format(glob=str(folder / "BaumerBim*.tif")))
        exp = load_experiment(toml)
        rd = RunDir(Path(tmp) / "run")
        run_stage(exp, rd, "track", progress=False)
        lines = rd.read_json("lines.json")
        tracks = rd.read_csv("tracks.csv")
    rec = open_recording(exp)
    frames = [rec[i] for i in range(len(rec))]
    mem = ArrayRecording(frames)
    mem.roi_offset = rec.roi_offset
    s = _settings(exp)
    t0 = time.perf_counter()
    m = measure_profile(exp, mem, bed_row_px=lines["bed_line"]["row_mean"], settings=s)
    t_project = time.perf_counter() - t0
    opy = opyflow_on(frames, exp, s, sigma_px=kernel_sigma_px(exp, s), y_offset=rec.roi_offset[1])
    cal = m.calibration
    tracks = tracks.assign(z_mm=cal.z_mm(tracks["y_px"].to_numpy(float)))
    ptv = ptv_profile(track_steps(tracks, h_b_mm=cal.h_b_mm), bin_mm=0.5 * exp.grains.d_l_mm)
    # below 5 px per second the few steps of a bin are dominated by the centre noise
    ptv = ptv[ptv["u_m_s"] > 5.0 * exp.recording.mm_per_px / 1000.0]
    z = ptv["z_mm"].to_numpy()
    prof = m.profile.sort_values("z_mm")
    u_pro_rows = np.where(prof["reliable"], prof["u_m_s"], np.nan)
    u_pro = np.interp(z, prof["z_mm"], u_pro_rows, left=np.nan, right=np.nan)
    zo = cal.z_mm(opy.y_px)
    order = np.argsort(zo)
    u_opy = np.interp(z, zo[order], cal.u_m_s(opy.u_px_frame)[order], left=np.nan, right=np.nan)
    depth_ds = (cal.h_b_mm - z) / exp.grains.d_s_mm
    both = np.isfinite(u_pro) & (np.isfinite(u_opy) | SKIP_OPYFLOW)
    truth = ptv["u_m_s"].to_numpy()
    row = {"case": "real (PTV)", "seed": 0}
    for label, u in (("project", u_pro), ("opyflow", u_opy)):
        row |= {
            f"{label} {k}": v for k, v in scores(np.where(both, u, np.nan), truth, depth_ds).items()
        }
    row["t_ratio"] = opy.seconds / t_project
    return row


def main(argv=None) -> int:
    from data_synthetic.presets import THESIS_TABLE_IV1, sweep_names

    all_presets = [r[0] for r in THESIS_TABLE_IV1] + ["occluded", "bimodal2d", *sweep_names()]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=121, help="frames per preset (pairs + 1)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--presets", nargs="+", default=all_presets)
    ap.add_argument("--real", type=Path, default=REAL_DIR)
    ap.add_argument("--no-real", action="store_true")
    ap.add_argument("--bands", action="store_true", help="print the 0.25 d_s band errors")
    ap.add_argument("--no-opyflow", action="store_true", help="the project alone (quick check)")
    ap.add_argument("--trim", type=float, help="processing.velocity.row_trim")
    ap.add_argument("--gaps", type=int, nargs="+", help="processing.velocity.gaps")
    ap.add_argument(
        "--vector-position", choices=["feature", "window-centroid"], help="processing.velocity"
    )
    ap.add_argument(
        "--opyflow",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="swap OpyFlow elements (opyflow_profile keywords: lk_eps_px, lk_iterations, "
        "position, filters, interpolation, row_trim)",
    )
    ap.add_argument(
        "--min-displacement", type=float, help="processing.velocity.min_displacement_px"
    )
    ap.add_argument(
        "--lk-eps",
        type=float,
        help="the project's Lucas-Kanade stop [px] (ablation; default 0.01)",
    )
    a = ap.parse_args(argv)
    global SKIP_OPYFLOW, OVERRIDES, OPYFLOW_OPTIONS
    SKIP_OPYFLOW = a.no_opyflow
    OPYFLOW_OPTIONS = dict(_option(kv) for kv in a.opyflow)
    if a.lk_eps is not None:
        from flume.velocity import opticalflow

        # ablation only: the stop is a module constant of the tracker, not a setting
        flags, count, _ = opticalflow._LK_CRITERIA
        opticalflow._LK_CRITERIA = (flags, count, a.lk_eps)
    OVERRIDES = {
        "row_trim": a.trim,
        "vector_position": a.vector_position,
        "gaps": a.gaps,
        "min_displacement_px": a.min_displacement,
    }
    logging.basicConfig(level=logging.ERROR)
    rows = []
    for n in a.presets:
        for s in a.seeds:
            row, bands = one_preset(n, s, a.frames)
            rows.append(row)
            print(_fmt(row), flush=True)
            if a.bands:
                b = bands[(bands["depth_ds"] >= 0) & (bands["depth_ds"] < 2)]
                b = b.groupby(np.floor(b["depth_ds"] / 0.25) * 0.25).median()
                print((100 * b[["project", "opyflow"]]).round(1).T.to_string())
    if not a.no_real and a.real.exists():
        with contextlib.redirect_stdout(sys.stderr):
            row = one_real(a.real)
        rows.append(row)
        print(_fmt(row), flush=True)
    df = pd.DataFrame(rows)
    print(
        f"\n{a.frames} frames per preset; med3: median |u/u_truth - 1| over the top 3 d_s [%]; "
        "band: worst 0.25 d_s band of the top 2 d_s [%]; t_ratio: OpyFlow time / project time"
    )
    out = df.copy()
    for c in out.columns:
        if c.endswith(("med3", "band")):
            out[c] = (100 * out[c]).round(1)
    out["t_ratio"] = out["t_ratio"].round(2)
    print(out.to_string(index=False))
    return 0


def _option(kv: str) -> tuple[str, object]:
    """``KEY=VALUE`` of ``--opyflow``, the value as a number when it is one."""
    key, sep, value = kv.partition("=")
    if not sep:
        raise SystemExit(f"--opyflow {kv!r}: expected KEY=VALUE, e.g. row_trim=0.25")
    for conv in (int, float):
        with contextlib.suppress(ValueError):
            return key, conv(value)
    return key, value


def _fmt(row: dict) -> str:
    return (
        f"{row['case']:>12s} s{row['seed']}: project med3 {100 * row['project med3']:5.1f} % "
        f"band {100 * row['project band']:5.1f} % | opyflow med3 {100 * row['opyflow med3']:5.1f} % "
        f"band {100 * row['opyflow band']:5.1f} % | t_opy/t_project {row['t_ratio']:.2f}"
    )


if __name__ == "__main__":
    raise SystemExit(main())
