"""Benchmark: intruder-mode tracking speed against the bare cost of reading the same TIFF frames.

For each preset (``--presets``, default a light bed ``Sh1W1r2.5``, W/d_s = 3, and two dense ones,
``Sh2W2r2.5`` and the darkest of the nuisance sweep ``sweep0``, W/d_s = 7.5) a synthetic
recording of ``--frames`` frames (default 3,000) of 1024 x 500 is rendered once into the
synthetic cache folder (``data_synthetic.cache_dir()``) as a folder of uncompressed single-page
TIFF files, like the real recordings, then, in the same process:

1. bare read: the fastest bare library loop over the same files (``benchmarks/bare_read.py``:
   tifffile, ``cv2.imread``), the baseline every ratio divides by;
2. reader: ``Recording.iter_frames`` over every frame, nothing else;
3. tracking: :func:`flume.tracking.intruder.track_intruder` over the first ``n / 2`` frames and
   over all ``n``; the marginal rate ``(n - n/2) / (t(n) - t(n/2))`` leaves out the start-up.

It prints frames/s of each, ``reader/bare`` and ``marginal/bare`` (target >= 0.6), the process
CPU time per frame, over the whole run and over the marginal frames, and that of the tracking
thread alone (the machine may be shared: wall-clock rates then depend on the other load),
how many frames took the fast path / a window search / a full-frame search, and the centre error
against the truth on fully visible frames. With ``--fixed``, the wall time of a ``python -m flume
track`` run on 200 frames beyond interpreter start-up and those frames' marginal cost (target
< 1.5 s), with and without figures, in wall time and in CPU time. Accuracy per preset: ``benchmarks/bench_track_accuracy.py``.

Every timed loop and command is the best of ``--repeats`` runs (default 3), the bare read as
the rest.

Run: ``python benchmarks/bench_track.py [--frames N] [--presets NAME ...] [--fixed] [--repeats R]``.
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
sys.path.insert(0, str(Path(__file__).resolve().parent))  # bare_read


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


def _track_time(rec, d_px: float, stop: int) -> tuple[float, float, float, object]:
    """Wall time, process CPU time, CPU time of the tracking (calling) thread alone [s]."""
    from flume.tracking.intruder import track_intruder

    t0, c0, h0 = time.perf_counter(), time.process_time(), time.thread_time()
    det = track_intruder(rec, diameter_px=d_px, stop=stop, progress=False)
    return time.perf_counter() - t0, time.process_time() - c0, time.thread_time() - h0, det


def _best(runs: list[tuple]) -> tuple:
    """The run of least wall time among repeats (the one the other load disturbed least)."""
    return min(runs, key=lambda r: r[0])


def bench(preset_name: str, n_frames: int, repeats: int = 3) -> dict:
    from bare_read import bare_read, fastest

    from flume.io import Recording

    folder, truth, d_px = ensure_recording(preset_name, n_frames)
    files = sorted(folder.glob("*.tif"))[:n_frames]
    rec = Recording(folder)
    n = min(len(rec), n_frames)
    # warm the page cache once so that every pass reads from memory, not from the disk
    for _ in rec.iter_frames(0, n):
        pass
    bare = bare_read(files, repeats=repeats)
    bare_name, bare_fps = fastest(bare)
    t_read = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in rec.iter_frames(0, n):
            pass
        t_read = min(t_read, time.perf_counter() - t0)
    # the marginal cost: a run of n frames minus a run of n / 2 (the start-up, the first
    # full-frame search and the thread start are in both); each the best of the repeats, as
    # the bare read, so that a burst of other load on a shared machine is left out of both
    t_half, c_half, h_half, _ = _best([_track_time(rec, d_px, n // 2) for _ in range(repeats)])
    t_track, c_track, h_track, det = _best([_track_time(rec, d_px, n) for _ in range(repeats)])
    marginal_fps = (n - n // 2) / max(t_track - t_half, 1e-9)
    m = truth.merge(det, on="frame", how="left", suffixes=("_t", ""))
    err = np.hypot(m["x_px"] - m["x_px_t"], m["y_px"] - m["y_px_t"])
    free = (m["visible_fraction_t"] > 0.999).to_numpy()
    found = np.isfinite(err.to_numpy())
    e = err[free & found]
    return {
        "preset": preset_name,
        "frames": n,
        "bare_fps": round(bare_fps),
        "bare_loop": bare_name,
        "cv2_fps": round(bare["cv2.imread"]),
        "reader_fps": round(n / t_read),
        "reader/bare": round(n / t_read / bare_fps, 2),
        "track_fps": round(n / t_track),
        "marginal_fps": round(marginal_fps),
        "marginal/bare": round(marginal_fps / bare_fps, 2),
        "track_cpu_ms": round(1e3 * c_track / n, 3),
        # CPU per frame of the marginal frames: both threads, and the tracking thread alone
        "marg_cpu_ms": round(1e3 * (c_track - c_half) / (n - n // 2), 3),
        "marg_thread_ms": round(1e3 * (h_track - h_half) / (n - n // 2), 3),
        "fast/window/full": "/".join(str(v) for v in det.attrs["searches"].values()),
        "found_free": f"{int((free & found).sum())}/{int(free.sum())}",
        "med_px": round(float(np.median(e)), 3) if len(e) else np.nan,
        "p99_px": round(float(np.percentile(e, 99)), 3) if len(e) else np.nan,
    }


def fixed_cost(
    preset_name: str, n_frames: int, marginal_fps: float, marginal_cpu_ms: float, figures: bool
) -> dict:
    """Wall time of ``python -m flume track`` on the first frames of the bench recording
    beyond interpreter start-up and the frames' marginal cost: imports, set-up, figures."""
    import shutil
    import subprocess
    import tempfile

    import tomllib

    from data_synthetic import preset
    from data_synthetic.writer import experiment_toml

    folder, _, _ = ensure_recording(preset_name, n_frames)
    p = preset(preset_name, n_frames=n_frames, seed=0)
    root = Path(__file__).resolve().parents[1]
    n_short = 200
    with tempfile.TemporaryDirectory() as tmp:
        short = Path(tmp) / "frames"
        short.mkdir()
        for f in sorted(folder.glob("*.tif"))[:n_short]:
            shutil.copy(f, short / f.name)
        toml = Path(tmp) / "exp.toml"
        toml.write_text(experiment_toml(p, str(short)))
        tomllib.loads(toml.read_text())
        run = Path(tmp) / "run"
        cmd = [sys.executable, "-m", "flume", "-q"]
        subprocess.run([*cmd, "lines", str(toml), "--out", str(run)], cwd=root, check=True)
        t0, c0 = time.perf_counter(), _children_cpu()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        t_python, c_python = time.perf_counter() - t0, _children_cpu() - c0
        extra = [] if figures else ["--no-figures"]
        t0, c0 = time.perf_counter(), _children_cpu()
        subprocess.run(
            [*cmd, "track", str(toml), "--out", str(run), "--mode", "intruder", *extra],
            cwd=root,
            check=True,
            stdout=subprocess.DEVNULL,
        )
        t_run, c_run = time.perf_counter() - t0, _children_cpu() - c0
    fixed = t_run - t_python - n_short / marginal_fps
    return {
        "figures": figures,
        "run_s": round(t_run, 2),
        "python_s": round(t_python, 2),
        "frames": n_short,
        "fixed_s": round(fixed, 2),
        # the same in CPU time (user + system of the child), which the other load disturbs less
        "fixed_cpu_s": round(c_run - c_python - n_short * marginal_cpu_ms * 1e-3, 2),
    }


def _children_cpu() -> float:
    """User + system CPU time [s] of the finished child processes so far."""
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--presets", nargs="+", default=["Sh1W1r2.5", "Sh2W2r2.5", "sweep0"])
    ap.add_argument("--fixed", action="store_true", help="also time a `flume track` run")
    ap.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="best of this many runs of every timed loop and command (default 3)",
    )
    args = ap.parse_args(argv)
    rows = [bench(name, args.frames, args.repeats) for name in args.presets]
    pd.set_option("display.width", 250)
    pd.set_option("display.max_columns", 30)
    print(pd.DataFrame(rows).to_string(index=False))
    print(
        "bare_fps: the fastest bare loop over the same files (benchmarks/bare_read.py); "
        "marginal_fps: (n - n/2) frames over (t(n) - t(n/2)); target marginal/bare >= 0.6"
    )
    if args.fixed:
        r = rows[-1]
        for figures in (True, False):
            runs = [
                fixed_cost(r["preset"], args.frames, r["marginal_fps"], r["marg_cpu_ms"], figures)
                for _ in range(args.repeats)
            ]
            fc = min(runs, key=lambda f: f["fixed_s"])
            print("fixed cost of `flume track` beyond python start-up:", fc, "(target < 1.5 s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
