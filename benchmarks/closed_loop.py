"""Closed-loop cost per control step against the raw physics step, in one process.

    python benchmarks/closed_loop.py [--quick]

Prints the machine, then one table (microseconds and ratio to the raw MuJoCo step):

(a) raw ``mujoco.mj_step`` of the plant model (median of 20 x 1000 steps);
(b) one closed-loop step of each controller kind (``simulate`` of a 2 s Eq. 37 run divided by
    its steps, median of a few repeats), and for comparison the Fuzzy-PID step with the batched
    reference model (dynamics.dynamics_terms) in place of the fast single-state one;
(c) the nine fuzzy evaluations of one step (FuzzyEngine on (3, 3)) beside scikit-fuzzy's
    ControlSystemSimulation for the same nine, with the largest difference;
(d) the whole scenarios/disturbance.yaml run through runner.run_scenario, including writing
    its recording, with the recording write timed on its own, and the real-time factor.

and whether each target of the performance issue is met: closed-loop Fuzzy-PID step <= 3x the
physics step; nine fuzzy evaluations >= 1000x faster than skfuzzy's nine; recording write <= 20%
of the run. Not part of the test suite. time.perf_counter, medians, everything in this process.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import statistics
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import mujoco
import numpy as np

from delta_sim import PAPER_PARAMS, control, dynamics, recording, runner, trajectory
from delta_sim.control import ComputedTorque, FuzzySupervisor, GainBounds, Gains
from delta_sim.fuzzy import FuzzyEngine, FuzzySystem
from delta_sim.plant import Plant, PlantSpec
from delta_sim.scenario import load_scenario
from delta_sim.simulation import RunConfig, simulate

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "disturbance.yaml"
LOW = Gains(kp=85.0, kd=18.4, ki=10.0)
HIGH = Gains(kp=170.0, kd=36.8, ki=20.0)
KINDS = ("pd", "pid", "fuzzy_pd", "fuzzy_pid")


# --- helpers --------------------------------------------------------------------------------


def machine() -> str:
    cpu = platform.processor()
    if not cpu:
        with contextlib.suppress(OSError):
            for line in Path("/proc/cpuinfo").read_text().splitlines():
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    return (
        f"machine: {cpu or 'unknown CPU'} ({platform.machine()}), os.cpu_count() = "
        f"{os.cpu_count()}, {platform.platform()}\n"
        f"python {platform.python_version()} ({platform.python_implementation()}), numpy "
        f"{np.__version__}, mujoco {mujoco.__version__}"
    )


@contextlib.contextmanager
def reference_model_in_controller() -> Iterator[None]:
    """ComputedTorque with the batched reference model instead of delta_sim.fastmodel."""
    with _patched(control, "fast_dynamics_terms", dynamics.dynamics_terms):
        yield


CONFIGS: tuple[tuple[str, Callable[[], contextlib.AbstractContextManager[None]]], ...] = (
    ("fast model", contextlib.nullcontext),
    ("reference model", reference_model_in_controller),
)


def breakdown(plant: Plant, duration: float) -> list[tuple[str, float]]:
    """Where one Fuzzy-PID step goes, us per control step, by timing wrappers."""
    spent: dict[str, float] = {}

    def wrap(owner: Any, name: str, label: str) -> contextlib.AbstractContextManager[None]:
        inner = getattr(owner, name)

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                spent[label] = spent.get(label, 0.0) + time.perf_counter() - t0

        return _patched(owner, name, timed)

    ctrl, traj = controller("fuzzy_pid"), trajectory.paper_eq37()
    wrappers = (
        (Plant, "step", "physics (Plant.step -> mj_step)"),
        (ComputedTorque, "__call__", "controller (ComputedTorque.__call__)"),
        (FuzzySupervisor, "gains", "  of which fuzzy supervisor (9 evaluations)"),
        (control, "fast_dynamics_terms", "  of which model M, C, G, H (fastmodel)"),
        (Plant, "warnings", "divergence check: Plant.warnings()"),
        (Plant, "loop_closure_error", "Plant.loop_closure_error()"),
    )
    with contextlib.ExitStack() as stack:
        for owner, name, label in wrappers:
            stack.enter_context(wrap(owner, name, label))
        simulate(plant, ctrl, traj, RunConfig(duration=0.05))
        spent.clear()
        t0 = time.perf_counter()
        result = simulate(plant, ctrl, traj, RunConfig(duration=duration))
        wall = time.perf_counter() - t0
    n = result.n
    order = [label for _, _, label in wrappers]
    rows = [(label, spent.get(label, 0.0) / n * 1e6) for label in order]
    top = sum(v for label, v in rows if not label.startswith(" "))
    rows.append(("rest of simulate (sensing, reference, buffering, checks)", wall / n * 1e6 - top))
    rows.append(("total (instrumented)", wall / n * 1e6))
    return rows


def controller(kind: str) -> ComputedTorque:
    supervisor = FuzzySupervisor(GainBounds(LOW, HIGH)) if kind.startswith("fuzzy") else None
    return ComputedTorque(
        PAPER_PARAMS, LOW, integral=kind.endswith("pid"), torque_limit=10.0, supervisor=supervisor
    )


def median_us(samples: list[float]) -> float:
    return statistics.median(samples) * 1e6


# --- (a) physics ----------------------------------------------------------------------------


def physics_batches(plant: Plant, batches: int, steps: int) -> list[float]:
    """Mean cost (s) of one mujoco.mj_step call in each batch of steps calls. Each batch starts
    from the same pose on Eq. 37 holding the model's gravity torque, so the state stays sane."""
    start = trajectory.paper_eq37()(0.0)
    m, d = plant.model, plant.data
    per_step = []
    for _ in range(batches):
        plant.reset(start.p, start.pdot)
        d.ctrl[:] = np.clip(dynamics.gravity(plant.q, PAPER_PARAMS), -10.0, 10.0)
        step = mujoco.mj_step
        t0 = time.perf_counter()
        for _ in range(steps):
            step(m, d)
        per_step.append((time.perf_counter() - t0) / steps)
    return per_step


