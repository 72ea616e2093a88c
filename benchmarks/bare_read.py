"""The fastest bare library loop reading the frames of a recording: the baseline of the reader
benchmarks (``bench_track.py``, ``bench_lines.py``, ``bench_long.py``).

Each candidate decodes every frame in one plain loop, in the caller's thread, nothing else:

- a folder of TIFF files: ``tifffile.TiffFile(path).pages[0].asarray()``, ``tifffile.imread``
  and ``cv2.imread(path, IMREAD_UNCHANGED)``;
- any other image folder: ``cv2.imread``;
- a video: ``cv2.VideoCapture.read`` in sequence.

:func:`bare_read` returns the rate of each and the fastest, which the benchmarks divide by.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2


def _tifffile_page(path: str):
    import tifffile

    with tifffile.TiffFile(path) as tif:
        return tif.pages[0].asarray()


def _tifffile_imread(path: str):
    import tifffile

    return tifffile.imread(path)


def _cv2_imread(path: str):
    return cv2.imread(path, cv2.IMREAD_UNCHANGED)


def candidates(files: Sequence[Path]) -> dict[str, Callable[[str], object]]:
    """The bare per-file decoders that apply to ``files``."""
    out: dict[str, Callable[[str], object]] = {"cv2.imread": _cv2_imread}
    if files and Path(files[0]).suffix.lower() in (".tif", ".tiff"):
        out = {"tifffile page": _tifffile_page, "tifffile.imread": _tifffile_imread, **out}
    return out


def bare_read(files: Sequence[Path], repeats: int = 1) -> dict[str, float]:
    """frames/s of each bare loop over ``files`` (best of ``repeats``), and ``"fastest"``
    (its name in ``"fastest_name"`` is left to :func:`fastest`)."""
    names = [str(f) for f in files]
    rates: dict[str, float] = {}
    for label, read in candidates(files).items():
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            for p in names:
                read(p)
            best = min(best, time.perf_counter() - t0)
        rates[label] = len(names) / best
    return rates


def bare_video_read(path: Path, n: int | None = None) -> float:
    """frames/s of a bare ``cv2.VideoCapture.read`` loop over the first ``n`` frames."""
    cap = cv2.VideoCapture(str(path))
    t0 = time.perf_counter()
    k = 0
    while n is None or k < n:
        ok, _ = cap.read()
        if not ok:
            break
        k += 1
    cap.release()
    return k / (time.perf_counter() - t0)


def fastest(rates: dict[str, float]) -> tuple[str, float]:
    """The fastest bare loop: ``(name, frames/s)``."""
    name = max(rates, key=rates.get)
    return name, rates[name]
