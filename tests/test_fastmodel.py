"""The single-state fast path against the reference model delta_sim.model.dynamics.dynamics_terms.

Every expectation comes from the reference implementation (or from kinematics), never from
numbers produced by delta_sim.model.fastmodel itself.

Accuracy: both implementations round differently, so they agree only to the conditioning of
the state. Away from singularities (kinematics.singularity >= 0.01 for both kinds) the test asks
for 1e-12 relative (max |fast - ref| / max |ref| per term); in the thin shell of reachable states
closer to a singularity than that, the reference itself is off the exact value by up to ~1e-14 /
s (checked against an extended-precision evaluation when the fast path was written), so the
bound there is 1e-14 / s, which is above 1e-12.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from delta_sim.model import dynamics, kinematics
from delta_sim.model.fastmodel import FastModel, evaluate_many, fast_dynamics_terms
from delta_sim.model.params import PAPER_PARAMS, Geometry, Masses, RobotParams

OTHER_PARAMS = RobotParams(
    geometry=Geometry(r=0.21, a=0.23, b=0.31, h=0.07, phi=(0.1, 2.2, 4.1)),
    masses=Masses(m_p=0.9, m_a=0.45, m_b=0.07, g=9.81),
)
"""Another robot: other lengths, limb angles that are not 0/90/180 degrees, other masses."""

RTOL = 1e-12
SING_MARGIN = 0.01
N_STATES = 600
TERMS = ("M", "C", "G", "H")


def _states(params: RobotParams, n: int, seed: int, branch: str = "out") -> list[tuple]:
    """n random reachable states (q rad, qdot rad/s, p m, singularity measure), as the brief:
    p uniform in x, y in [-0.15, 0.15], z in [-0.36, -0.2], kept where the IK succeeds."""
    rng = np.random.default_rng(seed)
    out: list[tuple] = []
    while len(out) < n:
        p = rng.uniform([-0.15, -0.15, -0.36], [0.15, 0.15, -0.2])
        try:
            q = kinematics.actuated_angles(p, params.geometry, branch)  # type: ignore[arg-type]
        except kinematics.UnreachableError:
            continue
        s = kinematics.singularity(q, p, params.geometry)
        out.append((q, rng.normal(0.0, 2.0, 3), p, float(min(s.inverse, s.direct))))
    return out


def _relative_errors(got: dynamics.DynamicsTerms, ref: dynamics.DynamicsTerms) -> list[float]:
    errors = []
    for name in TERMS:
        a, b = getattr(got, name), getattr(ref, name)
        assert a.shape == b.shape and a.dtype == np.float64, name
        errors.append(float(np.max(np.abs(a - b)) / np.max(np.abs(b))))
    return errors


@pytest.mark.parametrize(
    ("params", "seed"), [(PAPER_PARAMS, 20261213), (OTHER_PARAMS, 7)], ids=["paper", "other"]
)
def test_equals_reference_on_random_reachable_states(params: RobotParams, seed: int) -> None:
    model = FastModel(params)
    well_conditioned = 0
    worst = 0.0
    for q, qdot, _p, sing in _states(params, N_STATES, seed):
        ref = dynamics.dynamics_terms(q, qdot, params)
        for got in (model(q, qdot), fast_dynamics_terms(q, qdot, params)):
            errors = _relative_errors(got, ref)
            bound = RTOL if sing >= SING_MARGIN else 1e-14 / sing
            assert max(errors) <= bound, (q, qdot, sing, dict(zip(TERMS, errors, strict=True)))
        if sing >= SING_MARGIN:
            well_conditioned += 1
            worst = max(worst, *errors)
    assert well_conditioned >= 500, well_conditioned
    assert worst <= RTOL


def test_the_platform_is_the_reference_forward_kinematics() -> None:
    # G holds m g (J^-1)_{z,:} and M holds J^-T J^-1: a wrong assembly mode or platform point
    # would show in both. The "in" (knee-in) branch gives other joint angles for the same p.
    for params in (PAPER_PARAMS, OTHER_PARAMS):
        model = FastModel(params)
        for q, qdot, _p, sing in _states(params, 100, seed=3, branch="in"):
            errors = _relative_errors(model(q, qdot), dynamics.dynamics_terms(q, qdot, params))
            assert max(errors) <= (RTOL if sing >= SING_MARGIN else 1e-14 / sing)


def test_accepts_lists_and_returns_independent_arrays() -> None:
    q = kinematics.actuated_angles(np.array([0.02, -0.03, -0.3]), PAPER_PARAMS.geometry)
    qdot = [0.4, -1.0, 0.7]
    got = fast_dynamics_terms(q.tolist(), qdot, PAPER_PARAMS)
    ref = dynamics.dynamics_terms(q, qdot, PAPER_PARAMS)
    assert max(_relative_errors(got, ref)) <= RTOL
    assert got.M.shape == (3, 3) and got.C.shape == (3, 3)
    assert got.G.shape == (3,) and got.H.shape == (3,)
    before = (got.C.copy(), got.G.copy(), got.H.copy())
    got.M[:] = 0.0  # the four arrays do not overlap
    for arr, old in zip((got.C, got.G, got.H), before, strict=True):
        np.testing.assert_array_equal(arr, old)
    np.testing.assert_array_equal(got.M, 0.0)


def test_unreachable_q_raises_like_the_reference() -> None:
    # All upper links horizontal and outwards: the sphere centres of limbs 1 and 3 are
    # 2 (r - h + a) = 0.48 m apart, more than 2 b = 0.4 m.
    q = np.zeros(3)
    with pytest.raises(kinematics.UnreachableError) as ref_error:
        dynamics.dynamics_terms(q, np.zeros(3), PAPER_PARAMS)
    with pytest.raises(kinematics.UnreachableError) as fast_error:
        fast_dynamics_terms(q, np.zeros(3), PAPER_PARAMS)
    assert str(fast_error.value) == str(ref_error.value)
    with pytest.raises(kinematics.UnreachableError, match="the rods cannot meet"):
        FastModel(OTHER_PARAMS)(np.array([0.0, 0.0, 0.0]), np.zeros(3))


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_angles_raise_like_the_reference(bad: float) -> None:
    q = np.array([-0.5, bad, -0.6])
    with pytest.raises(kinematics.UnreachableError) as ref_error:
        dynamics.dynamics_terms(q, np.zeros(3), PAPER_PARAMS)
    with pytest.raises(kinematics.UnreachableError) as fast_error:
        fast_dynamics_terms(q, np.zeros(3), PAPER_PARAMS)
    assert str(fast_error.value) == str(ref_error.value)  # the reference saw the same q


@pytest.mark.parametrize("shape", [(2,), (4,), (1, 3), (5, 3)])
def test_only_one_state(shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match=r"one state: q of shape \(3,\), got"):
        fast_dynamics_terms(np.full(shape, -0.5), np.zeros(3), PAPER_PARAMS)
    with pytest.raises(ValueError, match=r"one state: qdot of shape \(3,\), got"):
        FastModel(PAPER_PARAMS)(np.full(3, -0.5), np.zeros(shape))


@pytest.mark.parametrize("params", [PAPER_PARAMS, OTHER_PARAMS], ids=["paper", "other"])
def test_regular_states_never_fall_back_to_the_reference(
    params: RobotParams, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The reference is only for degenerate states (module doc). A fast path that wrongly
    # hands regular states to it would still agree with it, so the test forbids the hand-off.
    states = _states(params, 200, 11)
    expected = [dynamics.dynamics_terms(q, qdot, params) for q, qdot, _, _ in states]

    def forbidden(*args: object) -> None:
        raise AssertionError(f"fell back to the reference at {args[:2]}")

    monkeypatch.setattr(dynamics, "dynamics_terms", forbidden)
    model = FastModel(params)
    for (q, qdot, _, sing), ref in zip(states, expected, strict=True):
        bound = RTOL if sing >= SING_MARGIN else 1e-14 / sing
        assert max(_relative_errors(model(q, qdot), ref)) <= bound


def test_model_is_an_immutable_value_shared_safely_between_threads() -> None:
    model = FastModel(PAPER_PARAMS)
    assert model == FastModel(PAPER_PARAMS) and model != FastModel(OTHER_PARAMS)
    with pytest.raises(AttributeError):
        model.params = OTHER_PARAMS  # type: ignore[misc]
    states = _states(PAPER_PARAMS, 40, seed=5)
    expected = [dynamics.dynamics_terms(q, qd, PAPER_PARAMS) for q, qd, _, _ in states]
    failures: list[str] = []

    def work() -> None:
        for _ in range(20):
            for (q, qd, _, sing), ref in zip(states, expected, strict=True):
                bound = RTOL if sing >= SING_MARGIN else 1e-14 / sing
                if max(_relative_errors(model(q, qd), ref)) > bound:
                    failures.append(f"{q}")

    threads = [threading.Thread(target=work) for _ in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not failures


SUBNORMAL_SPACINGS = 2**12


def _subnormal_floor_of_c(q: np.ndarray, qdot: np.ndarray) -> float:
    """Absolute agreement floor for C (kg m^2/s) where the state's velocities are subnormal.

    Below float64's normal range (|x| < 2.2e-308) every product is rounded to a multiple of the
    subnormal spacing 2^-1074 = 4.9e-324: an absolute error that does not shrink with the
    value, so a relative bound cannot hold there. C is linear in qdot, C(q, qdot) =
    C(q, u) max|qdot| with u = qdot / max|qdot|, so such an error is that of evaluating C at a
    qdot off by some subnormal spacings: floor = 2^12 spacings x max|C(q, u)|, the magnitude of
    C per unit joint rate. Over 8000 random reachable states (near-singular ones included)
    with |qdot| from 1e-324 to 1e-305, wherever the relative bound failed the two
    implementations differed by at most 442 spacings x max|C(q, u)|. The floor is
    2e-308 / max|qdot| of the relative bound: nothing for any |qdot| above about 1e-300.
    """
    u = qdot / np.max(np.abs(qdot))
    per_unit_rate = float(np.max(np.abs(dynamics.dynamics_terms(q, u, PAPER_PARAMS).C)))
    return SUBNORMAL_SPACINGS * float(np.finfo(float).smallest_subnormal) * per_unit_rate


@settings(max_examples=200, deadline=None)
# Seen failing (1 of 16 fresh runs) before the subnormal floor: C about 1e-312, 1.6e-11 relative.
@example(p=(0.1, 0.1, -0.3), qdot=(2.2e-311, 0.0, 0.0))
@example(p=(0.05, -0.05, -0.25), qdot=(5e-324, 0.0, -5e-324))  # the smallest subnormal
@example(p=(0.05, -0.05, -0.25), qdot=(1e-300, 0.0, 0.0))  # tiny but normal: relative bound
@given(
    p=st.tuples(st.floats(-0.15, 0.15), st.floats(-0.15, 0.15), st.floats(-0.36, -0.2)),
    qdot=st.tuples(*[st.floats(-6.0, 6.0)] * 3),
)
def test_property_equals_reference(p: tuple[float, float, float], qdot: tuple[float, ...]) -> None:
    p_arr = np.array(p)
    try:
        q = kinematics.actuated_angles(p_arr, PAPER_PARAMS.geometry)
    except kinematics.UnreachableError:
        return
    s = kinematics.singularity(q, p_arr, PAPER_PARAMS.geometry)
    sing = float(min(s.inverse, s.direct))
    if sing < 1e-6:  # at a singularity both are meaningless
        return
    ref = dynamics.dynamics_terms(q, np.array(qdot), PAPER_PARAMS)
    got = fast_dynamics_terms(q, qdot, PAPER_PARAMS)
    ref_scale = [np.max(np.abs(getattr(ref, name))) for name in TERMS]
    if min(ref_scale) == 0.0:  # e.g. qdot = 0 gives C = 0: compare absolutely
        for name in TERMS:
            np.testing.assert_allclose(getattr(got, name), getattr(ref, name), atol=1e-12)
        return
    rtol = RTOL if sing >= SING_MARGIN else 1e-14 / sing
    floors = {"C": _subnormal_floor_of_c(q, np.array(qdot))}
    for name in TERMS:
        a, b = getattr(got, name), getattr(ref, name)
        bound = rtol * np.max(np.abs(b)) + floors.get(name, 0.0)
        assert np.max(np.abs(a - b)) <= bound, (name, p, qdot, sing)


def test_evaluate_many_equals_the_reference_row_by_row_and_flags_bad_rows(kernel_path: str) -> None:
    """Batched model of robots with different parameters (compiled kernel or the single-state
    path), against dynamics.dynamics_terms per row; unassemblable rows get their exception."""
    states = _states(PAPER_PARAMS, 40, 3) + _states(OTHER_PARAMS, 40, 4)
    models = [FastModel(PAPER_PARAMS)] * 40 + [FastModel(OTHER_PARAMS)] * 40
    q = np.array([s[0] for s in states])
    qdot = np.array([s[1] for s in states])
    q[5] = (0.0, 0.0, 0.0)  # links level: limbs 1 and 3 are farther apart than 2 b
    q[50, 1] = np.nan
    M, H, failures = evaluate_many(models, q, qdot)
    assert set(failures) == {5, 50}
    assert isinstance(failures[5], kinematics.UnreachableError)
    for i, (model, s) in enumerate(zip(models, states, strict=True)):
        if i in failures:
            assert np.all(np.isnan(M[i])) and np.all(np.isnan(H[i]))
            continue
        ref = dynamics.dynamics_terms(s[0], s[1], model.params)
        bound = RTOL if s[3] >= SING_MARGIN else 1e-14 / s[3]
        assert np.max(np.abs(M[i] - ref.M)) <= bound * np.max(np.abs(ref.M))
        assert np.max(np.abs(H[i] - ref.H)) <= bound * np.max(np.abs(ref.H))
