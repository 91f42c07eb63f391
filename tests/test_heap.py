"""runtime.heap: a study worker's large blocks stay mmapped after a larger one was freed, so
its heap does not keep the memory of past tasks. Checked on the process's own memory map."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="glibc's mallopt and /proc/self/maps"
)

# Free a 4 MiB block (glibc then raises its mmap threshold to 4 MiB), allocate 1 MiB, and say
# where the 1 MiB landed: the brk heap ("[heap]") or a mapping of its own.
PROBE = textwrap.dedent(
    """
    import sys
    import numpy as np
    from delta_sim.runtime.heap import cap_heap_growth
    if sys.argv[1] == "cap":
        assert cap_heap_growth() is True
    a = np.ones(4 << 20, dtype=np.uint8)
    del a
    b = np.ones(1 << 20, dtype=np.uint8)
    ptr = b.ctypes.data
    for line in open("/proc/self/maps"):
        lo, hi = (int(x, 16) for x in line.split()[0].split("-"))
        if lo <= ptr < hi:
            print("heap" if line.rstrip().endswith("[heap]") else "mapped")
    """
)


def _where(mode: str) -> str:
    out = subprocess.run(
        [sys.executable, "-c", PROBE, mode], capture_output=True, text=True, check=True
    )
    return out.stdout.strip()


def test_after_the_cap_a_large_block_is_mapped_even_after_a_larger_one_was_freed() -> None:
    # Without the cap glibc's dynamic threshold puts the 1 MiB block in the heap: the
    # behaviour that made a 10,000-run study's workers grow to 899 MB.
    assert _where("default") == "heap"
    assert _where("cap") == "mapped"


def test_the_cap_is_set_once_per_process_and_says_so() -> None:
    from delta_sim.runtime.heap import cap_heap_growth

    assert cap_heap_growth() is cap_heap_growth() is True
