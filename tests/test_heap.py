"""runtime.heap: after the cap, glibc serves a block of 1 MiB by mmap (given back when freed)
even after a larger block was freed, where its dynamic threshold would have moved it into the
heap. Checked on glibc's own chunk header: a chunk's size word, just before the pointer
malloc returns, has bit 1 (IS_MMAPPED) set for a chunk mmap served."""

from __future__ import annotations

import platform
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
    reason="glibc's mallopt and chunk header",
)

# Each probe runs in a fresh process: set up the threshold (MODE), free a 4 MiB block, allocate
# 1 MiB with libc's malloc and print whether glibc mmapped it.
PROBE = textwrap.dedent(
    """
    import ctypes, ctypes.util, sys
    from delta_sim.runtime.heap import cap_heap_growth
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mode = sys.argv[1]
    if mode in ("raised", "raised-then-cap"):
        libc.mallopt(-3, 8 << 20)  # M_MMAP_THRESHOLD: 8 MiB, as a freed 8 MiB block would
    if mode in ("cap", "raised-then-cap"):
        assert cap_heap_growth() is True
    libc.free(libc.malloc(4 << 20))
    p = libc.malloc(1 << 20)
    print("mmapped" if ctypes.c_size_t.from_address(p - 8).value & 2 else "heap")
    """
)


def _where(mode: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", PROBE, mode], capture_output=True, text=True, check=True
    )
    return out.stdout.strip()


def test_the_cap_keeps_a_large_block_mmapped_whatever_the_threshold_was() -> None:
    # The probe tells the two apart: a threshold of 8 MiB puts the 1 MiB block in the heap.
    assert _where("raised") == "heap"
    # The cap sets the threshold back to 128 KiB and keeps it there, also after the freed
    # 4 MiB block that would raise glibc's dynamic threshold past 1 MiB.
    assert _where("raised-then-cap") == "mmapped"
    assert _where("cap") == "mmapped"


def test_the_cap_is_set_once_per_process_and_says_so() -> None:
    from delta_sim.runtime.heap import cap_heap_growth

    assert cap_heap_growth() is cap_heap_growth() is True
