"""Velocity stage benchmark: speed against the bare OpenCV loop, and multi-gap depth on a long
synthetic recording.

    python benchmarks/bench_velocity.py                 # speed, 40 pairs of 1024x500 frames
    python benchmarks/bench_velocity.py --long 2048     # + multi-gap vs single gap figure

Speed: the bare loop is Shi-Tomasi + one forward pyramidal LK on the same pairs, nothing else; the
full method adds the backward check, the filters and the grid accumulation. Both run in this
process on frames rendered beforehand (rendering is not timed).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import time

import cv2
import numpy as np

from data_synthetic import Scene, preset
from flume.calibration import Calibration
from flume.io import ArrayRecording
from flume.opticalflow import FlowParams
from flume.profile import accumulate_vectors, default_gaps, gap_profiles, merge_gaps


def bare_loop(frames, fp: FlowParams) -> None:
    for f0, f1 in itertools.pairwise(frames):
        p0 = cv2.goodFeaturesToTrack(
            f0, fp.max_corners, fp.quality_level, fp.min_distance_px, blockSize=fp.block_size_px
        )
        cv2.calcOpticalFlowPyrLK(
            f0, f1, p0, None, winSize=(fp.win_size_px,) * 2, maxLevel=fp.pyramid_levels
        )


def speed(n_pairs: int, repeats: int = 5) -> None:
    p = preset("Sh2W2r2.5", n_frames=n_pairs + 1, seed=0, intruder=False)
    scene = Scene(p)
    frames = [scene.frame(i) for i in range(p.n_frames)]
    fp = FlowParams(isolated_radius_px=p.d_s_px, max_displacement_px=p.d_s_px)
    t_bare, t_full = [], []
    for _ in range(repeats):  # interleaved, best of: robust to other load on the machine
        t0 = time.perf_counter()
        bare_loop(frames, fp)
        t_bare.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        accumulate_vectors(frames, fp, gaps=[1], mean_image=False)
        t_full.append(time.perf_counter() - t0)
    b, f = min(t_bare), min(t_full)
    print(f"frames {frames[0].shape[1]}x{frames[0].shape[0]}, {n_pairs} pairs")
    print(f"bare GFTT+LK loop : {n_pairs / b:7.1f} pairs/s")
    print(f"full method       : {n_pairs / f:7.1f} pairs/s")
    print(f"cost ratio full/bare = {f / b:.2f} (target <= 1.5)")


def long_run(n_frames: int, out: str) -> None:
    from flume.plots._style import new_figure, save_figure
    from flume.profile import fit_exponential

    p = preset("Sh2W2r2.5", n_frames=n_frames, seed=0, intruder=False)
    p = dataclasses.replace(p, u_b_m_s=0.02)  # slow bed: deep layers need long gaps
    scene = Scene(p)

    fp = FlowParams(isolated_radius_px=p.d_s_px, max_displacement_px=p.d_s_px)
    t0 = time.perf_counter()
    acc = accumulate_vectors(
        ArrayRecording(scene.frame, n_frames),
        fp,
        gaps=default_gaps(n_frames, min_pairs=8),
        progress=True,
    )
    print(f"accumulated {acc.n_pairs} pairs in {time.perf_counter() - t0:.0f} s")
    lines = scene.truth_lines()
    cal = Calibration(
        p.mm_per_px,
        p.fps_hz,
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
    for name, prof in (("single gap (trusted rows)", single), ("multi-gap", multi)):
        ok = prof[np.isfinite(prof.u_m_s) & (prof.depth_mm > 0)]
        rel = (ok.u_m_s / p.velocity_m_s(ok.depth_mm) - 1).abs()
        good = ok[rel < 0.2]
        print(
            f"{name:26s}: within 20 % down to u = {good.u_m_s.min():.2e} m/s "
            f"(depth {good.depth_mm.max() / p.d_s_mm:.1f} d_s)"
        )
    rel1 = (raw1.u_m_s / p.velocity_m_s(raw1.depth_mm) - 1).abs()
    fail = raw1[(raw1.depth_mm > 0) & (rel1 > 0.2)].depth_mm.min()
    print(f"raw gap-1 profile first exceeds 20 % error at depth {fail / p.d_s_mm:.1f} d_s")
    fit = fit_exponential(multi, depth_range_mm=(0.5 * p.d_s_mm, np.inf), min_vectors_row=20)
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
    args = ap.parse_args()
    speed(args.pairs)
    if args.long:
        long_run(args.long, args.out)


if __name__ == "__main__":
    main()
