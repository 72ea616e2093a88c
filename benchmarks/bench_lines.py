"""Benchmark of the lines stage: 1,000 frames of 1024 x 500 against a raw read of the same frames.

Renders a few distinct synthetic frames (preset Sh2W2r2.5), writes them cyclically as 1,000
uncompressed TIFF files (the cameras' format) in a temporary folder, then times, in the same
process:

- bare read: the fastest bare library loop over the same files (``benchmarks/bare_read.py``:
  tifffile or ``cv2.imread``), the baseline;
- reader: ``Recording.iter_frames`` over every frame (decoding only);
- ``flume.lines.measure.detect_lines`` with ``n_frames=1000`` (water line per frame,
  mean/variance images, bed line);

and prints the times, frames/s and the ratios to the bare read (target lines / bare <= 1.2).
Run: ``python benchmarks/bench_lines.py [N_FRAMES]``.

The files are in the page cache (written just before); the stage reads them through the
``iter_frames`` read-ahead thread (default ``prefetch``), so the ratio is the cost of the stage
over the fastest decoding of the same files. The stage also reads its 24-frame probe
(``estimate_surface_band``) once more, about 2 % of the frames. On a machine with two cores the
ratio can only approach 1 if the per-frame processing runs in the caller's thread while the
read-ahead thread decodes; ``processing only`` (frames in memory) shows that part alone.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import cv2
import tomllib

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout
sys.path.insert(0, str(Path(__file__).resolve().parent))  # bare_read


def main(n_frames: int = 1000, n_distinct: int = 24) -> None:
    from bare_read import bare_read, fastest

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
            cv2.imwrite(
                str(folder / f"frame_{i:05d}.tif"),
                distinct[i % n_distinct],
                [cv2.IMWRITE_TIFF_COMPRESSION, 1],
            )
        exp = experiment_from_dict(tomllib.loads(experiment_toml(p, str(folder))))
        rates = bare_read(sorted(folder.glob("*.tif")))
        bare_name, bare_fps = fastest(rates)
        t_bare = n_frames / bare_fps
        rec = Recording(folder)
        t0 = time.perf_counter()
        for _ in rec.iter_frames():
            pass
        t_read = time.perf_counter() - t0
        t0, c0 = time.perf_counter(), time.process_time()
        res = detect_lines(rec, exp, n_frames=n_frames, progress=False)
        t_lines, c_lines = time.perf_counter() - t0, time.process_time() - c0
    # the processing alone, frames already in memory (what a faster reader would approach);
    # CPU time of the process, which the other load of a shared machine disturbs less
    mem = ArrayRecording(lambda i: distinct[i % len(distinct)], n_frames)
    t0, c0 = time.perf_counter(), time.process_time()
    detect_lines(mem, exp, n_frames=n_frames, progress=False)
    t_mem, c_mem = time.perf_counter() - t0, time.process_time() - c0
    print(f"frames: {n_frames} of {distinct[0].shape[1]}x{distinct[0].shape[0]} px")
    print(
        f"processing only (frames in memory): {t_mem:6.2f} s ({1e3 * t_mem / n_frames:.2f} ms/frame,"
        f" CPU {1e3 * c_mem / n_frames:.2f} ms/frame)"
    )
    print(f"detect_lines CPU (read-ahead thread included): {1e3 * c_lines / n_frames:.2f} ms/frame")
    print(f"bare loops (frames/s): {', '.join(f'{k} {v:.0f}' for k, v in rates.items())}")
    for what, t in (
        (f"bare read ({bare_name}):", t_bare),
        ("reader:", t_read),
        ("detect_lines:", t_lines),
    ):
        print(
            f"{what:<28} {t:6.2f} s ({1e3 * t / n_frames:.2f} ms/frame, {n_frames / t:.0f} frames/s)"
        )
    print(f"ratio reader / bare read: {t_read / t_bare:.2f}")
    print(f"ratio lines / bare read: {t_lines / t_bare:.2f} (target <= 1.2)")
    print(f"h_w = {res['h_w_mm']:.3f} mm (truth {p.h_w_mm} mm)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1000)
