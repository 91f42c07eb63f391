"""Closed-loop cost per simulated run-step against the raw physics step, in one process.

    python benchmarks/closed_loop.py [--quick] [--nthread N]

Prints the machine, then one table (microseconds per run-step and ratio to a raw single-thread
``mujoco.mj_step`` of the same plant and integrator, RK4 at 1 ms) and the three targets of the
batched-loop issue:

(1) the whole ``run scenarios/disturbance.yaml`` (its 4 runs in one batch, recording and
    metrics written) per simulated run-step: <= 1.5x raw;
(2) a batch of 256 Fuzzy-PID runs with different payloads (each run's own payload, 0-0.2 kg,
    from t = 0) on this machine's cores: <= 1.0x raw per run-step;
(3) a single Fuzzy-PID run (a batch of one): <= 3x raw;
(4) the batch of (2) with every realism feature on (encoders, filtered velocity, measurement
    and command delays, DC motors, friction, torque noise): at most 0.15x raw more per
    run-step than (2) (the realism issue's target);

plus, for reference, PD and Fuzzy-PID alone, and the nine fuzzy evaluations of one step (the
compiled kernel and the numpy engine) beside scikit-fuzzy's. Every loop figure is the median
over repeats of (wall time / run-steps) divided by the median of raw-step batches timed just
before and after it, which keeps the ratio meaningful on a shared VM whose speed drifts. Set
DELTA_SIM_KERNELS=numpy to measure the pure numpy path. Not part of the test suite.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import platform
import statistics
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np

from delta_sim import PAPER_PARAMS
from delta_sim.compiled import kernels
from delta_sim.control.computed_torque import ComputedTorque, FuzzySupervisor, GainBounds, Gains
from delta_sim.control.fuzzy import FuzzyEngine, FuzzySystem
from delta_sim.experiment import runner as experiment
from delta_sim.experiment.scenario import load_scenario
from delta_sim.model import dynamics, trajectory
from delta_sim.plant.actuation import Actuation, DCMotor, Friction
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.plant.sensing import Sensing, VelocityEstimate
from delta_sim.sim.closed_loop import simulate_batch
from delta_sim.sim.config import PayloadChange, RunConfig, RunJob

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "disturbance.yaml"
LOW = Gains(kp=85.0, kd=18.4, ki=10.0)
HIGH = Gains(kp=170.0, kd=36.8, ki=20.0)


def machine() -> str:
    cpu = platform.processor()
    if not cpu:
        with contextlib.suppress(OSError):
            for line in Path("/proc/cpuinfo").read_text().splitlines():
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"machine: {cpu or 'unknown CPU'} ({platform.machine()}), os.cpu_count() = "
        f"{os.cpu_count()}, load average {load:.1f}, {platform.platform()}\n"
        f"python {platform.python_version()}, numpy {np.__version__}, mujoco "
        f"{mujoco.__version__}, compiled kernels: {kernels.ENABLED}"
    )


def raw_step(plant: Plant, steps: int = 1000) -> float:
    """Mean cost (s) of one mujoco.mj_step on one MjData, holding the gravity torque on Eq. 37."""
    start = trajectory.paper_eq37()(0.0)
    plant.reset(start.p, start.pdot)
    plant.data.ctrl[:] = np.clip(dynamics.gravity(plant.q, PAPER_PARAMS), -10.0, 10.0)
    m, d, step = plant.model, plant.data, mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(steps):
        step(m, d)
    return (time.perf_counter() - t0) / steps


def fuzzy_pid() -> ComputedTorque:
    return ComputedTorque(PAPER_PARAMS, LOW, True, 10.0, FuzzySupervisor(GainBounds(LOW, HIGH)))


def paired(plant: Plant, work: Callable[[], int], repeats: int) -> tuple[float, float]:
    """(median us per run-step, median ratio to the raw steps timed around each repeat)."""
    work()  # warm-up (kernel loading, caches)
    per_step, ratios = [], []
    for _ in range(repeats):
        before = raw_step(plant)
        t0 = time.perf_counter()
        steps = work()
        wall = time.perf_counter() - t0
        after = raw_step(plant)
        per_step.append(wall / steps)
        ratios.append(wall / steps / statistics.median([before, after]))
    return statistics.median(per_step) * 1e6, statistics.median(ratios)


def batch_work(jobs: list[RunJob], nthread: int | None) -> Callable[[], int]:
    def work() -> int:
        results = simulate_batch(jobs, nthread=nthread)
        if not all(r.complete for r in results):
            raise RuntimeError(next(r.message for r in results if not r.complete))
        return sum(r.n for r in results)

    return work


def scenario_work() -> int:
    with tempfile.TemporaryDirectory(prefix="delta_bench_") as out:
        outcome = experiment.run_scenario(load_scenario(SCENARIO), Path(out), show_progress=False)
    return sum(r.n for r in outcome.results)


def payload_jobs(n: int, duration: float) -> list[RunJob]:
    rng = np.random.default_rng(2026)
    traj = trajectory.paper_eq37()
    return [
        RunJob(
            PlantSpec(),
            fuzzy_pid(),
            traj,
            RunConfig(duration, payload_changes=(PayloadChange(0.0, float(extra)),)),
            f"fuzzy_pid_{i}",
        )
        for i, extra in enumerate(rng.uniform(0.0, 0.2, n))
    ]


def realistic(jobs: list[RunJob]) -> list[RunJob]:
    """The jobs with every sensing and actuation feature the loop has on (LuGre aside: its
    bristles need a far shorter timestep, plant.actuation.check_timestep)."""
    sensing = Sensing(
        encoder_counts=10 * 2**20,
        velocity=VelocityEstimate(estimator="filtered", cutoff_hz=150.0),
        delay=0.001,
    )
    actuation = Actuation(
        delay=0.001, motor=DCMotor(), friction=Friction(coulomb=0.2, viscous=0.05),
        torque_noise=0.1,
    )  # fmt: skip
    return [
        dataclasses.replace(
            j,
            plant=dataclasses.replace(j.plant, actuation=actuation),
            config=dataclasses.replace(j.config, sensing=sensing),
        )
        for j in jobs
    ]


def fuzzy_nine(repeats: int) -> tuple[float, float, float, float, float]:
    """(kernel us, kernel us with shared scalings, numpy us, skfuzzy us, max |engine -
    skfuzzy|) for the nine of one step. With the shipped supervisors the three gains of a joint
    share their scalings, so the nine inputs are three, each thrice (the kernel reuses them)."""
    sys.path.insert(0, str(ROOT))  # the scikit-fuzzy oracle is test code, not the package's
    from tests.skfuzzy_oracle import SkfuzzyOracle

    engine, oracle = FuzzyEngine(), SkfuzzyOracle(FuzzySystem())
    x = np.random.default_rng(2026).uniform(-1.2, 1.2, size=(repeats, 2, 3, 3))
    shared = np.repeat(x[:, :, :, :1], 3, axis=3)
    out = []
    for evaluate, inputs in (
        (engine.evaluate, x),
        (engine.evaluate, shared),
        (engine.evaluate_numpy, x),
    ):
        evaluate(inputs[0, 0], inputs[0, 1])
        t0 = time.perf_counter()
        for e, edot in inputs:
            evaluate(e, edot)
        out.append((time.perf_counter() - t0) / repeats * 1e6)
    sk, diff = [], 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        for e, edot in x[:3]:
            t0 = time.perf_counter()
            theirs = [oracle(a, b) for a, b in zip(e.ravel(), edot.ravel(), strict=True)]
            sk.append(time.perf_counter() - t0)
            diff = max(diff, float(np.max(np.abs(engine.evaluate(e, edot).ravel() - theirs))))
    return out[0], out[1], out[2], statistics.median(sk) * 1e6, diff


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, shorter runs")
    parser.add_argument("--nthread", type=int, default=None, help="physics threads (cores)")
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 5
    duration = 1.0 if args.quick else 2.0
    print(machine())
    plant = Plant(PlantSpec())
    raw = statistics.median(raw_step(plant) for _ in range(20)) * 1e6
    traj = trajectory.paper_eq37()

    def one(ctrl: ComputedTorque) -> list[RunJob]:
        return [RunJob(PlantSpec(), ctrl, traj, RunConfig(duration), ctrl.kind)]

    pd = ComputedTorque(PAPER_PARAMS, LOW, False, 10.0)
    rows = [
        ("raw mujoco.mj_step (21 dofs, RK4, 1 thread)", raw, 1.0),
        ("(1) run scenarios/disturbance.yaml (4 runs, files written)",
         *paired(plant, scenario_work, repeats)),
        (f"(2) 256 Fuzzy-PID runs, different payloads, {os.cpu_count()} cores",
         *paired(plant, batch_work(payload_jobs(256, duration / 4), args.nthread), repeats)),
        ("(3) one Fuzzy-PID run (a batch of one)",
         *paired(plant, batch_work(one(fuzzy_pid()), 1), repeats)),
        ("    one PD run (a batch of one)", *paired(plant, batch_work(one(pd), 1), repeats)),
        ("(4) the runs of (2), every realism feature on",
         *paired(plant, batch_work(realistic(payload_jobs(256, duration / 4)), args.nthread),
                 repeats)),
    ]  # fmt: skip
    kernel_us, shared_us, numpy_us, sk_us, diff = fuzzy_nine(2000)
    rows += [
        ("nine fuzzy evaluations, compiled kernel", kernel_us, kernel_us / raw),
        ("    the same, gains sharing scalings (3 distinct)", shared_us, shared_us / raw),
        ("nine fuzzy evaluations, numpy FuzzyEngine", numpy_us, numpy_us / raw),
        ("nine fuzzy evaluations, scikit-fuzzy", sk_us, sk_us / raw),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"\n{'':{width}s}  {'us/run-step':>12s}  {'x raw':>8s}")
    for name, us, ratio in rows:
        print(f"{name:{width}s}  {us:12.1f}  {ratio:8.2f}")
    print(f"\nfuzzy engine vs scikit-fuzzy: max |diff| = {diff:.1e}")
    targets = ((rows[1], 1.5), (rows[2], 1.0), (rows[3], 3.0))
    for (name, _, ratio), limit in targets:
        verdict = "MET" if ratio <= limit else "NOT MET"
        print(f"target {name.split(')')[0]}): {ratio:.2f}x <= {limit}x raw -> {verdict}")
    extra = rows[5][2] - rows[2][2]
    verdict = "MET" if extra <= 0.15 else "NOT MET"
    with_, without = rows[5][2], rows[2][2]
    print(f"target (4): {with_:.2f}x - {without:.2f}x = {extra:+.2f}x <= +0.15x -> {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
