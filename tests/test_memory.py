"""flume.memory.keep_freed_memory: freed few-MB arrays are reused from the heap instead of being
returned to the system and page-faulted again (run in fresh interpreters: the setting is process
wide)."""

from __future__ import annotations

import platform
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

_FAULTS = """
import resource, sys
import numpy as np
sys.path.insert(0, {root!r})
from flume.memory import keep_freed_memory
if {keep}:
    assert keep_freed_memory()
def frame():
    # three 8 MB temporaries of one frame, written in full and freed: 24 MB of free heap top,
    # more than glibc's dynamic trim threshold (twice the largest block seen)
    a = np.ones(1_000_000)
    b = np.ones(1_000_000)
    c = np.ones(1_000_000)
    del c, b, a
frame()  # the thresholds settle
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(40):
    frame()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(keep: bool) -> int:
    code = _FAULTS.format(root=str(ROOT), keep=keep)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's mallopt")
def test_freed_arrays_are_not_faulted_again():
    pages = 8_000_000 // 4096  # of one array
    default = _faults(False)
    kept = _faults(True)
    # by default the 40 frames fault on the pages of 10 arrays at least (~27 measured); kept,
    # they are reused: fewer faults than one array has pages (0 measured)
    assert default > 10 * pages
    assert kept < pages
