"""Computed torque and the fuzzy supervisor, against Eqs. 34-35 solved in closed form,
the disturbance offset Eq. 34 predicts, and scikit-fuzzy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delta_sim.compiled import kernels
from delta_sim.control.computed_torque import (
    ComputedTorque,
    ComputedTorqueBatch,
    FuzzySupervisor,
    GainBounds,
    Gains,
    SupervisorScaling,
)
from delta_sim.control.fuzzy import FuzzySystem
from delta_sim.model import dynamics, trajectory
from delta_sim.model.kinematics import JointMotion, UnreachableError
from delta_sim.plant.disturbance import Disturbance, Profile
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.sim.closed_loop import simulate
from delta_sim.sim.config import RunConfig
from delta_sim.sim.initial import InitialCondition
from tests.skfuzzy_oracle import SkfuzzyOracle

# Every test runs with the compiled kernels and on the pure numpy path (tests/conftest.py).
pytestmark = pytest.mark.usefixtures("kernel_path")

HOLD = trajectory.Hold(point=(0.01, -0.02, -0.3))


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant(PlantSpec(fidelity="ideal"))


def pd(params, kp=100.0, kd=20.0, limit=10.0) -> ComputedTorque:
    return ComputedTorque(params, Gains(kp=kp, kd=kd), integral=False, torque_limit=limit)


def second_order_response(kp: float, kd: float, e0: float, de0: float, t: np.ndarray):
    """Solution of e'' + kd e' + kp e = 0 (Eq. 34) for e(0) = e0, e'(0) = de0."""
    disc = kd**2 - 4 * kp
    if abs(disc) < 1e-12:
        w = kd / 2
        return (e0 + (de0 + w * e0) * t) * np.exp(-w * t)
    r1, r2 = (-kd + np.sqrt(complex(disc))) / 2, (-kd - np.sqrt(complex(disc))) / 2
    b = (de0 - r1 * e0) / (r2 - r1)
    a = e0 - b
    return np.real(a * np.exp(r1 * t) + b * np.exp(r2 * t))


def test_pd_tracks_eq37_with_the_exact_model(plant, params) -> None:
    result = simulate(plant, pd(params), trajectory.paper_eq37(), RunConfig(duration=4.0))
    assert result.complete
    assert np.max(np.abs(result.q_d - result.q)) < 1e-4


def test_error_follows_the_closed_form_solution_of_eq34(plant, params) -> None:
    """From an initial error, e(t) solves Eq. 34. Sampled at 1 kHz with the torque held, the
    error acceleration is constant over each period: the exact solution of that is
    x_k = A^k x_0 with x = (e, e'), held to 1e-3; the continuous solution holds to within
    the sampling effect, 2 omega_n T of the initial error."""
    kp, kd = np.array([100.0, 400.0, 100.0]), np.array([20.0, 16.0, 30.0])  # critical, under, over
    period = 1e-3
    config = RunConfig(
        duration=1.5, initial=InitialCondition(kind="rest", offset=(0.01, -0.02, 0.015))
    )
    result = simulate(plant, pd(params, kp, kd), trajectory.paper_eq37(), config)
    e, de = result.q_d - result.q, result.qdot_d - result.qdot
    # Sampling couples the joints slightly, so every joint is held to the largest initial error.
    scale = max(max(abs(e[0, j]), abs(de[0, j]) / np.sqrt(kp[j])) for j in range(3))
    assert scale > 0.01
    for j in range(3):
        continuous = second_order_response(kp[j], kd[j], e[0, j], de[0, j], result.t)
        assert np.max(np.abs(e[:, j] - continuous)) < 2 * np.sqrt(kp[j]) * period * scale
        a = np.array(
            [
                [1 - kp[j] * period**2 / 2, period - kd[j] * period**2 / 2],
                [-kp[j] * period, 1 - kd[j] * period],
            ]
        )
        x, sampled = np.array([e[0, j], de[0, j]]), []
        for _ in range(len(result.t)):
            sampled.append(x[0])
            x = a @ x
        assert np.max(np.abs(e[:, j] - np.array(sampled))) < 1e-3 * scale


def test_pd_settles_to_the_offset_eq34_predicts_under_a_joint_torque(plant, params) -> None:
    """With tau + d on the plant, Eq. 34 becomes e'' + K_D e' + K_P e = -M^-1 d: the steady
    offset is e = -K_P^-1 M(q)^-1 d."""
    d = np.array([1.0, 1.0, 1.0])
    kp = np.array([100.0, 150.0, 200.0])
    disturbance = Disturbance("joint_torque", tuple(d), Profile(kind="step", start=0.2))
    config = RunConfig(duration=3.0, disturbances=(disturbance,))
    result = simulate(plant, pd(params, kp=kp, kd=2 * np.sqrt(kp)), HOLD, config)
    e_end = result.q_d[-1] - result.q[-1]
    predicted = -np.linalg.solve(dynamics.mass_matrix(result.q[-1], params), d) / kp
    np.testing.assert_allclose(e_end, predicted, rtol=2e-3)
    assert np.min(np.abs(predicted)) > 1e-3


def test_pid_drives_the_disturbance_offset_to_zero(plant, params) -> None:
    gains = Gains(kp=100.0, kd=20.0, ki=500.0)
    pid = ComputedTorque(params, gains, integral=True, torque_limit=10.0)
    disturbance = Disturbance("joint_torque", (1.0, 1.0, 1.0), Profile(kind="step", start=0.2))
    result = simulate(plant, pid, HOLD, RunConfig(duration=5.0, disturbances=(disturbance,)))
    e = np.abs(result.q_d - result.q)
    peak = e.max(axis=0)
    assert np.all(peak > 2e-3)
    assert np.all(e[-1] < 1e-3 * peak)


def lifting_run(params, anti_windup: bool, limit: float = 1.3):
    """PID from 5 cm below the hold point with actuators too weak to lift quickly."""
    plant = Plant(PlantSpec(torque_limit=limit))
    ctrl = ComputedTorque(
        params, Gains(kp=100, kd=20, ki=500), True, torque_limit=limit, anti_windup=anti_windup
    )
    config = RunConfig(duration=3.0, initial=InitialCondition(kind="rest", offset=(0, 0, -0.05)))
    return simulate(plant, ctrl, trajectory.Hold(point=(0.0, 0.0, -0.3)), config)


def test_torque_saturates_to_the_actuator_range(params) -> None:
    result = lifting_run(params, anti_windup=True)
    assert result.complete
    assert np.max(np.abs(result.tau_command)) > 1.3
    assert np.max(np.abs(result.tau)) <= 1.3
    np.testing.assert_allclose(result.tau, np.clip(result.tau_command, -1.3, 1.3))


def test_one_step_is_the_law_written_out_with_the_papers_dynamics(params) -> None:
    """Fuzzy-PID on a system other than the default one, one step from rest of the
    integrator, a hold correction, joint 1 saturating downwards and joint 2 upwards: tau, the
    unsaturated command, the gains, e and edot against Eqs. 28, 32, 33 written out with
    dynamics.inverse_dynamics (not fastmodel) and the supervisor's own gains."""
    # inputs inside the universe (not at its edges, where every grid gives the same output)
    scaling = SupervisorScaling(e=(0.5, 0.5, 0.5), edot=(2.0, 2.0, 2.0))
    supervisor = FuzzySupervisor(BOUNDS, scaling, FuzzySystem(n_points=101))
    # base gains other than the supervisor's low bounds: under a supervisor its bounds rule
    base = Gains(kp=1.0, kd=1.0, ki=1.0)
    ctrl = ComputedTorque(params, base, True, torque_limit=0.5, supervisor=supervisor)
    q, qdot = np.array([-0.75, -1.07, -1.12]), np.array([0.3, -0.2, 0.1])
    ref = JointMotion(
        q=np.array([-0.96, -1.07, -1.03]), qdot=np.array([0.1, 0.0, -0.2]),
        qddot=np.array([1.0, -2.0, 0.5]),
    )  # fmt: skip
    hold = np.array([0.05, -0.02, 0.01])
    out = ctrl(q, qdot, ref, 2e-3, hold_correction=hold)
    e, edot = ref.q - q, ref.qdot - qdot
    gains = supervisor.gains(e, edot)
    kp, ki, kd = gains[:, 0], gains[:, 1], gains[:, 2]
    u = ref.qddot + kd * edot + kp * e + ki * (e * 2e-3)
    command = dynamics.inverse_dynamics(q, qdot, u, params) + hold
    assert command[0] < -0.5 and command[1] > 0.5 > abs(command[2])  # the case described
    np.testing.assert_allclose(out.tau_command, command, rtol=0, atol=1e-9)
    np.testing.assert_allclose(out.tau, np.clip(command, -0.5, 0.5), rtol=0, atol=1e-9)
    np.testing.assert_allclose(out.gains, gains, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(out.e, e)
    np.testing.assert_array_equal(out.edot, edot)
    np.testing.assert_allclose(ctrl.integral_state, e * 2e-3, rtol=1e-12)


def test_a_state_the_model_cannot_assemble_fails_its_row_only(params) -> None:
    # q = 0 (all upper links horizontal, outwards) is unreachable: the rods cannot meet.
    controllers = [pd(params), pd(params, kp=50.0)]
    batch = ComputedTorqueBatch(controllers)
    q = np.array([[-0.96, -1.07, -1.03], [0.0, 0.0, 0.0]])
    q_d = np.full((2, 3), -0.958)
    zeros = np.zeros((2, 3))
    step = batch.step(np.arange(2), q, zeros, q_d, zeros, zeros, np.full(2, 1e-3), None)
    assert list(step.failures) == [1]
    assert isinstance(step.failures[1], UnreachableError)
    assert "cannot meet" in str(step.failures[1])
    assert np.isnan(step.tau[1]).all() and np.isnan(step.command[1]).all()
    alone = pd(params)(q[0], zeros[0], JointMotion(q_d[0], zeros[0], zeros[0]), 1e-3)
    np.testing.assert_array_equal(step.tau[0], alone.tau)
    with pytest.raises(UnreachableError, match="cannot meet"):
        pd(params)(q[1], zeros[1], JointMotion(q_d[1], zeros[1], zeros[1]), 1e-3)


def test_integer_inputs_give_the_float_inputs_torque(params) -> None:
    # Lists of Python ints (a user's call) are read as floats on both paths.
    ref = JointMotion(q=[-1, -1, -1], qdot=[0, 0, 0], qddot=[0, 0, 0])  # type: ignore[arg-type]
    ints = pd(params)([-1, -1, -1], [0, 0, 0], ref, 1e-3)  # type: ignore[arg-type]
    floats = pd(params)(np.full(3, -1.0), np.zeros(3), ref, 1e-3)
    np.testing.assert_array_equal(ints.tau, floats.tau)


def test_a_batch_of_two_fuzzy_systems_schedules_each_live_row_as_alone(params) -> None:
    # Two systems put the batch on the numpy path; only the second system's row is live.
    a, b = FuzzySystem(n_points=61), FuzzySystem(n_points=101)
    make = [
        lambda s=s: ComputedTorque(
            params, BOUNDS.low, False, 10.0, FuzzySupervisor(BOUNDS, system=s)
        )
        for s in (a, b, a)
    ]
    batch = ComputedTorqueBatch([m() for m in make])
    q, q_d = np.array([[-0.98, -1.06, -1.06]]), np.array([[-0.96, -1.07, -1.03]])
    zeros = np.zeros((1, 3))
    step = batch.step(np.array([1]), q, zeros, q_d, zeros, zeros, np.full(1, 1e-3), None)
    alone = make[1]()(q[0], zeros[0], JointMotion(q_d[0], zeros[0], zeros[0]), 1e-3)
    assert not np.allclose(alone.gains, BOUNDS.low.as_matrix())  # scheduled, not the low gains
    np.testing.assert_allclose(step.gains[0], alone.gains, rtol=0, atol=1e-12)
    np.testing.assert_allclose(step.tau[0], alone.tau, rtol=0, atol=1e-12)


def test_a_row_the_kernel_hands_back_gets_the_numpy_paths_torque(params, monkeypatch) -> None:
    """The compiled step hands a row whose model state it does not take (ok False: a
    degenerate state) to the single-state model; that row must come out as on the numpy path,
    saturation, hold correction and the integrator's next step included. Row 0 cannot be
    assembled (it fails, on both paths), row 1 is handed back, row 2 is computed by the kernel:
    a failure before a handed-back row must not end the hand-back, and the row handed back is
    not the last. It sets the path itself, so both of its kernel_path runs compare the two
    (without numba the kernel runs as Python: the same hand-back)."""
    compiled = kernels.computed_torque

    def handing_back(*args):
        # As the kernel does for a row it does not take: its integrator and u advanced, its
        # torque, command and saturation left unwritten.
        rows, saturated = args[0], args[8][-1]
        before = saturated[rows[1]].copy()
        tau, command, gains, u, ok = compiled(*args)
        ok[1] = False
        tau[1] = command[1] = 0.0
        saturated[rows[1]] = before
        return tau, command, gains, u, ok

    q = np.array([[0.0, 0.0, 0.0], [-0.93, -1.1, -0.99], [-0.98, -1.06, -1.06]])
    q_d = np.array([[-0.96, -1.07, -1.03]] * 3)
    qdot = np.array([[0.2, -0.1, 0.3], [0.4, 0.1, -0.2], [-0.3, 0.2, 0.1]])  # one per row
    hold = np.array([[0.01, -0.02, 0.03]] * 3)
    zeros = np.zeros((3, 3))
    steps = {}
    for path in ("compiled", "numpy"):
        monkeypatch.setattr(kernels, "ENABLED", path == "compiled")
        monkeypatch.setattr(kernels, "computed_torque", handing_back)
        pid = [ComputedTorque(params, Gains(kp=400, kd=40, ki=300), True, 1.0) for _ in "abc"]
        batch = ComputedTorqueBatch(pid)
        out = [
            batch.step(np.arange(3), q, qdot, q_d, zeros, zeros, np.full(3, 1e-3), hold)
            for _ in range(3)
        ]
        steps[path] = (out, batch.saturated.copy(), batch.int_e.copy())
    (c_out, c_sat, c_int), (n_out, n_sat, n_int) = steps["compiled"], steps["numpy"]
    assert np.abs(n_out[0].command[1]).max() > 1.0  # row 1 saturates
    for a, b in zip(c_out, n_out, strict=True):
        assert list(a.failures) == list(b.failures) == [0]
        assert np.isnan(a.tau[0]).all() and np.isnan(a.command[0]).all()
        np.testing.assert_allclose(a.command[1:], b.command[1:], rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.tau[1:], b.tau[1:], rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.e, b.e, rtol=0, atol=0)
        np.testing.assert_allclose(a.edot, b.edot, rtol=0, atol=0)
    np.testing.assert_array_equal(c_sat[1:], n_sat[1:])
    np.testing.assert_allclose(c_int, n_int, rtol=0, atol=1e-15)


def test_a_step_of_no_rows_returns_empty_arrays(params) -> None:
    batch = ComputedTorqueBatch([pd(params)])
    empty = np.zeros((0, 3))
    step = batch.step(np.zeros(0, np.intp), empty, empty, empty, empty, empty, np.zeros(0), None)
    assert step.tau.shape == step.command.shape == (0, 3) and not step.failures


@pytest.mark.parametrize("bad", [np.inf, np.nan, -1.0])
def test_a_gain_that_is_not_finite_and_non_negative_is_refused(bad: float) -> None:
    with pytest.raises(ValueError, match=r"kd must be non-negative"):
        Gains(kp=100.0, kd=[20.0, bad, 20.0])


@pytest.mark.parametrize("limit", [0.0, -1.0, np.nan])
def test_a_torque_limit_that_is_not_positive_is_refused(params, limit: float) -> None:
    with pytest.raises(ValueError, match=r"torque_limit must be positive \(N\.m\), got"):
        ComputedTorque(params, Gains(kp=1.0, kd=1.0), False, torque_limit=limit)


def test_reset_gives_a_fresh_controllers_step(params) -> None:
    # After 20 steps the integrator holds 20 steps of error; reset clears it (and the
    # saturation state), so the next steps are a new controller's.
    ref = JointMotion(q=np.array([-0.96, -1.07, -1.03]), qdot=np.zeros(3), qddot=np.zeros(3))
    q, qdot = np.array([-0.98, -1.06, -1.06]), np.zeros(3)
    used = ComputedTorque(params, Gains(kp=400, kd=40, ki=100), True, torque_limit=10.0)
    for _ in range(20):
        used(q, qdot, ref, 1e-3)
    assert np.all(np.abs(used.integral_state) > 1e-4)  # something to clear
    used.reset()
    fresh = ComputedTorque(params, Gains(kp=400, kd=40, ki=100), True, torque_limit=10.0)
    for _ in range(2):  # the second step reads the first's saturation state
        a, b = used(q, qdot, ref, 1e-3), fresh(q, qdot, ref, 1e-3)
        np.testing.assert_array_equal(a.tau_command, b.tau_command)
    np.testing.assert_array_equal(used.integral_state, fresh.integral_state)


def test_gain_bounds_name_the_first_gain_whose_high_is_below_its_low() -> None:
    low = Gains(kp=100.0, kd=20.0, ki=[5.0, 50.0, 5.0])
    GainBounds(low=low, high=low)  # equal bounds: a constant gain
    high = Gains(kp=100.0, kd=[20.0, 20.0, 10.0], ki=[5.0, 40.0, 5.0])
    with pytest.raises(ValueError) as error:
        GainBounds(low=low, high=high)
    assert str(error.value) == "gain bound of ki on joint 2: high 40.0 < low 50.0"


def test_anti_windup_stops_integrating_while_saturated(params) -> None:
    ref = JointMotion(q=np.array([-0.5, -0.5, -0.5]), qdot=np.zeros(3), qddot=np.zeros(3))
    q, qdot = np.array([-0.9, -0.5, -0.9]), np.zeros(3)
    results = {}
    for anti_windup in (True, False, None):  # None: the default, which is on
        options = {} if anti_windup is None else {"anti_windup": anti_windup}
        ctrl = ComputedTorque(params, Gains(kp=400, kd=40, ki=100), True, 1.0, **options)
        for _ in range(200):
            out = ctrl(q, qdot, ref, 1e-3)
        results[anti_windup] = ctrl.integral_state
        saturated = np.abs(out.tau_command) > 1.0
        assert saturated[0] and saturated[2]
    # Saturated joints pushed further by their error do not integrate after the first step.
    np.testing.assert_allclose(results[True][[0, 2]], 0.4 * 1e-3, rtol=1e-12)
    np.testing.assert_allclose(results[False][[0, 2]], 0.4 * 0.2, rtol=1e-12)
    np.testing.assert_array_equal(results[None], results[True])


def test_anti_windup_holds_for_a_command_under_1_n_m_above_a_smaller_limit(params) -> None:
    """A 0.3 N.m limit and joint 2's command 0.39 N.m, pushed further by its error: saturated
    upwards, so the integrator takes the first step's e dt only (the saturation sign must not
    depend on the command exceeding 1 N.m)."""
    q_d = np.array([-0.96, -1.07, -1.03])
    ref = JointMotion(q=q_d, qdot=np.zeros(3), qddot=np.zeros(3))
    q, qdot = q_d - np.array([0.0, 0.02, 0.0]), np.zeros(3)
    results = {}
    for anti_windup in (True, False):
        ctrl = ComputedTorque(
            params, Gains(kp=400, kd=40, ki=100), True, 0.3, anti_windup=anti_windup
        )
        for _ in range(3):
            out = ctrl(q, qdot, ref, 1e-3)
        assert 0.3 < out.tau_command[1] < 1.0 and out.tau[1] == 0.3  # the case described
        results[anti_windup] = ctrl.integral_state[1]
    assert results[True] == pytest.approx(0.02 * 1e-3, rel=1e-12)
    assert results[False] == pytest.approx(3 * 0.02 * 1e-3, rel=1e-12)


def test_anti_windup_shortens_saturation_and_error(params) -> None:
    runs = {aw: lifting_run(params, aw) for aw in (True, False)}
    saturated = {aw: np.sum(np.abs(r.tau_command) > 1.3) for aw, r in runs.items()}
    iae = {aw: np.trapezoid(np.abs(r.q_d - r.q), r.t, axis=0).sum() for aw, r in runs.items()}
    assert saturated[True] < 0.7 * saturated[False]
    assert iae[True] < 0.8 * iae[False]


# --- fuzzy supervisor ---------------------------------------------------------------------

BOUNDS = GainBounds(low=Gains(kp=100.0, kd=20.0, ki=200.0), high=Gains(kp=300.0, kd=40.0, ki=600.0))


@pytest.fixture(scope="module")
def supervisor() -> FuzzySupervisor:
    return FuzzySupervisor(BOUNDS)


def test_supervisor_keeps_conventional_gains_at_zero_error(supervisor) -> None:
    gains = supervisor.gains(np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(gains, BOUNDS.low.as_matrix(), rtol=1e-12)


def test_supervisor_raises_gains_while_the_error_grows(supervisor) -> None:
    s = supervisor.scaling
    growing = supervisor.gains(np.full(3, s.e[0]), np.full(3, s.edot[0]))
    np.testing.assert_allclose(growing, BOUNDS.high.as_matrix(), rtol=1e-12)
    decaying = supervisor.gains(np.full(3, s.e[0]), np.full(3, -s.edot[0]))
    np.testing.assert_allclose(decaying, BOUNDS.low.as_matrix(), rtol=1e-12)
    # Along edot = 0 (Table III's ZO column) a larger error gives a larger proportional gain.
    errors = np.linspace(0.0, s.e[0], 25)
    kp = [supervisor.gains(np.full(3, x), np.zeros(3))[0, 0] for x in errors]
    assert np.all(np.diff(kp) >= -1e-12) and kp[-1] > kp[0] + 0.5 * (300 - 100)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=3, max_size=3),
    st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=3, max_size=3),
)
def test_supervisor_gains_never_leave_their_bounds(supervisor, e, edot) -> None:
    gains = supervisor.gains(np.array(e), np.array(edot))
    assert np.all(gains >= BOUNDS.low.as_matrix()) and np.all(gains <= BOUNDS.high.as_matrix())


