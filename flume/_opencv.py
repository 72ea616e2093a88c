"""OpenCV process settings shared by the streaming stages."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import cv2

__all__ = ["single_threaded"]


@contextmanager
def single_threaded() -> Iterator[None]:
    """Run OpenCV single-threaded inside the block, then restore its thread count.

    The streaming loops call OpenCV on one frame (pair) at a time while a read-ahead thread decodes
    the next frames. OpenCV's worker pool barely speeds up these calls, but its workers spin after
    each one and take the core that the reader and the NumPy steps need: measured by
    ``benchmarks/bench_track.py`` (~0.3 ms of CPU per frame) and ``benchmarks/bench_velocity.py``
    (more pairs per second single-threaded than with two threads).
    """
    n = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(n)
