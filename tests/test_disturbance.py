"""Disturbance profiles and their sum, by target."""

from __future__ import annotations

import math

import numpy as np
import pytest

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
