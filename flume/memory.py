"""The C allocator's handling of freed memory, for the array-heavy loops over frames.

The frame loops (``--mode all`` detection above all) allocate and free the same few-megabyte
NumPy temporaries for every frame (ray profiles, sampling maps, per-disc pixel boxes). With
glibc's default, dynamic thresholds, a freed block of that size is often handed back to the
operating system (``munmap``, or a trim of the heap top), and the next frame's array of the same
size page-faults again on every page it writes: on the real 2D frames that tripled the cost of
the visible-fraction step and added ~20 % to the whole detection. :func:`keep_freed_memory`
fixes the thresholds (``mallopt``) so that such blocks come from, and return to, the heap.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

__all__ = ["keep_freed_memory"]

#: glibc's ``mallopt`` parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


@functools.cache
def keep_freed_memory(mmap_threshold_mb: int = 32, trim_threshold_mb: int = 64) -> bool:
    """Keep freed blocks of up to ``mmap_threshold_mb`` [MB] in the process heap, and up to
    ``trim_threshold_mb`` [MB] of free heap top before returning it to the system (process wide;
    once per process and arguments). Blocks above ``mmap_threshold_mb`` are still mapped and
    unmapped on their own, so a whole recording in memory is not held twice.

    Returns True where the thresholds were set (a glibc C library), False elsewhere (other C
    libraries: nothing is changed, and nothing but the speed depends on it)."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    mb = 1 << 20
    ok = mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold_mb * mb)) == 1
    return ok and mallopt(_M_TRIM_THRESHOLD, int(trim_threshold_mb * mb)) == 1
