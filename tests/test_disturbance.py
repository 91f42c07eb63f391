"""Disturbance profiles and their sum, by target."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delta_sim.plant.disturbance import Disturbance, Profile, total_disturbance


def test_profiles() -> None:
    step = Profile(kind="step", start=1.15)
    assert step(1.149) == 0.0 and step(1.15) == 1.0 and step(100.0) == 1.0
    window = Profile(kind="step", start=1.0, end=2.0)
    assert window(1.5) == 1.0 and window(2.0) == 0.0
    pulse = Profile(kind="pulse", start=0.5, duration=0.1)
    assert pulse(0.55) == 1.0 and pulse(0.61) == 0.0 and pulse(0.4) == 0.0
    sine = Profile(kind="sinusoid", start=1.0, frequency=2.0, phase=0.3)
    assert sine(1.2) == pytest.approx(math.sin(2 * math.pi * 2.0 * 0.2 + 0.3))
    assert sine(0.9) == 0.0


def test_total_by_target() -> None:
    ds = [
        Disturbance("joint_torque", (1.0, 1.0, 1.0), Profile(start=1.0)),
        Disturbance("joint_torque", (0.5, 0.0, 0.0), Profile(kind="pulse", start=0.0, duration=2)),
        Disturbance("platform_force", (0.0, 0.0, -2.0)),
    ]
    total = total_disturbance(ds, 1.5)
    np.testing.assert_array_equal(total, [1.5, 1.0, 1.0, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(total_disturbance(ds, 2.5)[:3], [1.0, 1.0, 1.0])


def test_bad_profiles_are_named() -> None:
    with pytest.raises(ValueError, match="pulse needs a positive duration"):
        Profile(kind="pulse", start=1.0)
    with pytest.raises(ValueError, match="must come after start"):
        Profile(start=2.0, end=1.0)
    # The target's allowed values come from its Literal type (the scenario schema's too).
    with pytest.raises(ValueError, match="'joint_torque', 'platform_force' or 'platform_torque'"):
        Disturbance("elbow", (1.0, 0.0, 0.0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="magnitude"):
        Disturbance(target="joint_torque", magnitude=(1.0, 0.0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="start"):
        Profile(start=-1.0)


def test_profile_edges_and_the_sinusoid_phase_origin() -> None:
    # A pulse is active on [start, start + duration): off at its end (exact binary fractions).
    pulse = Profile(kind="pulse", start=0.5, duration=0.25)
    assert pulse(0.5) == 1.0 and pulse(0.7499) == 1.0 and pulse(0.75) == 0.0
    # The sinusoid's phase counts from its start, not from t = 0 (1.3 Hz: no whole number of
    # periods in the start time hides which).
    sine = Profile(kind="sinusoid", start=0.7, frequency=1.3, phase=-0.4)
    for t in (0.7, 0.9, 1.45, 3.0):
        assert sine(t) == pytest.approx(math.sin(2 * math.pi * 1.3 * (t - 0.7) - 0.4), abs=1e-12)
    slow = Profile(kind="sinusoid", frequency=0.25)  # any positive frequency, below 1 Hz too
    assert slow(1.0) == pytest.approx(1.0, abs=1e-12)
    assert Disturbance("joint_torque", (2.0, -1.0, 0.5), sine)(0.9) == pytest.approx(
        np.array([2.0, -1.0, 0.5]) * math.sin(2 * math.pi * 1.3 * 0.2 - 0.4), abs=1e-12
    )


def test_bad_sinusoid_and_empty_window_are_named() -> None:
    with pytest.raises(ValueError, match=r"sinusoid needs a positive frequency \(Hz\), got 0.0"):
        Profile(kind="sinusoid", start=1.0)
    with pytest.raises(ValueError, match=r"profile end \(1.0 s\) must come after start \(1.0 s\)"):
        Profile(start=1.0, end=1.0)
    assert Profile(start=1.0, end=1.5)(1.25) == 1.0


_times = st.floats(0.0, 5.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    kind=st.sampled_from(["step", "pulse", "sinusoid"]),
    start=st.floats(0.0, 3.0),
    window=st.one_of(st.none(), st.floats(1e-3, 3.0)),
    duration=st.floats(1e-3, 2.0),
    frequency=st.floats(1e-2, 50.0),
    phase=st.floats(-4.0, 4.0),
    times=st.lists(_times, min_size=0, max_size=40),
)
def test_profile_values_equal_the_scalar_law_bit_for_bit(
    kind: str, start: float, window: float | None, duration: float, frequency: float,
    phase: float, times: list[float],
) -> None:  # fmt: skip
    """The loop's chunked evaluation is the per-instant law, exactly (the recorded runs do
    not depend on how many substeps a chunk holds); instants on the window's edges included."""
    end = None if window is None else start + window
    profile = Profile(kind, start, end, duration, frequency, phase)  # type: ignore[arg-type]
    edges = [start, start + duration] + ([] if end is None else [end])
    t = np.array(times + edges + [math.nextafter(x, -math.inf) for x in edges])
    expected = np.array([profile(x) for x in t.tolist()])
    got = profile.values(t)
    assert got.dtype == np.float64 and got.shape == t.shape
    np.testing.assert_array_equal(got.view(np.int64), expected.view(np.int64))
