"""Benchmark of the lines stage: 1,000 frames of 1024 x 500 against a raw read of the same frames.

Renders a few distinct synthetic frames (preset Sh2W2r2.5), writes them cyclically as 1,000 PNG
files in a temporary folder, then times, in the same process:

- raw read: ``Recording.iter_frames`` over every frame (decoding only);
- ``flume.lines.measure.detect_lines`` with ``n_frames=1000`` (water line per frame, mean/variance images,
  bed line);

and prints both times, frames/s and their ratio. Run: ``python benchmarks/bench_lines.py [N_FRAMES]``.

The comparison is like for like: both go through the same ``Recording`` of the same PNG files
(already in the page cache, written just before) with the same ``iter_frames`` read-ahead thread
(default ``prefetch``), so the ratio is the cost of the stage over decoding alone. The stage also
reads its 24-frame probe (``estimate_surface_band``) once more, about 2 % of the frames. On a
machine with two cores the ratio can only approach 1 if the per-frame processing runs in the
caller's thread while the read-ahead thread decodes; ``processing only`` (frames in memory)
shows that part alone.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import cv2
import tomllib

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout


def main(n_frames: int = 1000, n_distinct: int = 24) -> None:
    import data_synthetic as ds
    from data_synthetic.writer import experiment_toml
    from flume.config import experiment_from_dict
    from flume.io import ArrayRecording, Recording
    from flume.lines.measure import detect_lines

    p = ds.preset("Sh2W2r2.5", n_frames=n_distinct, seed=0)
    scene = ds.Scene(p)
    distinct = [scene.frame(i) for i in range(n_distinct)]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "frames"
        folder.mkdir()
        for i in range(n_frames):
            cv2.imwrite(str(folder / f"frame_{i:05d}.png"), distinct[i % n_distinct])
        exp = experiment_from_dict(tomllib.loads(experiment_toml(p, str(folder))))
        rec = Recording(folder)
        t0 = time.perf_counter()
        for _ in rec.iter_frames():
            pass
        t_read = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = detect_lines(rec, exp, n_frames=n_frames, progress=False)
        t_lines = time.perf_counter() - t0
    # the processing alone, frames already in memory (what a faster reader would approach)
    mem = ArrayRecording(lambda i: distinct[i % len(distinct)], n_frames)
    t0 = time.perf_counter()
    detect_lines(mem, exp, n_frames=n_frames, progress=False)
    t_mem = time.perf_counter() - t0
    print(f"frames: {n_frames} of {distinct[0].shape[1]}x{distinct[0].shape[0]} px")
    print(
        f"processing only (frames in memory): {t_mem:6.2f} s ({1e3 * t_mem / n_frames:.2f} ms/frame)"
    )
    for what, t in (("raw read:    ", t_read), ("detect_lines:", t_lines)):
        print(
            f"{what}  {t:6.2f} s ({1e3 * t / n_frames:.2f} ms/frame, {n_frames / t:.0f} frames/s)"
        )
    print(f"ratio lines / raw read: {t_lines / t_read:.2f}")
    print(f"h_w = {res['h_w_mm']:.3f} mm (truth {p.h_w_mm} mm)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1000)
