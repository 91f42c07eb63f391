"""Table IV analysis: the exact IAE of Eqs. 34-35 against closed forms, scipy's solve_ivp and
the closed-loop simulation with an exact model; claims (a)-(d) of issue 16 computed and
asserted; the reference-match figures against the paper's table worked out by hand."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from delta_sim.control.computed_torque import ComputedTorque, Gains
from delta_sim.experiment.scenario import load_scenario
from delta_sim.model import dynamics
from delta_sim.model.trajectory import joint_reference, paper_eq37
from delta_sim.paper import claims, reference, report
from delta_sim.paper.error_dynamics import ErrorDynamics, StepInput, error_response, linear_iae
from delta_sim.plant.disturbance import Disturbance, Profile
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.sim.closed_loop import simulate
from delta_sim.sim.config import RunConfig
from delta_sim.sim.initial import InitialCondition
from delta_sim.sim.metrics import iae

KP = 85.0
KD = 2.0 * math.sqrt(KP)


def ivp_iae(dyn: ErrorDynamics, horizon: float, e0: float, edot0: float, inputs=()) -> float:
    """int |e| of Eq. 35 by an independent route: DOP853 with |e| as an extra state, restarted
    at every input switch so each piece is smooth."""

    def w(t: float) -> float:
        return sum(u.magnitude for u in inputs if u.start <= t < u.end)

    cuts = sorted({0.0, horizon, *(t for u in inputs for t in (u.start, u.end) if t < horizon)})
    x = [0.0, e0, edot0, 0.0]
    for a, b in itertools.pairwise(cuts):
        wk = w(0.5 * (a + b))

        def rhs(_t: float, s: list[float], wk: float = wk) -> list[float]:
            z, e, ed, _ = s
            return [e, ed, wk - dyn.ki * z - dyn.kp * e - dyn.kd * ed, abs(e)]

        sol = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=1e-12, atol=1e-14)
        x = list(sol.y[:, -1])
    return x[3]


def test_linear_iae_equals_the_closed_form_of_a_critically_damped_pd() -> None:
    # No sign change: integrating Eq. 34 once gives int e = (K_D e0 + e'0) / K_P.
    pd = ErrorDynamics(KP, KD)
    for e0, edot0 in ((0.0, 1.0), (1.0, 0.0), (0.3, 2.0)):
        assert linear_iae(pd, 8.0, e0, edot0) == pytest.approx((KD * e0 + edot0) / KP, rel=1e-9)


@pytest.mark.parametrize(
    ("dyn", "e0", "edot0", "inputs"),
    [
        (ErrorDynamics(KP, 0.2 * KD), 0.1, -1.0, ()),  # underdamped: many sign changes
        (ErrorDynamics(KP, KD, 10.0), 0.0, 1.4, ()),
        (ErrorDynamics(KP, KD, 900.0), 0.05, -0.5, ()),  # PID near its stability limit
        (ErrorDynamics(KP, KD, 10.0), 0.0, 0.0, (StepInput(-50.0, 1.15),)),
        (ErrorDynamics(KP, KD), 0.02, 0.0, (StepInput(3.0, 0.0), StepInput(-40.0, 1.15, 1.6))),
    ],
    ids=["pd-underdamped", "pid-rate", "pid-fast", "pid-step", "pd-persistent-pulse"],
)
def test_linear_iae_agrees_with_solve_ivp(dyn, e0, edot0, inputs) -> None:
    assert linear_iae(dyn, 4.0, e0, edot0, inputs) == pytest.approx(
        ivp_iae(dyn, 4.0, e0, edot0, inputs), rel=1e-8
    )


def test_error_response_agrees_with_solve_ivp() -> None:
    dyn = ErrorDynamics(KP, 0.5 * KD, 40.0)
    inputs = (StepInput(-20.0, 1.15, 2.0),)
    t = np.linspace(0.0, 4.0, 41)
    mine = error_response(dyn, t, 0.1, -0.3, inputs)

    def rhs(tt: float, s: list[float]) -> list[float]:
        z, e, ed = s
        w = -20.0 if 1.15 <= tt < 2.0 else 0.0
        return [e, ed, w - dyn.ki * z - dyn.kp * e - dyn.kd * ed]

    sol = solve_ivp(rhs, (0, 4), [0, 0.1, -0.3], t_eval=t, rtol=1e-11, atol=1e-13, max_step=0.01)
    np.testing.assert_allclose(mine, sol.y[1], atol=1e-8)


def test_bad_inputs_are_refused_with_a_message() -> None:
    with pytest.raises(ValueError, match="kp"):
        ErrorDynamics(-1.0, 1.0)
    with pytest.raises(ValueError, match="start"):
        StepInput(1.0, 2.0, 1.0)
    with pytest.raises(ValueError, match="horizon"):
        linear_iae(ErrorDynamics(KP, KD), 0.0, 1.0)
    assert not ErrorDynamics(KP, KD, KP * KD * 1.01).stable
    assert ErrorDynamics(KP, KD, KP * KD * 0.99).stable


@pytest.fixture(scope="module")
def ideal_plant() -> Plant:
    return Plant(PlantSpec())


def _pd_run(plant: Plant, initial: InitialCondition, disturbances=()):
    controller = ComputedTorque(plant.spec.params, Gains(kp=KP, kd=KD), False, 10.0)
    config = RunConfig(duration=4.0, initial=initial, disturbances=tuple(disturbances))
    result = simulate(plant, controller, paper_eq37(), config)
    assert result.complete
    return iae(result.t, result.q_d - result.q)


def test_physics_consistency_linear_iae_predicts_the_closed_loop_from_rest(ideal_plant) -> None:
    # Robot at rest at p(0): e(0) = 0, e'(0) = qdot_d(0); with the exact model each joint obeys
    # Eq. 34. The closed loop is sampled at 1 kHz, which shifts the IAE by order K_D T / 2 ~ 1 %.
    measured = _pd_run(ideal_plant, InitialCondition(kind="rest"))
    predicted = claims.claim_a().rest_iae["out"]
    np.testing.assert_allclose(measured[[0, 2]], np.array(predicted)[[0, 2]], rtol=0.02)
    assert measured[1] < 2e-3 * measured[0]  # sampling leaves ~2e-5 rad s


def test_claim_a_pd_row_needs_equal_initial_errors_and_rest_gives_joint_2_none() -> None:
    a = claims.claim_a()
    assert a.confirmed
    # the row is one-signed and linear in the start: needed errors are proportional to it
    assert a.spread == pytest.approx(0.0501 / 0.0484)
    for needed in (a.offset_needed, a.rate_needed):
        assert max(needed) / min(needed) == pytest.approx(a.spread)
    assert a.rate_needed[0] == pytest.approx(0.0487 * KP, rel=1e-9)  # IAE = e'0 / K_P
    assert a.offset_needed[0] == pytest.approx(0.0487 * KP / KD, rel=1e-9)  # IAE = K_D e0 / K_P
    for branch in ("out", "in"):
        rates = a.rest_rate_error[branch]
        assert abs(rates[1]) < 1e-12  # phi_2 = 90 deg: joint 2 does not see -0.1 pi m/s along x
        assert a.rest_iae[branch][0] == pytest.approx(abs(rates[0]) / KP, rel=1e-9)
        assert a.rest_iae[branch][1] < 1e-12


def test_claim_b_no_stable_ki_brings_pid_over_pd_near_the_papers_ratio() -> None:
    b = claims.claim_b(kp_grid=(10.0, 85.0), zeta_grid=(1.0, 8.0), n_dirs=60, n_ki=20)
    assert b.paper_ratio == pytest.approx(0.0249 / 0.1472)
    assert b.confirmed
    # at the shipped gains PID never beats PD by more than 0.1 % on an initial error ...
    assert b.shipped_short.ratio_exact > 0.999
    assert b.shipped_long.ratio_exact > 0.999
    # ... over a long horizon not for any gains; within 2-5 s at best by 40 % (far from 0.17)
    assert b.any_long.ratio_exact > 0.999
    assert 0.5 < b.any_short.ratio_exact < 0.7
    for point in (b.shipped_short, b.any_short):
        assert ErrorDynamics(point.kp, point.kd, point.ki).stable
        assert point.ratio_grid == pytest.approx(point.ratio_exact, rel=1e-3)
        exact = ivp_iae(
            ErrorDynamics(point.kp, point.kd, point.ki), point.horizon, point.e0, point.edot0
        ) / ivp_iae(ErrorDynamics(point.kp, point.kd), point.horizon, point.e0, point.edot0)
        assert point.ratio_exact == pytest.approx(exact, rel=1e-7)


def test_claim_c_table_sized_persistent_error_keeps_the_undisturbed_ratio_high() -> None:
    c = claims.claim_c(kp_grid=(10.0, 85.0), zeta_grid=(1.0, 8.0), n_ki=24)
    assert c.confirmed
    assert c.paper_size_ratio == pytest.approx(0.1472 / 2.7182)
    bound = c.consistent
    assert 0.85 <= bound.disturbed_ratio <= 0.95
    assert abs(bound.pd_size_ratio / c.paper_size_ratio - 1.0) <= 0.25
    assert bound.undisturbed_ratio > 0.6  # the "about 0.40" is refuted: it is higher
    # only a persistent error larger than the disturbed one gets down to the paper's 0.17
    assert c.unconstrained.undisturbed_ratio < c.paper_undisturbed
    assert c.unconstrained.pd_size_ratio > 1.0
    # the bound recomputed exactly (linear_iae and solve_ivp) at the point found
    dyn, pd = ErrorDynamics(bound.kp, bound.kd, bound.ki), ErrorDynamics(bound.kp, bound.kd)
    persistent = (StepInput(bound.rho, 0.0),)
    both = (*persistent, StepInput(1.0, 1.15))
    undisturbed = linear_iae(dyn, 4.0, inputs=persistent) / linear_iae(pd, 4.0, inputs=persistent)
    assert undisturbed == pytest.approx(bound.undisturbed_ratio, rel=1e-3)
    disturbed = ivp_iae(dyn, 4.0, 0.0, 0.0, both) / ivp_iae(pd, 4.0, 0.0, 0.0, both)
    assert disturbed == pytest.approx(bound.disturbed_ratio, rel=1e-3)


def test_claim_d_joint_2_has_the_largest_offset_under_a_torque_at_each_joint(params) -> None:
    d = claims.claim_d()
    assert d.confirmed
    assert d.paper_j2_ratio == pytest.approx(0.7993 / (0.5 * (0.9494 + 0.9695)))
    for branch in ("out", "in"):
        assert d.j2_ratio[branch] > 1.0 > d.paper_j2_ratio
    # the means again, one point of Eq. 37 at a time on a coarser grid, M^-1 by inversion
    for branch in ("out", "in"):
        accel = []
        for t in np.arange(1.15, 4.0 + 1e-9, 0.01):
            ref = joint_reference(paper_eq37(), float(t), params.geometry, branch)
            accel.append(np.abs(np.linalg.inv(dynamics.mass_matrix(ref.q, params)) @ np.ones(3)))
        np.testing.assert_allclose(np.mean(accel, axis=0), d.mean_accel[branch], rtol=5e-3)


def test_physics_consistency_claim_d_pattern_matches_the_closed_loop(ideal_plant) -> None:
    # Started on the trajectory, the disturbed PD error is the response of Eq. 34 to
    # w = -(M(q)^-1 d)(t); after a transient of ~0.3 s it sits at the steady offset, with M at
    # the offset state (errors of 0.25-0.5 rad: M(q_d) alone would predict twice the IAE).
    step = Disturbance("joint_torque", (1.0, 1.0, 1.0), Profile("step", start=1.15))
    measured = _pd_run(ideal_plant, InitialCondition(kind="on_trajectory"), [step])
    d = claims.claim_d()
    assert np.argmax(measured) == 1
    np.testing.assert_allclose(measured, d.offset_iae["out"], rtol=0.05)
    assert d.offset_j2_ratio["out"] > d.j2_ratio["out"] > 1.0


def test_reference_match_of_the_paper_itself_is_perfect() -> None:
    match = reference.reference_match(reference.paper_runs())
    assert (match.n_numbers, match.within_10, match.within_25) == (24, 24, 24)
    assert match.median_rel_error == 0.0 and match.max_rel_error == 0.0
    assert match.pid_pd_undisturbed == pytest.approx((0.0249 / 0.1472,) * 2, rel=1e-3)
    assert match.pid_pd_disturbed == pytest.approx((2.4377 / 2.7182,) * 2, rel=1e-4)
    j2 = (0.7993 + 0.7165 + 0.4982 + 0.4161) / (
        0.5 * (0.9494 + 0.8562 + 0.5925 + 0.4525 + 0.9695 + 0.8650 + 0.5975 + 0.5604)
    )
    assert match.j2_ratio_disturbed == pytest.approx((j2, j2))
    assert (match.n_fitted, match.n_predicted) == (24, 0)


def test_reference_match_counts_errors_and_fitted_against_predicted_numbers() -> None:
    runs = reference.paper_runs()
    for k, run in enumerate(runs):  # half the runs 20 % high, half 5 % low
        run["iae_rad"] = [v * (1.2 if k % 2 else 0.95) for v in run["reference_iae_rad"]]
    fitted = [r["controller"] for k, r in enumerate(runs) if k % 2 == 0]
    match = reference.reference_match(runs, fitted_runs=fitted, n_parameters=3)
    assert (match.within_10, match.within_25) == (12, 24)
    assert match.max_rel_error == pytest.approx(0.2)
    assert (match.n_fitted, match.n_predicted, match.n_parameters) == (12, 12, 3)
    assert match.fitted_median_rel_error == pytest.approx(0.05)
    assert match.predicted_median_rel_error == pytest.approx(0.2)
    assert match.objective == pytest.approx(0.05)
    with pytest.raises(ValueError, match="nope"):
        reference.reference_match(runs, fitted_runs=["nope"])
    with pytest.raises(ValueError, match="reference"):
        reference.reference_match([{**runs[0], "reference_iae_rad": None}])


def test_runs_from_metrics_reads_kind_and_references_from_the_stored_scenario() -> None:
    scenario = load_scenario(Path(__file__).parent.parent / "scenarios" / "paper_table4.yaml")
    document = {
        "scenario": scenario.resolved(),
        "runs": [
            {"controller": c.name, "iae_rad": [0.1, 0.1, 0.1], "disturbed": c.disturbed}
            for c in scenario.controllers
        ],
    }
    runs = reference.runs_from_metrics(document)
    assert [r["kind"] for r in runs][:4] == ["pd", "pid", "fuzzy_pd", "fuzzy_pid"]
    assert runs[0]["reference_iae_rad"] == [0.0487, 0.0484, 0.0501]
    match = reference.reference_match(runs)
    assert match.n_numbers == 24
    assert match.pid_pd_undisturbed == pytest.approx((1.0, 0.0249 / 0.1472), rel=1e-3)


def test_command_line_prints_every_claim(capsys) -> None:
    assert report.main(["--quick"]) == 0
    out = capsys.readouterr().out
    for claim in ("(a) CONFIRMED", "(b)", "(c)", "(d)"):
        assert claim in out


def test_command_line_compares_a_metrics_file_and_refuses_a_bad_one(tmp_path, capsys) -> None:
    scenario = load_scenario(Path(__file__).parent.parent / "scenarios" / "paper_table4.yaml")
    runs = [
        {"controller": c.name, "iae_rad": [2 * v for v in c.reference_iae_rad],
         "peak_torque_nm": [1.0, 2.5, 1.5]}
        for c in scenario.controllers
    ]  # fmt: skip
    good = tmp_path / "x.metrics.json"
    good.write_text(json.dumps({"scenario": scenario.resolved(), "runs": runs}))
    assert report.main(["--metrics", str(good)]) == 0
    out = capsys.readouterr().out
    assert "24 numbers: median rel. error 1.000" in out
    assert "within 25 %: 0" in out and "peak torque 2.500 N.m" in out
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    assert report.main(["--metrics", str(bad)]) == 3
    assert "bad.json: cannot compare" in capsys.readouterr().out


def test_a_reading_with_a_joint_offset_runs_from_the_command_line(tmp_path) -> None:
    path = Path(__file__).parent.parent / "scenarios" / "table4" / "weight_joint_offset.yaml"
    command = [sys.executable, "-m", "delta_sim", "run", str(path), "--out", str(tmp_path)]
    done = subprocess.run([*command, "--duration", "0.02", "--no-progress"], capture_output=True)
    assert done.returncode == 0, done.stderr.decode()
    document = json.loads((tmp_path / "weight_joint_offset.metrics.json").read_text())
    # every joint starts 0.2245 rad off its reference (and only converges from there)
    assert document["runs"][0]["max_abs_error_rad"] == pytest.approx([0.2245] * 3, rel=1e-6)