# --- (b) closed loop ------------------------------------------------------------------------


def closed_loop_steps_us(
    plant: Plant, duration: float, repeats: int
) -> tuple[dict[tuple[str, str], float], dict[tuple[str, str], float], list[float]]:
    """(step us, step / physics ratio) per (controller kind, configuration), and the physics
    batches measured on the way.

    Step = (wall time of simulate) / (control steps), median over repeats. The repeats are
    interleaved over kinds and configurations, and each run is paired with a physics batch
    (1000 mj_step) measured just before it; the ratio is the median of the paired ratios, which
    keeps it meaningful on a machine whose speed drifts (a shared VM)."""
    traj, config = trajectory.paper_eq37(), RunConfig(duration=duration)
    steps: dict[tuple[str, str], list[float]] = {}
    ratios: dict[tuple[str, str], list[float]] = {}
    physics: list[float] = []
    for repeat in range(repeats + 1):  # the first round is a warm-up
        for label, patch in CONFIGS:
            for kind in KINDS if label == "fast model" else ("fuzzy_pid",):
                (batch,) = physics_batches(plant, batches=1, steps=1000)
                ctrl = controller(kind)
                with patch():
                    t0 = time.perf_counter()
                    result = simulate(plant, ctrl, traj, config)
                    wall = time.perf_counter() - t0
                if not result.complete:
                    raise RuntimeError(f"{kind} run did not complete: {result.message}")
                if repeat:
                    step = wall / result.n
                    steps.setdefault((kind, label), []).append(step)
                    ratios.setdefault((kind, label), []).append(step / batch)
                    physics.append(batch)
    return (
        {key: median_us(values) for key, values in steps.items()},
        {key: statistics.median(values) for key, values in ratios.items()},
        physics,
    )


def fast_vs_reference_run(plant: Plant, duration: float) -> float:
    """Largest |q_fast - q_ref| (rad) between Fuzzy-PID runs with either model."""
    traj, config = trajectory.paper_eq37(), RunConfig(duration=duration)
    fast = simulate(plant, controller("fuzzy_pid"), traj, config)
    with reference_model_in_controller():
        ref = simulate(plant, controller("fuzzy_pid"), traj, config)
    return float(np.max(np.abs(fast.q - ref.q)))


