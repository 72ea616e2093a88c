"""Benchmark: intruder-mode tracking speed against the bare cost of reading the same frames.

A long synthetic recording (``--frames``, default 20,000 frames of 1024 x 500, preset Sh2W2r2.5) is
rendered once into the synthetic cache folder (``data_synthetic.cache_dir()``) as a folder of
uncompressed BMP files (PNG decoding alone costs ~3 ms per frame, which would hide the tracker's
cost; the multi-page TIFF reader of ``flume.io`` seeks from the first page at each read), then:

1. raw read: ``Recording.iter_frames`` over every frame, nothing else;
2. tracking: :func:`flume.intruder_tracker.track_intruder` over the same frames (same reader, same prefetch);

and prints frames/s of both, their ratio (target >= 0.5), the process CPU time per frame of both
(the machine may be shared: wall-clock rates then depend on the other load) and the centre error
against the truth. Accuracy per preset: ``benchmarks/bench_track_accuracy.py``.

Run: ``python benchmarks/bench_track.py [--frames N] [--preset NAME]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout


def ensure_recording(
    preset_name: str, n_frames: int, seed: int = 0
) -> tuple[Path, pd.DataFrame, float]:
    from data_synthetic import Scene, cache_dir, preset

    # slow advection so that the intruder stays in the ROI for the whole recording (an hour-long
    # experiment sees it all the time): streamwise speed = 80 % of the ROI width over the recording
    p = preset(preset_name, n_frames=n_frames, seed=seed)
    u = 0.8 * p.width_px * p.mm_per_px * 1e-3 / (n_frames / p.fps)
    p = preset(preset_name, n_frames=n_frames, seed=seed, intruder_u_m_s=u, start_x_frac=0.1)
    out = cache_dir() / f"bench_track_{preset_name}_{n_frames}_s{seed}_slow"
    frames = out / "frames"
    truth_path = out / "truth_intruder.csv"
    done = out / "COMPLETE"
    if not done.exists():
        frames.mkdir(parents=True, exist_ok=True)
        scene = Scene(p)
        t0 = time.perf_counter()
        for i in range(n_frames):
            f = frames / f"frame_{i:07d}.bmp"
            if not f.exists():
                cv2.imwrite(str(f), scene.frame(i))
            if i % 1000 == 0:
                print(f"rendering {i}/{n_frames} ({time.perf_counter() - t0:.0f} s)", flush=True)
        scene.truth_intruder().to_csv(truth_path, index=False)
        done.write_text("ok\n")
    return frames, pd.read_csv(truth_path), p.d_l_px


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20_000)
    ap.add_argument("--preset", default="Sh2W2r2.5")
    args = ap.parse_args(argv)

    from flume.intruder_tracker import track_intruder
    from flume.io import Recording

    folder, truth, d_px = ensure_recording(args.preset, args.frames)
    rec = Recording(folder)
    n = len(rec)
    # warm the page cache once so that both passes read from memory, not from the disk
    for _ in rec.iter_frames(0, n):
        pass
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in rec.iter_frames(0, n):
        pass
    t_read, c_read = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    det = track_intruder(rec, diameter_px=d_px, progress=False)
    t_track, c_track = time.perf_counter() - t0, time.process_time() - c0
    m = truth.merge(det, on="frame", suffixes=("_t", ""))
    err = np.hypot(m["x_px"] - m["x_px_t"], m["y_px"] - m["y_px_t"])
    seen = truth["visible_fraction"] > 0.999
    print(f"recording: {folder} ({n} frames {rec.shape[1]}x{rec.shape[0]})")
    # CPU time of the process (both threads): the machine may be shared, wall time is not alone
    print(f"raw read : {n / t_read:8.0f} frames/s, CPU {1e3 * c_read / n:.3f} ms/frame")
    print(f"tracking : {n / t_track:8.0f} frames/s, CPU {1e3 * c_track / n:.3f} ms/frame")
    print(f"tracking CPU beyond reading: {1e3 * (c_track - c_read) / n:.3f} ms/frame")
    print(f"ratio tracking/read: {t_read / t_track:.2f} (target >= 0.5)")
    print(
        f"found {len(det)}/{n} frames ({seen.sum()} unoccluded in truth); centre error median "
        f"{np.median(err):.3f} px, p99 {np.percentile(err, 99):.3f} px, max {err.max():.3f} px"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
