"""The benchmark users care about: N Monte Carlo runs of 4 s through `study`, RK4 and fast.

    python benchmarks/monte_carlo.py [--runs 256 1024 [10000]] [--workers W] [--integrators ...]

Each N is a Monte Carlo study of N Fuzzy-PID runs of 4 s on the realistic plant
(studies/robustness.yaml's random plants, payloads, masses, friction, noise and disturbance,
one controller so that N runs are N samples), run through delta_sim.study.runner.run_study
on the local process pool, once with RK4 and once with `plant.integrator: implicitfast`
(read half a step back, docs/model.md). Prints, per N and integrator: wall time, runs per
second, wall per run-step against a raw single-thread RK4 `mujoco.mj_step` of the same plant
(timed just before), and the peak resident memory of this process and of its largest pool
worker (getrusage: the parent holds the study's rows, a worker one task's runs). Targets of
the speed issue: 256 runs at <= 0.8x raw per run-step with RK4 and <= 0.3x with implicitfast;
10,000 runs within 5 minutes with implicitfast; peak memory <= 1.5 GB. Not a test (the
machine is shared: quote the figures of one run).
"""

from __future__ import annotations

import argparse
import platform
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import yaml

from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.study.executors import LocalExecutor
from delta_sim.study.runner import run_study
from delta_sim.study.spec import parse_study

ROOT = Path(__file__).resolve().parent.parent


def study(runs: int, integrator: str) -> dict:
    """robustness.yaml, Fuzzy-PID only, `runs` samples, on the given integrator."""
    data = yaml.safe_load((ROOT / "studies" / "robustness.yaml").read_text())
    data["name"] = f"mc{runs}_{integrator}"
    data["scenario"] = str(ROOT / "scenarios" / "disturbance.yaml")
    data["controllers"] = ["fuzzy_pid"]
    data["random"]["samples"] = runs
    data["set"]["plant.integrator"] = integrator
    return data


def raw_step_us() -> float:
    """Median wall time (us) of a raw RK4 mj_step of the realistic plant, one thread."""
    plant = Plant(PlantSpec(fidelity="realistic"))
    m, d = plant.model, plant.data
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, 1000)
        times.append((time.perf_counter() - t0) / 1000)
    return statistics.median(times) * 1e6


def peak_mb(who: int) -> float:
    return resource.getrusage(who).ru_maxrss / 1024.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, nargs="+", default=[256, 1024])
    parser.add_argument("--workers", type=int, default=None, help="pool workers (cores)")
    parser.add_argument(
        "--integrators", nargs="+", default=["RK4", "implicitfast"],
        choices=["RK4", "implicitfast", "Euler"], help="integrators to run (default both)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    print(f"{platform.processor() or platform.machine()}, python {sys.version.split()[0]}, "
          f"mujoco {mujoco.__version__}")  # fmt: skip
    print(f"{'runs':>6s}  {'integrator':12s}  {'wall s':>8s}  {'runs/s':>7s}  "
          f"{'x raw RK4':>9s}  {'parent MB':>9s}  {'worker MB':>9s}")  # fmt: skip
    for n in args.runs:
        for integrator in args.integrators:
            s = parse_study(study(n, integrator), f"<mc {n} {integrator}>")
            raw = raw_step_us()
            executor = LocalExecutor(args.workers)
            with tempfile.TemporaryDirectory() as out:
                t0 = time.perf_counter()
                outcome = run_study(s, Path(out), executor, show_progress=False)
                wall = time.perf_counter() - t0
            executor.close()
            steps = sum(round(r["duration_s"] / 1e-3) + 1 for r in outcome.rows)
            ratio = wall / steps / (raw * 1e-6)
            print(f"{n:6d}  {integrator:12s}  {wall:8.1f}  {n / wall:7.2f}  {ratio:9.2f}  "
                  f"{peak_mb(resource.RUSAGE_SELF):9.0f}  "
                  f"{peak_mb(resource.RUSAGE_CHILDREN):9.0f}", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
