"""Physics consistency of the fast integrators: implicitfast and Euler, read out half a step
back (q = qpos - dt/2 qvel, the run started half a step ahead: sim.group_state), track RK4
within the bounds docs/model.md states, on every shipped scenario; both loop paths agree."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import delta_sim
from delta_sim.compiled import kernels
from delta_sim.experiment.scenario import Scenario, parse_scenario

# pick_place.yaml is left out on purpose: its 60 rad/s gains take the fast integrators 1.005e-4
# rad from RK4, beyond the bound they are claimed for (docs/model.md says so; its study runs
# on RK4). The premise is checked below, so the exclusion cannot outlive its reason.
EXCLUDED = {"pick_place.yaml"}
SCENARIOS = [
    p
    for p in sorted((Path(__file__).parent.parent / "scenarios").glob("*.yaml"))
    if p.name not in EXCLUDED
]
Q_BOUND = 1e-4  # rad, largest |q - q_RK4| at any instant (measured at most 2.5e-5, faults.yaml)
IAE_BOUND = 1e-4  # rad s, per run and joint sum (measured at most 1.5e-5, model_mismatch.yaml)


def with_integrator(scenario: Scenario, integrator: str) -> Scenario:
    data = scenario.model_dump()
    data["plant"]["integrator"] = integrator
    data["duration"] = min(scenario.duration, 1.5)
    return parse_scenario(data)


@pytest.fixture(scope="module", params=[p.name for p in SCENARIOS])
def rk4(request: pytest.FixtureRequest) -> tuple[Scenario, delta_sim.RunResults]:
    scenario = delta_sim.load_scenario(Path(__file__).parent.parent / "scenarios" / request.param)
    base = with_integrator(scenario, "RK4")
    return base, delta_sim.run(base)


@pytest.mark.parametrize("integrator", ["implicitfast", "Euler"])
def test_physics_consistency_fast_integrators_track_rk4_on_every_shipped_scenario(
    rk4, integrator
) -> None:
    base, reference = rk4
    fast = delta_sim.run(with_integrator(base, integrator))
    for ref_run, run, ref_m, m in zip(
        reference.results, fast.results, reference.metrics, fast.metrics, strict=True
    ):
        assert run.complete == ref_run.complete
        n = min(len(run.t), len(ref_run.t))
        assert np.abs(run.q[:n] - ref_run.q[:n]).max() <= Q_BOUND, run.controller
        assert abs(m.iae_total_rad - ref_m.iae_total_rad) <= IAE_BOUND, run.controller


def test_the_half_step_read_out_starts_at_the_initial_state_and_both_paths_agree(
    monkeypatch,
) -> None:
    """At t = 0 the read-out undoes the half-step start (the recorded q is the assembled one,
    to rounding); the compiled and numpy paths agree as test_kernels holds them to (the
    fuzzy kernels equal the numpy engine to 1e-14, not bit for bit)."""
    scenario = with_integrator(
        delta_sim.load_scenario(SCENARIOS[0]).replace(duration=0.3), "implicitfast"
    )
    rk4 = delta_sim.run(with_integrator(scenario, "RK4"))
    runs = {}
    for path in ("compiled", "numpy"):
        if path == "compiled" and not kernels.ENABLED:
            continue
        monkeypatch.setattr(kernels, "ENABLED", path == "compiled")
        runs[path] = delta_sim.run(scenario)
    for name, results in runs.items():
        for run, ref in zip(results.results, rk4.results, strict=True):
            np.testing.assert_allclose(run.q[0], ref.q[0], rtol=0, atol=1e-15, err_msg=name)
            np.testing.assert_allclose(run.p[0], ref.p[0], rtol=0, atol=1e-15, err_msg=name)
    if len(runs) == 2:
        for a, b in zip(runs["compiled"].results, runs["numpy"].results, strict=True):
            for signal in ("q", "qdot", "tau", "p"):
                np.testing.assert_allclose(
                    getattr(a, signal), getattr(b, signal), rtol=1e-11, atol=1e-12
                )


def test_the_excluded_scenario_is_beyond_the_bound() -> None:
    """The reason pick_place.yaml is not in the bound test: implicitfast leaves Q_BOUND there
    (if a change brings it within, it belongs back in the test)."""
    scenario = delta_sim.load_scenario(
        Path(__file__).parent.parent / "scenarios" / "pick_place.yaml"
    )
    reference = delta_sim.run(with_integrator(scenario, "RK4"))
    fast = delta_sim.run(with_integrator(scenario, "implicitfast"))
    worst = max(
        np.abs(a.q - b.q).max() for a, b in zip(reference.results, fast.results, strict=True)
    )
    assert Q_BOUND < worst < 5 * Q_BOUND
