"""A study worker's heap: keep the C allocator from holding on to the memory of past tasks.

glibc serves a block of 128 KiB or more with mmap and returns it to the system when freed,
but each time such a block is freed it raises that threshold to the block's size (up to
32 MiB), so from then on blocks of that size come from the heap, which is returned only from
its top. A worker that runs task after task (each allocating and freeing buffers of
megabytes: MuJoCo models and data, the runs' signals) then grows without bound: 12 MB per
task of 64 runs of 4 s, 899 MB after 5000 runs of a 10,000-run study (measured 2026-12-25,
benchmarks/monte_carlo.py). Fixing the threshold at its default stops the growth (1 MB per
task) at no measured cost in speed.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import sys

__all__ = ["MMAP_THRESHOLD", "cap_heap_growth"]

MMAP_THRESHOLD = 128 * 1024
"""Bytes from which a block is mmapped (glibc's default, made fixed)."""
_M_MMAP_THRESHOLD = -3  # malloc.h


@functools.cache
def cap_heap_growth() -> bool:
    """Fix glibc's mmap threshold at MMAP_THRESHOLD for this process (it affects only how
    large blocks are allocated, not what any computation gives). Returns whether it was set:
    False off Linux or on another C library (nothing to do there)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD))
