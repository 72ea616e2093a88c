"""Velocity stage benchmark: speed against the bare OpenCV loop, and multi-gap depth on a long
synthetic recording.

    python benchmarks/bench_velocity.py                 # speed, 40 pairs of 1024x500 frames
    python benchmarks/bench_velocity.py --long 2048     # + multi-gap vs single gap figure
    python benchmarks/bench_velocity.py --long 2048 --jitter-px 0.05  # with camera vibration

Speed: the bare loop is Shi-Tomasi + one forward pyramidal LK on the same pairs, nothing else; the
full method adds the backward check, the filters and the grid accumulation. A third loop runs
Shi-Tomasi and the method's two LK calls only (forward, backward check): the least a method that
checks every vector backward costs. All run interleaved in this process on frames rendered
beforehand (rendering is not timed); wall time best of 5, and CPU time of the process.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from data_synthetic import Scene, preset
from flume.calibration import Calibration
from flume.io import ArrayRecording
from flume.velocity.flowfield import accumulate_vectors, default_gaps
from flume.velocity.opticalflow import FlowParams, frame_features, pair_vectors
from flume.velocity.profile import fit_velocity_profile, gap_profiles, merge_gaps


def bare_loop(frames, fp: FlowParams) -> None:
    for f0, f1 in itertools.pairwise(frames):
        p0 = cv2.goodFeaturesToTrack(
            f0, fp.max_corners, fp.quality_level, fp.min_distance_px, blockSize=fp.block_size_px
        )
        cv2.calcOpticalFlowPyrLK(
            f0, f1, p0, None, winSize=(fp.win_size_px,) * 2, maxLevel=fp.pyramid_levels
        )


def checked_loop(frames, fp: FlowParams) -> None:
    """GFTT + the method's two LK calls (forward, then the backward check), nothing else: what any
    method with a forward-backward check on every vector costs at least."""
    for f0, f1 in itertools.pairwise(frames):
        pts = frame_features(f0, fp)
        pair_vectors(f0, f1, pts, fp)


def speed(n_pairs: int, repeats: int = 5) -> None:
    p = preset("Sh2W2r2.5", n_frames=n_pairs + 1, seed=0, intruder=False)
    scene = Scene(p)
    frames = [scene.frame(i) for i in range(p.n_frames)]
    fp = FlowParams(isolated_radius_px=p.d_s_px, max_displacement_px=p.d_s_px)
    loops = {
        "bare GFTT+LK loop": lambda: bare_loop(frames, fp),
        "GFTT+LK+backward check": lambda: checked_loop(frames, fp),
        "full method": lambda: accumulate_vectors(frames, fp, gaps=[1], mean_image=False),
    }
    wall = {k: [] for k in loops}
    cpu = {k: [] for k in loops}
    for _ in range(repeats):  # interleaved, best of: robust to other load on the machine
        for name, run in loops.items():
            t0, c0 = time.perf_counter(), time.process_time()
            run()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    w = {k: min(v) for k, v in wall.items()}
    c = {k: min(v) for k, v in cpu.items()}
    print(f"frames {frames[0].shape[1]}x{frames[0].shape[0]}, {n_pairs} pairs, best of {repeats}")
    for name in loops:
        print(
            f"{name:<24}: {n_pairs / w[name]:7.1f} pairs/s, CPU {1e3 * c[name] / n_pairs:6.2f} ms/pair"
        )
    bare, checked, full = (w[k] for k in loops)
    cb, cc, cf = (c[k] for k in loops)
    print(f"cost ratio full/bare = {full / bare:.2f} (CPU {cf / cb:.2f}; target <= 1.2)")
    print(
        f"of which the backward check: {checked / bare:.2f} (CPU {cc / cb:.2f}); filters, grid "
        f"and bookkeeping: {full / checked:.2f} (CPU {cf / cc:.2f})"
    )


def jittered(frame_of, jitter_px: float, seed: int = 0):
    """Frames shifted rigidly by an independent random sub-pixel offset each (std ``jitter_px``
    per axis): camera or flume vibration, the absolute floor of real sub-pixel velocimetry that
    averaging many vectors of one frame pair cannot remove."""
    if jitter_px <= 0:
        return frame_of

    def frame(i: int) -> np.ndarray:
        img = frame_of(i)
        jx, jy = np.random.default_rng([seed, i]).normal(0.0, jitter_px, 2)
        m = np.float32([[1, 0, jx], [0, 1, jy]])
        size = img.shape[::-1]
        return cv2.warpAffine(img, m, size, flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)

    return frame


def followed_to(prof, truth, min_depth_mm: float, tol: float = 0.2):
    """Deepest row [mm] and its velocity [m/s] down to which every finite row deeper than
    ``min_depth_mm`` is within ``tol`` of the truth (None if the first one is not)."""
    ok = prof[np.isfinite(prof.u_m_s) & (prof.depth_mm >= min_depth_mm)].sort_values("depth_mm")
    bad = ((ok.u_m_s / truth(ok.depth_mm) - 1).abs() > tol).to_numpy()
    n = int(np.argmax(bad)) if bad.any() else len(ok)
    if n == 0:
        return None
    last = ok.iloc[n - 1]
    return float(last.depth_mm), float(last.u_m_s)


def long_run(n_frames: int, out: str, jitter_px: float = 0.0) -> None:
    from flume.plots.style import new_figure, save_figure

    p = preset("Sh2W2r2.5", n_frames=n_frames, seed=0, intruder=False)
    p = dataclasses.replace(p, u_b_m_s=0.02)  # slow bed: deep layers need long gaps
    scene = Scene(p)

    fp = FlowParams(isolated_radius_px=p.d_s_px, max_displacement_px=p.d_s_px)
    t0 = time.perf_counter()
    acc = accumulate_vectors(
        ArrayRecording(jittered(scene.frame, jitter_px), n_frames),
        fp,
        gaps=default_gaps(n_frames, min_pairs=8),
        progress=True,
    )
    print(f"accumulated {acc.n_pairs} pairs in {time.perf_counter() - t0:.0f} s")
    lines = scene.truth_lines()
    cal = Calibration(
        p.mm_per_px,
        p.fps,
        p.flow_sign,
        p.width_px,
        origin_row_px=lines["bottom_row"] if p.bottom_visible else lines["bed_row"],
        bed_row_px=lines["bed_row"],
    )
    pg = gap_profiles(acc, cal, sigma_px=p.d_s_px / 8)
    pg["depth_mm"] = cal.h_b_mm - pg["z_mm"]
    multi = merge_gaps(pg, support_px=16 + p.d_s_px)
    multi["depth_mm"] = cal.h_b_mm - multi["z_mm"]
    single = merge_gaps(pg[pg.gap_frames == 1], support_px=16 + p.d_s_px)
    single["depth_mm"] = cal.h_b_mm - single["z_mm"]
    raw1 = pg[pg.gap_frames == 1]
    # from half a grain down (the fit range; the surface band is bench_velocity_accuracy's)
    print(f"every row from 0.5 d_s down within 20 % of the law (jitter {jitter_px} px/frame):")
    for name, prof in (
        ("raw gap 1 (every row)", raw1),
        ("single gap (trusted rows)", single),
        ("multi-gap", multi),
    ):
        reach = followed_to(prof, p.velocity_m_s, 0.5 * p.d_s_mm)
        if reach is None:
            print(f"  {name:26s}: not even at 0.5 d_s")
        else:
            print(f"  {name:26s}: to {reach[0] / p.d_s_mm:.1f} d_s, u = {reach[1]:.2e} m/s")
    fit = fit_velocity_profile(multi, depth_range_mm=(0.5 * p.d_s_mm, np.inf), min_vectors_row=20)
    print(f"multi-gap lambda = {fit.lambda_mm:.3f} mm (truth {p.lambda_mm:.3f})")
    fig, ax = new_figure(figsize=(4.5, 5.0))
    d = np.linspace(-0.5 * p.d_s_mm, multi.depth_mm.max(), 300)
    ax.plot(p.velocity_m_s(d), d, "k-", lw=1, label="truth")
    ax.plot(raw1.u_m_s.where(raw1.u_m_s > 0), raw1.depth_mm, "b.", ms=2, label="single gap")
    ax.plot(multi.u_m_s, multi.depth_mm, "r+", ms=3, label="multi-gap")
    ax.set_xscale("log")
    ax.invert_yaxis()
    ax.set_xlabel("u [m/s]")
    ax.set_ylabel("depth below the bed line [mm]")
    ax.legend(loc="lower left")
    print("figure:", save_figure(fig, out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--pairs", type=int, default=40)
    ap.add_argument("--long", type=int, default=0, metavar="N_FRAMES")
    ap.add_argument("--out", default="bench_velocity_multigap")
    ap.add_argument(
        "--jitter-px",
        type=float,
        default=0.0,
        help="random rigid shift of each frame of the long run, std per axis [px]",
    )
    args = ap.parse_args()
    speed(args.pairs)
    if args.long:
        long_run(args.long, args.out, args.jitter_px)


if __name__ == "__main__":
    main()
