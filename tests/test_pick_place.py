"""The pick-and-place reference: Ruckig's pieces against the closed-form 7-phase profile, exact
derivatives against finite differences, the Cartesian limits, the blend radius, the schedule,
and the properties a cycle must have (longer span -> longer cycle, more jerk -> never longer)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delta_sim.model.pick_place import MotionLimits, PickPlace, rest_to_rest

LIMITS = MotionLimits(max_speed=2.0, max_acceleration=20.0, max_jerk=400.0)


def _cycle(**changes: object) -> PickPlace:
    data: dict[str, object] = {
        "centre": (0.0, 0.0, -0.27), "span": 0.305, "limits": LIMITS, "blend": 0.01,
        "dwell": 0.05, "cycles": 2,
    }  # fmt: skip
    data.update(changes)
    return PickPlace(**data)  # type: ignore[arg-type]


def _dense(pp: PickPlace, step: float = 2e-5) -> tuple[np.ndarray, ...]:
    t = np.arange(0.0, pp.end + 0.01, step)
    return (t, *pp.evaluate(t))


# --- the 1-D pieces against the textbook profile -------------------------------------------


def test_rest_to_rest_reaching_every_limit_takes_the_closed_form_time() -> None:
    """All three limits reached (D >= V (V/A + A/J), V >= A^2/J): T = D/V + V/A + A/J."""
    d, v, a, j = 0.3, 2.0, 20.0, 500.0
    move = rest_to_rest(d, v, a, j)
    assert move.end == pytest.approx(d / v + v / a + a / j, rel=1e-9)
    assert move.distance == pytest.approx(d, abs=1e-12)


def test_rest_to_rest_without_reaching_the_acceleration_limit() -> None:
    """V < A^2/J: the acceleration peaks at sqrt(V J) below A, and T = D/V + 2 sqrt(V/J)."""
    d, v, a, j = 0.3, 0.5, 50.0, 500.0
    move = rest_to_rest(d, v, a, j)
    assert move.end == pytest.approx(d / v + 2 * math.sqrt(v / j), rel=1e-9)
    _, _, acc, _ = move.evaluate(np.linspace(0, move.end, 20001))
    assert np.abs(acc).max() == pytest.approx(math.sqrt(v * j), rel=1e-3)


def test_rest_to_rest_short_move_is_pure_jerk() -> None:
    """Neither V nor A reached: four phases of |j| = J, T = 4 (D / (2 J))^(1/3)."""
    d, j = 1e-3, 100.0
    move = rest_to_rest(d, 10.0, 100.0, j)
    assert move.end == pytest.approx(4 * (d / (2 * j)) ** (1 / 3), rel=1e-9)


@pytest.mark.parametrize(
    "d, v, a, j",
    [
        (0.3, 2.0, 20.0, 500.0),
        (0.025, 1.4, 14.1, 283.0),
        (1e-3, 10.0, 100.0, 100.0),
        (0.3, 0.5, 50.0, 500.0),
    ],
)
def test_piecewise_cubic_is_ruckigs_own_trajectory(d, v, a, j) -> None:
    """The pieces' phases rebuilt as cubics give what Ruckig's Trajectory.at_time gives, and
    time_at what its get_first_time_at_position gives (Ruckig's code, not ours)."""
    import ruckig

    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [d]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    theirs = ruckig.Trajectory(1)
    ruckig.Ruckig(1).calculate(inp, theirs)
    ours = rest_to_rest(d, v, a, j)
    assert ours.end == pytest.approx(theirs.duration, rel=1e-12)
    t = np.linspace(0.0, theirs.duration, 257)
    p, vel, acc, _ = ours.evaluate(t[:-1])
    expected = np.array([[x[0] for x in theirs.at_time(float(s))] for s in t[:-1]])
    np.testing.assert_allclose(p, expected[:, 0], atol=1e-12)
    np.testing.assert_allclose(vel, expected[:, 1], atol=1e-10)
    np.testing.assert_allclose(acc, expected[:, 2], atol=1e-8)
    # (not at the end itself: there v = a = 0 and the position moves as dt^3, so the first
    # time it equals d is fixed only to (6 eps d / j)^(1/3), about 1e-6 s, in either code)
    for fraction in (0.1, 0.5, 0.9):
        assert ours.time_at(fraction * d) == pytest.approx(
            theirs.get_first_time_at_position(0, fraction * d), abs=1e-9
        )


# --- exact derivatives -----------------------------------------------------------------------


def test_derivatives_match_finite_differences_through_the_blends() -> None:
    pp = _cycle()
    t = np.linspace(0.013, pp.end - 0.01, 3001)
    h = 1e-7
    p_plus, v_plus, a_plus, _ = pp.evaluate(t + h)
    p_minus, v_minus, a_minus, _ = pp.evaluate(t - h)
    _, v, a, j = pp.evaluate(t)
    np.testing.assert_allclose(v, (p_plus - p_minus) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(a, (v_plus - v_minus) / (2 * h), atol=1e-4)
    # jerk is piecewise constant: compare away from its jumps only
    fd_jerk = (a_plus - a_minus) / (2 * h)
    smooth = np.linalg.norm(pp.evaluate(t + 2 * h)[3] - pp.evaluate(t - 2 * h)[3], axis=-1) == 0
    assert smooth.mean() > 0.9
    np.testing.assert_allclose(j[smooth], fd_jerk[smooth], atol=1e-2)


def test_the_trajectory_protocol_gives_the_same_motion() -> None:
    pp = _cycle()
    t = np.linspace(0.0, pp.end, 101)
    motion = pp(t)
    p, v, a, _ = pp.evaluate(t)
    np.testing.assert_array_equal(motion.p, p)
    np.testing.assert_array_equal(motion.pdot, v)
    np.testing.assert_array_equal(motion.pddot, a)
    assert pp(0.3).p.shape == (3,)


# --- geometry and schedule ---------------------------------------------------------------------


def test_pick_and_place_points_follow_centre_span_heading() -> None:
    pp = _cycle(heading=math.pi / 2, span=0.2, centre=(0.01, 0.02, -0.28))
    np.testing.assert_allclose(pp.pick, [0.01, -0.08, -0.28], atol=1e-15)
    np.testing.assert_allclose(pp.place, [0.01, 0.12, -0.28], atol=1e-15)
    np.testing.assert_allclose(pp.corners[:, 2], -0.28 + 0.025, atol=1e-15)


def test_arrives_at_rest_at_each_target_and_holds_through_the_dwell() -> None:
    pp = _cycle(t_start=0.2)
    s = pp.schedule
    assert len(s.arrivals) == 4 and list(s.is_pick) == [False, True, False, True]
    np.testing.assert_allclose(pp(0.0).p, pp.pick, atol=1e-15)
    np.testing.assert_allclose(pp(0.2).p, pp.pick, atol=1e-15)
    for arrive, leave, target in zip(s.arrivals, s.departures, s.targets, strict=True):
        assert leave - arrive == pytest.approx(0.05, abs=1e-12)
        for t in np.linspace(arrive, leave, 7):
            m = pp(t)
            np.testing.assert_allclose(m.p, target, atol=1e-12)
            np.testing.assert_allclose(m.pdot, 0.0, atol=1e-12)
            np.testing.assert_allclose(m.pddot, 0.0, atol=1e-9)
    assert s.motion_start == 0.2
    assert s.cycle_time == pytest.approx((s.departures[-1] - 0.2) / 2, rel=1e-12)
    np.testing.assert_allclose(pp(pp.end + 5.0).p, pp.pick, atol=1e-12)


def test_unblended_cycle_time_is_the_sum_of_the_closed_form_pieces() -> None:
    """blend 0: rise, traverse, descent one after the other (no overlap, so each uses the full
    limits): cycle = 2 (2 T(height) + T(span) + dwell), each T the closed form with every limit
    reached."""
    v, a, j = 0.2, 10.0, 1000.0
    pp = _cycle(blend=0.0, limits=MotionLimits(v, a, j), span=0.3, height=0.025, dwell=0.04)

    def closed(d: float) -> float:
        return d / v + v / a + a / j

    assert pp.axis_share == (1.0, 1.0, 1.0)
    expected = 2 * (2 * closed(0.025) + closed(0.3) + 0.04)
    assert pp.schedule.cycle_time == pytest.approx(expected, rel=1e-9)


def test_scale_runs_the_same_path_faster() -> None:
    """limits (V k, A k^2, J k^3) are the same motion in time t / k (dwell kept): the moving
    time shrinks by k and the path is the same."""
    slow, fast = _cycle(dwell=0.0), _cycle(dwell=0.0, scale=2.0)
    assert fast.schedule.cycle_time == pytest.approx(slow.schedule.cycle_time / 2, rel=1e-6)
    t = np.linspace(0.0, slow.end, 501)
    np.testing.assert_allclose(fast(t / 2).p, slow(t).p, atol=1e-9)


# --- the limits and the blend ---------------------------------------------------------------


def _assert_within(pp: PickPlace, limits: MotionLimits) -> None:
    _, _, v, a, j = _dense(pp)
    norm = np.linalg.norm
    assert norm(v, axis=-1).max() <= limits.max_speed * (1 + 1e-6)
    assert norm(a, axis=-1).max() <= limits.max_acceleration * (1 + 1e-6)
    assert norm(j, axis=-1).max() <= limits.max_jerk * (1 + 1e-6)


def _corner_distances(pp: PickPlace) -> np.ndarray:
    """Closest approach to the corner above the start and the one above the end of every
    move (pick -> place and back), one row per move."""
    t, p, *_ = _dense(pp)
    s = pp.schedule
    starts = np.concatenate([[s.motion_start], s.departures[:-1]])
    rows = []
    for begin, end, target in zip(starts, s.arrivals, s.targets, strict=True):
        inside = (t >= begin) & (t <= end)
        going = np.allclose(target, pp.place)
        first, second = (0, 1) if going else (1, 0)
        d = np.linalg.norm(p[inside, None, :] - pp.corners[None], axis=-1).min(axis=0)
        rows.append([d[first], d[second]])
    return np.array(rows)


def test_limits_and_blend_of_the_shipped_cycle() -> None:
    pp = _cycle()
    _assert_within(pp, LIMITS)
    d = _corner_distances(pp)
    assert d.shape == (4, 2) and np.all(d <= 0.01)
    # and the limits are used: each piece reaches its per-axis limit / sqrt(2) (the traverse
    # is long enough for all three), and the blends' summed jerk the full jerk limit
    *_, v, a, j = _dense(pp)
    share = 1 / math.sqrt(2)
    assert pp.axis_share == (share, share, share)
    assert np.linalg.norm(v, axis=-1).max() == pytest.approx(share * LIMITS.max_speed, rel=1e-3)
    assert np.linalg.norm(a, axis=-1).max() > 0.99 * share * LIMITS.max_acceleration
    assert np.linalg.norm(j, axis=-1).max() > 0.98 * LIMITS.max_jerk


@settings(max_examples=25, deadline=None)
@given(
    v=st.floats(0.2, 4.0),
    a=st.floats(2.0, 60.0),
    j=st.floats(50.0, 3000.0),
    span=st.floats(0.05, 0.35),
    height=st.floats(0.01, 0.05),
    blend_share=st.floats(0.0, 1.0),
)
def test_limits_and_blend_hold_for_any_limits(v, a, j, span, height, blend_share) -> None:
    limits = MotionLimits(v, a, j)
    blend = blend_share * min(height, span / 2)
    pp = _cycle(limits=limits, span=span, height=height, blend=blend, cycles=1, dwell=0.0)
    _assert_within(pp, limits)
    assert np.all(_corner_distances(pp) <= blend + 1e-9)


# --- properties of the cycle time ------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(
    v=st.floats(0.2, 4.0),
    a=st.floats(2.0, 60.0),
    j=st.floats(50.0, 3000.0),
    span=st.floats(0.05, 0.3),
    longer=st.floats(0.001, 0.1),
    blend_share=st.floats(0.0, 1.0),
)
def test_a_longer_span_takes_longer(v, a, j, span, longer, blend_share) -> None:
    """Longer is never shorter; strictly longer whenever the blend is at most half the
    height (the traverse, not the rise, then decides when the descent starts: the rise's last
    blend / 2 <= h / 2 takes no longer than the traverse's first span - blend >= blend from
    rest). A blend above half the height on a short span lets the vertical moves alone set
    the cycle, which a longer span then leaves unchanged."""
    limits = MotionLimits(v, a, j)
    height = 0.025
    blend = blend_share * height
    short = _cycle(limits=limits, span=span, blend=blend).schedule.cycle_time
    long = _cycle(limits=limits, span=span + longer, blend=blend).schedule.cycle_time
    assert long >= short
    if blend <= height / 2:
        assert long > short


@settings(max_examples=30, deadline=None)
@given(
    v=st.floats(0.2, 4.0),
    a=st.floats(2.0, 60.0),
    j=st.floats(50.0, 3000.0),
    span=st.floats(0.05, 0.35),
    blend=st.floats(0.0, 0.025),
)
def test_doubling_the_jerk_limit_never_lengthens_the_cycle(v, a, j, span, blend) -> None:
    base = _cycle(limits=MotionLimits(v, a, j), span=span, blend=blend)
    more = _cycle(limits=MotionLimits(v, a, 2 * j), span=span, blend=blend)
    assert more.schedule.cycle_time <= base.schedule.cycle_time * (1 + 1e-9)


# --- bad parameters ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "field, value", [("max_speed", 0.0), ("max_acceleration", -1.0), ("max_jerk", 0.0),
                     ("max_jerk", math.inf)],
)  # fmt: skip
def test_impossible_limits_name_the_field(field: str, value: float) -> None:
    values = {"max_speed": 1.0, "max_acceleration": 10.0, "max_jerk": 100.0, field: value}
    with pytest.raises(ValueError, match=f"{field} must be a positive finite number"):
        MotionLimits(**values)


def test_bad_cycle_parameters_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"blend 0\.03 m must be at most"):
        _cycle(blend=0.03)
    with pytest.raises(ValueError, match="span must be a positive"):
        _cycle(span=0.0)
    with pytest.raises(ValueError, match="cycles must be an integer"):
        _cycle(cycles=0)
    with pytest.raises(ValueError, match="dwell must be >= 0"):
        _cycle(dwell=-0.1)
