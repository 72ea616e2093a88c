"""Benchmark: intruder-mode tracking speed against the bare cost of reading the same TIFF frames.

For each preset (``--presets``, default a light bed ``Sh1W1r2.5``, W/d_s = 3, and two dense ones,
``Sh2W2r2.5`` and the darkest of the nuisance sweep ``sweep0``, W/d_s = 7.5) a synthetic
recording of ``--frames`` frames (default 3,000) of 1024 x 500 is rendered once into the
synthetic cache folder (``data_synthetic.cache_dir()``) as a folder of uncompressed single-page
TIFF files, like the real recordings, then, in the same process:

1. raw read: ``Recording.iter_frames`` over every frame, nothing else;
2. tracking: :func:`flume.tracking.intruder.track_intruder` over the same frames (same reader,
   same prefetch);

and prints frames/s of both, their ratio (target >= 0.5, and >= 1,000 frames/s), the process CPU
time per frame of both (the machine may be shared: wall-clock rates then depend on the other
load), how many frames took the fast path / a window search / a full-frame search, and the
centre error against the truth on fully visible frames. Accuracy per preset:
``benchmarks/bench_track_accuracy.py``.

Run: ``python benchmarks/bench_track.py [--frames N] [--presets NAME ...]``.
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
    out = cache_dir() / f"bench_track_{preset_name}_{n_frames}_s{seed}_slow_tif_{_render_key(p)}"
    frames = out / "frames"
    truth_path = out / "truth_intruder.csv"
    done = out / "COMPLETE"
    if not done.exists():
        frames.mkdir(parents=True, exist_ok=True)
        scene = Scene(p)
        t0 = time.perf_counter()
        for i in range(n_frames):
            f = frames / f"frame_{i:07d}.tif"
            if not f.exists():
                cv2.imwrite(str(f), scene.frame(i), [cv2.IMWRITE_TIFF_COMPRESSION, 1])
            if i % 1000 == 0:
                print(f"rendering {i}/{n_frames} ({time.perf_counter() - t0:.0f} s)", flush=True)
        scene.truth_intruder().to_csv(truth_path, index=False)
        done.write_text("ok\n")
    return frames, pd.read_csv(truth_path), p.d_l_px


def _render_key(p) -> str:
    """Hash of the scene parameters and the renderer's source: a changed renderer re-renders."""
    import hashlib
    import json

    root = Path(__file__).resolve().parents[1] / "data_synthetic"
    src = "".join((root / f).read_text() for f in ("scene.py", "render.py", "params.py"))
    return hashlib.sha1((json.dumps(p.to_dict(), sort_keys=True) + src).encode()).hexdigest()[:10]


def bench(preset_name: str, n_frames: int) -> dict:
    from flume.io import Recording
    from flume.tracking.intruder import track_intruder

    folder, truth, d_px = ensure_recording(preset_name, n_frames)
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
    m = truth.merge(det, on="frame", how="left", suffixes=("_t", ""))
    err = np.hypot(m["x_px"] - m["x_px_t"], m["y_px"] - m["y_px_t"])
    free = (m["visible_fraction_t"] > 0.999).to_numpy()
    found = np.isfinite(err.to_numpy())
    e = err[free & found]
    return {
        "preset": preset_name,
        "frames": n,
        "read_fps": round(n / t_read),
        "track_fps": round(n / t_track),
        "ratio": round(t_read / t_track, 2),
        "read_cpu_ms": round(1e3 * c_read / n, 3),
        "track_cpu_ms": round(1e3 * c_track / n, 3),
        "fast/window/full": "/".join(str(v) for v in det.attrs["searches"].values()),
        "found_free": f"{int((free & found).sum())}/{int(free.sum())}",
        "med_px": round(float(np.median(e)), 3) if len(e) else np.nan,
        "p99_px": round(float(np.percentile(e, 99)), 3) if len(e) else np.nan,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--presets", nargs="+", default=["Sh1W1r2.5", "Sh2W2r2.5", "sweep0"])
    args = ap.parse_args(argv)
    rows = [bench(name, args.frames) for name in args.presets]
    pd.set_option("display.width", 200)
    print(pd.DataFrame(rows).to_string(index=False))
    print("targets: track_fps >= 1000 and ratio (tracking / raw read rate) >= 0.5")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