def test_supervisor_equals_the_gain_law_on_scikit_fuzzy(supervisor) -> None:
    oracle = SkfuzzyOracle(supervisor.system)
    limit = supervisor.engine.output_limit
    rng = np.random.default_rng(4)
    low, span = BOUNDS.low.as_matrix(), BOUNDS.high.as_matrix() - BOUNDS.low.as_matrix()
    s = supervisor.scaling
    for _ in range(4):
        e, edot = rng.normal(scale=0.02, size=3), rng.normal(scale=0.2, size=3)
        gains = supervisor.gains(e, edot)
        for j in range(3):
            for k in range(3):
                u = oracle(e[j] / s.e[k], edot[j] / s.edot[k])
                assert gains[j, k] == pytest.approx(
                    low[j, k] + span[j, k] * abs(u) / limit, abs=1e-9
                )


def test_fuzzy_pd_reacts_to_a_disturbance_and_beats_pd(plant, params) -> None:
    disturbance = Disturbance("joint_torque", (1.0, 1.0, 1.0), Profile(kind="step", start=0.5))
    config = RunConfig(duration=2.0, disturbances=(disturbance,))
    conventional = simulate(plant, pd(params, kp=100, kd=20), HOLD, config)
    bounds = GainBounds(low=Gains(kp=100, kd=20), high=Gains(kp=400, kd=40))
    fuzzy = ComputedTorque(params, Gains(kp=100, kd=20), False, 10.0, FuzzySupervisor(bounds))
    supervised = simulate(plant, fuzzy, HOLD, config, name="fuzzy_pd")
    before = supervised.t < 0.5
    np.testing.assert_allclose(supervised.gains[before, :, 0], 100.0, rtol=2e-3)
    assert np.max(supervised.gains[:, :, 0]) > 150.0
    assert np.all(supervised.gains[:, :, 0] <= 400.0) and np.all(supervised.gains[:, :, 2] <= 40.0)
    iae = {
        r.controller: np.trapezoid(np.abs(r.q_d - r.q), r.t, axis=0).sum()
        for r in (conventional, supervised)
    }
    assert iae["fuzzy_pd"] < 0.8 * iae["pd"]


