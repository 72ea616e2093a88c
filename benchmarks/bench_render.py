"""Rendering speed of data_synthetic: frames/s at 1024 x 500 for two presets, as a ratio to
cv2.imwrite (PNG) of the same frames measured in the same process, plus a full
write_recording of 500 frames (the brief asks for well under a minute).

Usage: python benchmarks/bench_render.py [--frames N]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout
from data_synthetic import Scene, preset, write_recording


def bench(name: str, n: int, tmp: Path) -> None:
    t0 = time.perf_counter()
    scene = Scene(preset(name, n_frames=n, seed=0))
    t_init = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    frames = [scene.frame(i) for i in range(n)]
    t_render, c_render = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    for i, img in enumerate(frames):
        cv2.imwrite(str(tmp / f"{name}_{i:06d}.png"), img)
    t_png, c_png = time.perf_counter() - t0, time.process_time() - c0
    print(
        f"{name:10s} {frames[0].shape[1]}x{frames[0].shape[0]}, {len(scene.bx0)} beads: "
        f"init {t_init:.2f} s; render {n / t_render:6.1f} frames/s "
        f"({1e3 * c_render / n:.1f} ms CPU/frame); cv2.imwrite PNG {n / t_png:6.1f} frames/s "
        f"({1e3 * c_png / n:.1f} ms CPU/frame); render/imwrite ratio: wall "
        f"{t_render / t_png:.2f}, CPU {c_render / c_png:.2f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=100, help="frames per preset")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for name in ("Sh2W2r2.5", "bimodal2d"):
            bench(name, args.frames, tmp)
        t0 = time.perf_counter()
        write_recording(preset("Sh2W2r2.5", n_frames=500), tmp / "rec", fmt="png", progress=False)
        dt = time.perf_counter() - t0
        print(
            f"write_recording Sh2W2r2.5, 500 frames PNG + truth: {dt:.1f} s "
            f"({500 / dt:.1f} frames/s)"
        )


if __name__ == "__main__":
    main()
