"""Benchmark: ``--mode all`` detection on the real frames in one thread, two threads and a pool
of two processes (frames split between the workers), wall frames/s with the load average
next to each number.

Why: the detection is NumPy and OpenCV calls over the ~21,000 rays of a frame; those release
the GIL, so two frames at once in threads may overlap on a second core, and two processes
surely do (no GIL at all) at the cost of sending the frames and tables between them. On a
shared machine the gain depends on how many cores are idle: the script prints the 1-minute
load average before and after every measurement, and the same-process ratios against the
one-thread run (``threads2/serial``, ``procs2/serial``) taken right before.

The detections of every variant are checked against the serial ones (same rows, same centres
to the last bit: each frame is detected by the same code, only the scheduling differs).

``--cv2-threads 1`` (OpenCV single-threaded in every process, to keep two processes from
oversubscribing two cores) shows an OpenCV defect: ``cv2.distanceTransform`` with
``DIST_MASK_PRECISE`` then returns maps that alternate by 1 ulp from call to call (OpenCV 5.1.0),
the distance-map peaks and so the candidates change, and the detections are not the same from
run to run (the check prints False).

Run: ``python benchmarks/bench_track_all_parallel.py [--frames 20] [--rounds 2] [--cv2-threads N]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

REAL_DIR = Path("/work/shared/real/beadtracking-2d-flume")
D_PX = 6.0 / 0.2056

_STATE: dict = {}


def _load(n_frames: int):
    import cv2

    files = sorted(REAL_DIR.glob("BaumerBim*.tif"))[:n_frames]
    frames = np.stack([cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files])
    base = cv2.imread(str(REAL_DIR / "sequence_base_mask.tif"), cv2.IMREAD_GRAYSCALE)
    base_top = int(np.argmax((base > 0).any(axis=1))) if base is not None else None
    return frames, base_top


def _setup(frames, base_top, cv2_threads=None):
    """The per-recording state of :func:`flume.tracking.every_bead.iter_detect_all`: the levels
    of the first frame and the ray geometry (in each worker process once)."""
    from flume.memory import keep_freed_memory
    from flume.tracking.candidates import estimate_levels
    from flume.tracking.refine import RayGeometry

    keep_freed_memory()  # as iter_detect_all does
    if cv2_threads is not None:
        import cv2

        cv2.setNumThreads(cv2_threads)
    _STATE.update(
        frames=frames,
        base_top=base_top,
        levels=estimate_levels(frames[0], diameter_px=D_PX),
        rays=RayGeometry.for_radius(0.5 * D_PX),
    )


def _detect(i: int) -> pd.DataFrame:
    from flume.tracking.every_bead import detect_opaque_beads

    s = _STATE
    det = detect_opaque_beads(
        s["frames"][i],
        diameter_px=D_PX,
        levels=s["levels"],
        max_row=s["base_top"],
        rays=s["rays"],
    )
    det.insert(0, "frame", i)
    return det


def _timed(run, n: int) -> tuple[pd.DataFrame, dict]:
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    det = pd.concat(run(), ignore_index=True)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return det, {
        "fps": round(n / wall, 2),
        "cpu_ms_per_frame_this_process": round(1e3 * cpu / n, 1),
        "load_before": round(load0, 2),
        "load_after": round(os.getloadavg()[0], 2),
    }


def _same(a: pd.DataFrame, b: pd.DataFrame) -> bool:
    return len(a) == len(b) and bool(
        (a["frame"].values == b["frame"].values).all()
        and (a["x_px"].values == b["x_px"].values).all()
        and (a["y_px"].values == b["y_px"].values).all()
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--cv2-threads", type=int, default=None, help="OpenCV threads per process")
    a = ap.parse_args(argv)
    frames, base_top = _load(a.frames)
    _setup(frames, base_top, a.cv2_threads)
    idx = list(range(len(frames)))
    _detect(0)  # imports, first-call costs
    print(f"cores: {os.cpu_count()}, frames: {len(frames)}, OpenCV threads: {a.cv2_threads}")
    with (
        ThreadPoolExecutor(2) as threads,
        ProcessPoolExecutor(
            2, initializer=_setup, initargs=(frames, base_top, a.cv2_threads)
        ) as procs,
    ):
        list(procs.map(_detect, [0, 1]))  # start the workers, their imports
        for rnd in range(a.rounds):
            ref, serial = _timed(lambda: [_detect(i) for i in idx], len(idx))
            det_t, thr = _timed(lambda: list(threads.map(_detect, idx)), len(idx))
            det_p, prc = _timed(lambda: list(procs.map(_detect, idx, chunksize=2)), len(idx))
            print(f"round {rnd}: serial {serial}")
            print(f"round {rnd}: 2 threads {thr}, same detections: {_same(ref, det_t)}")
            print(f"round {rnd}: 2 processes {prc}, same detections: {_same(ref, det_p)}")
            print(
                f"round {rnd}: threads2/serial {thr['fps'] / serial['fps']:.2f}, "
                f"procs2/serial {prc['fps'] / serial['fps']:.2f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