# --- (c) fuzzy ------------------------------------------------------------------------------


def fuzzy_nine(repeats: int, skfuzzy_repeats: int) -> tuple[float, float, float]:
    """(engine us, skfuzzy us, max |engine - skfuzzy|) for the nine evaluations of one step."""
    sys.path.insert(0, str(ROOT))  # the scikit-fuzzy oracle is test code, not the package's
    from tests.skfuzzy_oracle import SkfuzzyOracle

    engine, oracle = FuzzyEngine(), SkfuzzyOracle(FuzzySystem())
    rng = np.random.default_rng(2026)
    inputs = rng.uniform(-1.2, 1.2, size=(max(repeats, skfuzzy_repeats), 2, 3, 3))
    for e, edot in inputs[:50]:
        engine.evaluate(e, edot)  # warm-up
    engine_t = []
    for e, edot in inputs[:repeats]:
        t0 = time.perf_counter()
        engine.evaluate(e, edot)
        engine_t.append(time.perf_counter() - t0)
    # The per-call median above includes one perf_counter pair; a batched median is cleaner.
    batched = []
    for _ in range(20):
        t0 = time.perf_counter()
        for e, edot in inputs[:200]:
            engine.evaluate(e, edot)
        batched.append((time.perf_counter() - t0) / 200)
    sk_t, diff = [], 0.0
    with warnings.catch_warnings():
        # skfuzzy 0.5.0 calls np.maximum(a, b, out) with `out` positional (numpy >= 2.4 warns).
        warnings.simplefilter("ignore", DeprecationWarning)
        for e, edot in inputs[:skfuzzy_repeats]:
            t0 = time.perf_counter()
            theirs = [oracle(a, b) for a, b in zip(e.ravel(), edot.ravel(), strict=True)]
            sk_t.append(time.perf_counter() - t0)
            ours = engine.evaluate(e, edot).ravel()
            diff = max(diff, float(np.max(np.abs(ours - np.array(theirs)))))
    return min(median_us(engine_t), median_us(batched)), median_us(sk_t), diff


# --- (d) scenario ---------------------------------------------------------------------------


def scenario_run(plant: Plant) -> dict[str, float] | str:
    """Whole disturbance.yaml run with its recording; or the reason it cannot run."""
    write_recording = recording.write_recording

    spent: list[float] = []

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return write_recording(*args, **kwargs)
        finally:
            spent.append(time.perf_counter() - t0)

    scenario = load_scenario(SCENARIO)
    physics = physics_batches(plant, batches=5, steps=1000)
    targets = [recording] + ([runner] if hasattr(runner, "write_recording") else [])
    with contextlib.ExitStack() as stack:
        for module in targets:
            stack.enter_context(_patched(module, "write_recording", timed))
        with tempfile.TemporaryDirectory(prefix="delta_bench_") as out_dir:
            t0 = time.perf_counter()
            outcome = runner.run_scenario(scenario, out_dir=Path(out_dir), show_progress=False)
            wall = time.perf_counter() - t0
            size = outcome.rrd_path.stat().st_size
    physics += physics_batches(plant, batches=5, steps=1000)
    if len(spent) != 1:
        return f"write_recording was called {len(spent)} times, expected once"
    steps = sum(r.n for r in outcome.results)
    return {
        "wall": wall,
        "write": spent[0],
        "steps": steps,
        "sim_s": sum(float(r.t[r.n - 1]) for r in outcome.results if r.n),
        "runs": len(outcome.results),
        "duration": float(scenario.duration),
        "rrd_mb": size / 1e6,
        "complete": float(outcome.complete),
        "physics": statistics.median(physics),
    }


@contextlib.contextmanager
def _patched(module: ModuleType, name: str, value: Callable[..., Any]) -> Iterator[None]:
    saved = getattr(module, name)
    setattr(module, name, value)
    try:
        yield
    finally:
        setattr(module, name, saved)


