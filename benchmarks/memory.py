"""Peak memory of a long run: `python benchmarks/memory.py [--duration 600]`.

Runs `python -m delta_sim run scenarios/disturbance.yaml --duration D` (four controllers) in its
own process and reads its peak resident set from os.wait4, the figure the robustness issue
bounds (target: under 1 GB at 600 s). A memory target is a benchmark, not a test: the number
depends on the machine's allocator and libraries, and the run takes minutes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_BYTES = 1e9


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0, help="simulated seconds per run")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="delta_mem_") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-m", "delta_sim", "run", str(ROOT / "scenarios" / "disturbance.yaml"),
             "--out", out, "--duration", str(args.duration), "--no-progress"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )  # fmt: skip
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        stderr = proc.stderr.read().decode() if proc.stderr else ""
        code = os.waitstatus_to_exitcode(status)
        if code != 0:
            print(f"run failed (exit {code}):\n{stderr}", file=sys.stderr)
            return 1
        runs = json.loads((Path(out) / "disturbance.metrics.json").read_text())["runs"]
        size = (Path(out) / "disturbance.rrd").stat().st_size
    peak = usage.ru_maxrss * 1024  # Linux reports KiB
    verdict = "met" if peak < TARGET_BYTES else "NOT met"
    print(f"disturbance.yaml, {len(runs)} runs x {args.duration:g} s: peak RSS {peak / 1e6:.0f} MB "
          f"(target < {TARGET_BYTES / 1e6:.0f} MB at 600 s: {verdict}); recording "
          f"{size / 1e6:.0f} MB; wall {wall:.0f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