def test_wrong_model_degrades_tracking(plant, params) -> None:
    exact = simulate(plant, pd(params), trajectory.paper_eq37(), RunConfig(duration=2.0))
    heavy = pd(params.with_payload(0.3))
    wrong = simulate(plant, heavy, trajectory.paper_eq37(), RunConfig(duration=2.0))
    assert np.max(np.abs(wrong.q_d - wrong.q)) > 10 * np.max(np.abs(exact.q_d - exact.q))


class GravityHold:
    """A Controller returning a bare torque: the model's gravity plus a stiff PD, one run."""

    kind = "gravity_hold"

    def __init__(self, params, fail_after: float | None = None) -> None:
        self.params, self.fail_after, self.t = params, fail_after, 0.0

    def reset(self) -> None:
        self.t = 0.0

    def __call__(self, q, qdot, ref: JointMotion, dt: float):
        self.t += dt
        if self.fail_after is not None and self.t > self.fail_after:
            raise RuntimeError("sensor cable cut")
        e, edot = ref.q - q, ref.qdot - qdot
        m = dynamics.dynamics_terms(q, qdot, self.params)
        return m.M @ (100.0 * e + 20.0 * edot) + m.G


def test_a_user_controller_through_the_protocol_holds_and_its_failure_stops_only_its_run(
    params,
) -> None:
    from delta_sim.control.computed_torque import Controller
    from delta_sim.sim.closed_loop import simulate_batch
    from delta_sim.sim.config import RunJob

    good, bad = GravityHold(params), GravityHold(params, fail_after=0.2005)
    assert isinstance(good, Controller) and isinstance(pd(params), Controller)
    config = RunConfig(duration=0.5, initial=InitialCondition(kind="rest", offset=(0, 0, 0.01)))
    ideal = PlantSpec(fidelity="ideal")
    jobs = [RunJob(ideal, c, HOLD, config, name) for c, name in ((good, "a"), (bad, "b"))]
    a, b = simulate_batch(jobs)
    # M (e'' + 20 e' + 100 e) = C qdot, small here: the 1 cm offset decays as Eq. 34 says.
    e = a.q_d - a.q
    expected = np.stack(
        [second_order_response(100.0, 20.0, e[0, j], 0.0, a.t) for j in range(3)], 1
    )
    assert a.complete and np.max(np.abs(e - expected)) < 0.05 * np.max(np.abs(e[0]))
    assert np.all(np.isnan(a.gains))
    # Its 201st call (t_k = 0.2 s) raises: steps 0..199 are kept.
    assert b.status == "diverged" and "sensor cable cut" in b.message and b.n == 200
    assert "t = 0.200 s" in b.message and b.t[-1] == pytest.approx(0.199)