# --- report ---------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a rough look)")
    args = parser.parse_args(argv)
    repeats = 2 if args.quick else 5
    print(machine())
    print()

    plant = Plant(PlantSpec())
    physics_samples = physics_batches(plant, batches=20, steps=1000)
    steps, paired, paired_physics = closed_loop_steps_us(plant, 2.0, repeats)
    physics = median_us(physics_samples)
    rows: list[tuple[str, float, float]] = [("(a) raw mujoco.mj_step (21 dofs, RK4)", physics, 1.0)]
    for key in steps:
        kind, label = key
        rows.append((f"(b) closed-loop step {kind:9s} [{label}]", steps[key], paired[key]))
    q_gap = fast_vs_reference_run(plant, 2.0)

    engine_us, skfuzzy_us, fuzzy_diff = fuzzy_nine(repeats=2000, skfuzzy_repeats=repeats)
    rows.append(("(c) nine fuzzy evaluations, FuzzyEngine (3, 3)", engine_us, engine_us / physics))
    rows.append(
        (
            "(c) nine fuzzy evaluations, skfuzzy ControlSystemSimulation",
            skfuzzy_us,
            skfuzzy_us / physics,
        )
    )

    scenario = scenario_run(plant)
    if isinstance(scenario, dict):
        per_step = scenario["wall"] / scenario["steps"]
        rows.append(
            (
                "(d) disturbance.yaml per control step",
                per_step * 1e6,
                per_step / scenario["physics"],
            )
        )
        rows.append(("(d) recording write, once", scenario["write"] * 1e6, np.nan))

    width = max(len(r[0]) for r in rows)
    spread = [x * 1e6 for x in (min(paired_physics), max(paired_physics))]
    print(
        "(a): median of 20 batches of 1000 steps. The machine's speed drifts: the physics "
        f"batches paired with the (b) runs ranged {spread[0]:.1f}-{spread[1]:.1f} us, so the "
        "x physics of (b) and (d) is the median of the ratios to the physics batch measured "
        "beside each run."
    )
    print(f"{'':{width}s}  {'us':>12s}  {'x physics':>10s}")
    for name, us, ratio in rows:
        shown = f"{ratio:10.2f}" if np.isfinite(ratio) else f"{'':10s}"
        print(f"{name:{width}s}  {us:12.1f}  {shown}")
    print()

    if isinstance(scenario, str):
        print(f"(d) SKIPPED: {scenario}")
    else:
        rtf = scenario["sim_s"] / scenario["wall"]
        print(
            f"(d) disturbance.yaml: {scenario['runs']:.0f} runs x {scenario['duration']:g} s, "
            f"{scenario['steps']:.0f} control steps, wall {scenario['wall']:.2f} s (recording "
            f"write {scenario['write']:.2f} s, {scenario['rrd_mb']:.1f} MB); real-time factor "
            f"{rtf:.2f} (simulated s of all runs / wall s); complete: {bool(scenario['complete'])}"
        )
    print(
        f"fast model vs reference in closed loop: max |q_fast - q_ref| = {q_gap:.1e} rad over a "
        f"2 s Fuzzy-PID run; fuzzy engine vs skfuzzy: max |diff| = {fuzzy_diff:.1e}"
    )
    print()

    print("where one Fuzzy-PID step goes, us per control step:")
    for label, us in breakdown(plant, 2.0):
        print(f"  {label:58s} {us:8.1f}  {us / physics:6.2f}x physics")
    print()

    def verdict(ok: bool) -> str:
        return "MET" if ok else "NOT MET"

    ratio = paired["fuzzy_pid", "fast model"]
    print(
        f"target: closed-loop Fuzzy-PID step <= 3x physics: {ratio:.2f}x -> {verdict(ratio <= 3)}"
    )
    speedup = skfuzzy_us / engine_us
    print(
        f"target: nine fuzzy evaluations >= 1000x faster than skfuzzy's nine: {speedup:.0f}x, "
        f"equal to {fuzzy_diff:.1e} (<= 1e-9: {fuzzy_diff <= 1e-9}) -> "
        f"{verdict(speedup >= 1000 and fuzzy_diff <= 1e-9)}"
    )
    if isinstance(scenario, dict):
        share = scenario["write"] / scenario["wall"]
        print(f"target: recording write <= 20% of the run: {share:.1%} -> {verdict(share <= 0.2)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
