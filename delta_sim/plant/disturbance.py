"""External disturbances: where they act and how they vary in time.

A disturbance is a 3-vector (N.m on the three actuated joints, N on the platform, or N.m on the
platform) times a time profile. The paper's "D = 1 N.m at t = 1.15 s" has two readings
(see docs/model.md): a torque on the platform, or 1 N.m at each actuated joint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic.dataclasses import dataclass as checked_dataclass

from delta_sim._types import PARAMETERS, FiniteFloat, NonNegativeFloat, Vector3

__all__ = ["TARGETS", "Disturbance", "DisturbanceTarget", "Profile", "total_disturbance"]

DisturbanceTarget = Literal["joint_torque", "platform_force", "platform_torque"]
TARGETS: tuple[DisturbanceTarget, ...] = ("joint_torque", "platform_force", "platform_torque")
ProfileKind = Literal["step", "pulse", "sinusoid"]


@checked_dataclass(frozen=True, config=PARAMETERS)
class Profile:
    """Scalar time law in [-1, 1], active on [start, end) s (end None: for ever).

    step: 1 while active; pulse: 1 for `duration` s from start; sinusoid:
    sin(2 pi frequency (t - start) + phase) while active.
    """

    kind: ProfileKind = "step"
    start: NonNegativeFloat = 0.0
    end: NonNegativeFloat | None = None
    duration: NonNegativeFloat = 0.0
    frequency: NonNegativeFloat = 0.0
    phase: FiniteFloat = 0.0

    def __post_init__(self) -> None:
        if self.end is not None and self.end <= self.start:
            raise ValueError(f"profile end ({self.end} s) must come after start ({self.start} s)")
        if self.kind == "pulse" and not self.duration > 0:
            raise ValueError(f"a pulse needs a positive duration (s), got {self.duration!r}")
        if self.kind == "sinusoid" and not self.frequency > 0:
            raise ValueError(f"a sinusoid needs a positive frequency (Hz), got {self.frequency!r}")

    def __call__(self, t: float) -> float:
        if t < self.start or (self.end is not None and t >= self.end):
            return 0.0
        if self.kind == "pulse":
            return 1.0 if t < self.start + self.duration else 0.0
        if self.kind == "sinusoid":
            return math.sin(2 * math.pi * self.frequency * (t - self.start) + self.phase)
        return 1.0

    def values(self, times: NDArray[np.float64]) -> NDArray[np.float64]:
        """The profile at each of times (s), bit for bit ``[self(t) for t in times]``: the loop
        evaluates a whole chunk of physics substeps at once. The sinusoid's phase is the same
        float arithmetic, and its sine is math.sin's (numpy's may differ in the last ulp)."""
        t = np.asarray(times, dtype=np.float64)
        active = ~(t < self.start)
        if self.end is not None:
            active &= ~(t >= self.end)
        if self.kind == "pulse":
            active &= t < self.start + self.duration
        if self.kind != "sinusoid":
            return active.astype(np.float64)
        phase = 2 * math.pi * self.frequency * (t[active] - self.start) + self.phase
        out = np.zeros(t.shape)
        out[active] = np.fromiter(map(math.sin, phase.tolist()), np.float64, phase.size)
        return out


@checked_dataclass(frozen=True, config=PARAMETERS)
class Disturbance:
    """A disturbance of `magnitude` (3 numbers: N.m for joint_torque and platform_torque, N for
    platform_force) on `target`, shaped by `profile`."""

    target: DisturbanceTarget
    magnitude: Vector3
    profile: Profile = Profile()

    def __call__(self, t: float) -> NDArray[np.float64]:
        return self.profile(t) * np.asarray(self.magnitude, dtype=float)


def total_disturbance(disturbances: Sequence[Disturbance], t: float) -> NDArray[np.float64]:
    """Sum of all disturbances at time t (s) as 9 numbers: joint torques (N.m), platform
    force (N), platform torque (N.m), in TARGETS order."""
    out = np.zeros(9)
    for d in disturbances:
        start = 3 * TARGETS.index(d.target)
        out[start : start + 3] += d(t)
    return out
