"""What the controller is told: the robot's joint sensors as a real one has them.

A scenario's ``sensing:`` section is a Sensing: optical encoders of encoder_counts counts per
joint revolution (absent: exact positions), a velocity estimator (the exact rate, the backward
difference of the quantized positions, or that difference through a Butterworth low-pass of
order 1 or 2), a measurement delay (s, a whole number of control periods) and Gaussian noise
and bias (SensorNoise: today's ``noise:``). The chain, per joint and control instant t_k
(sim.measurement runs it for a batch of runs):

    true q(t_k - delay) -> + bias + noise -> encoder: round to counts -> q_meas
    q_meas -> difference (q_meas[k] - q_meas[k-1]) / T -> [low-pass] -> qdot_meas
    (estimator exact: qdot_meas = true qdot(t_k - delay) + bias + noise)

MuJoCo has sensor delays but no encoder quantization (its sensor ``noise`` attribute does not
act on the simulation), and a velocity estimated from quantized positions needs the positions
first; so the whole chain is written here, at the control instants where the controller reads
it (docs/model.md says which part of the realism is MuJoCo's and which is delta_sim's).

Before t = 0 the robot is taken to have been moving as it moves at t = 0 (at rest, or at the
initial joint rates): the delay line and the estimator start filled with that past, so a
delayed or filtered run starts without a transient of the sensors' own.

All quantities SI: rad, rad/s, s, Hz.
"""

from __future__ import annotations

import math
from dataclasses import field
from typing import Annotated, Literal

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass as checked_dataclass

from delta_sim._types import PARAMETERS, Array, NonNegativeFloat, Vector3

__all__ = [
    "MAX_DELAY_STEPS",
    "PRESETS",
    "Estimator",
    "Sensing",
    "SensorNoise",
    "VelocityEstimate",
    "delay_steps",
    "estimator_response",
    "lowpass",
    "quantize",
]

Estimator = Literal["exact", "difference", "filtered"]
MAX_DELAY_STEPS = 1000
"""The longest measurement or command delay, in control periods or physics steps."""


@checked_dataclass(frozen=True, config=PARAMETERS)
class SensorNoise:
    """Gaussian noise (standard deviations) and constant biases on the measured joint angles
    (rad) and rates (rad/s); drawn from a generator seeded by the run's seed."""

    q_std: NonNegativeFloat = 0.0
    qdot_std: NonNegativeFloat = 0.0
    q_bias: Vector3 = (0.0, 0.0, 0.0)
    qdot_bias: Vector3 = (0.0, 0.0, 0.0)

    @property
    def active(self) -> bool:
        return bool(self.q_std or self.qdot_std or any(self.q_bias) or any(self.qdot_bias))


@checked_dataclass(frozen=True, config=PARAMETERS)
class VelocityEstimate:
    """How qdot_meas is made. exact: the true rate (plus noise); difference: the backward
    difference of the measured positions over one control period; filtered: that difference
    through a Butterworth low-pass of order 1 or 2 with its -3 dB point at cutoff_hz (Hz,
    below the control rate's Nyquist frequency; the bilinear transform prewarped there)."""

    estimator: Estimator = "exact"
    cutoff_hz: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    order: Literal[1, 2] = 2

    def __post_init__(self) -> None:
        if self.estimator == "filtered" and self.cutoff_hz is None:
            raise ValueError("estimator 'filtered' needs cutoff_hz (Hz), e.g. cutoff_hz: 150")
        if self.estimator != "filtered" and self.cutoff_hz is not None:
            raise ValueError(
                f"cutoff_hz is for estimator 'filtered'; estimator {self.estimator!r} takes none"
            )


@checked_dataclass(frozen=True, config=PARAMETERS)
class Sensing:
    """The joint sensors (see the module): encoder_counts per joint revolution (None: exact
    positions), the velocity estimate and the measurement delay (s). The noise is the run's
    SensorNoise (sim.config.RunConfig.noise; a scenario gives it as ``sensing.noise``)."""

    encoder_counts: Annotated[int, Field(ge=4, le=2**40)] | None = None
    velocity: VelocityEstimate = field(default_factory=VelocityEstimate)
    delay: Annotated[float, Field(ge=0, le=1.0, allow_inf_nan=False)] = 0.0

    @property
    def ideal(self) -> bool:
        """True when the controller reads the plant's own state (plus noise, if any): no
        encoder, no delay, the exact rate. Such a run takes today's path, bit for bit."""
        return (
            self.encoder_counts is None and self.delay == 0 and self.velocity.estimator == "exact"
        )

    @property
    def resolution(self) -> float:
        """One encoder count (rad); 0 for exact positions."""
        return 0.0 if self.encoder_counts is None else 2 * math.pi / self.encoder_counts

    def check(self, period: float) -> None:
        """ValueError naming the field unless the delay is a whole number of control periods
        (s) and the cutoff below the control rate's Nyquist frequency."""
        delay_steps(self.delay, period, "sensing.delay", "control period")
        cutoff = self.velocity.cutoff_hz
        nyquist = 0.5 / period
        if cutoff is not None and cutoff >= nyquist:
            raise ValueError(
                f"sensing.velocity.cutoff_hz {cutoff:g} Hz must be below the control rate's "
                f"Nyquist frequency {nyquist:g} Hz (half of {1 / period:g} Hz)"
            )


PRESETS: dict[str, dict[str, object]] = {
    "ideal": {},
    # A small industrial Delta robot's joint sensing (docs/model.md gives each number's source):
    # a 20-bit absolute encoder on the motor behind a 10:1 gearbox (10 * 2^20 counts per joint
    # turn), the drive's velocity from the encoder difference through a 2nd-order 150 Hz
    # low-pass, positions latched at the bus cycle's sync (no measurement delay of their own).
    "industrial": {
        "encoder_counts": 10 * 2**20,
        "velocity": {"estimator": "filtered", "cutoff_hz": 150.0, "order": 2},
        "delay": 0.0,
    },
}
"""Named sensing presets: the values a scenario's ``sensing: {preset: NAME}`` starts from; any
field given beside the preset replaces the preset's."""


def delay_steps(delay: float, step: float, where: str, unit: str) -> int:
    """delay (s) as a whole number of steps of step (s); ValueError naming where otherwise
    (the nearest allowed values in the message)."""
    k = round(delay / step)
    if not math.isclose(k * step, delay, rel_tol=1e-9, abs_tol=1e-12):
        below, above = math.floor(delay / step) * step, math.ceil(delay / step) * step
        raise ValueError(
            f"{where} {delay:g} s is not a whole number of {unit}s ({step:g} s): "
            f"use {below:g} or {above:g}"
        )
    if k > MAX_DELAY_STEPS:
        raise ValueError(f"{where} {delay:g} s is {k} {unit}s; at most {MAX_DELAY_STEPS}")
    return k


def quantize(q: Array, resolution: float) -> Array:
    """q (rad) rounded to the nearest whole count of resolution (rad); unchanged when 0. Half
    a count rounds up, as floor(q / r + 1/2)."""
    if resolution == 0:
        return q
    return np.floor(q / resolution + 0.5) * resolution


def lowpass(order: int, cutoff_hz: float, period: float) -> tuple[Array, Array]:
    """(b, a), three coefficients each (a[0] = 1; order 1 has b[2] = a[2] = 0), of the digital
    Butterworth low-pass of the given order whose -3 dB point is cutoff_hz at sampling period
    period (s): scipy.signal.butter, bilinear transform prewarped at the cutoff. (scipy.signal
    is imported here, not with the module: it costs 0.5-1.5 s, which every command would pay.)"""
    from scipy import signal

    b, a = signal.butter(order, cutoff_hz, btype="low", fs=1.0 / period)
    return np.pad(b, (0, 3 - len(b))), np.pad(a, (0, 3 - len(a)))


def estimator_response(velocity: VelocityEstimate, period: float, freq_hz: Array) -> Array:
    """The complex gain qdot_meas / qdot of the estimator at freq_hz (Hz) for the sampled
    signal (delay excluded): 1 for exact; (1 - z^-1) / (j w T) for the difference, times the
    low-pass B(z)/A(z) when filtered (z = exp(j w T))."""
    w = 2 * np.pi * np.asarray(freq_hz, dtype=float)
    if velocity.estimator == "exact":
        return np.ones_like(w, dtype=complex)
    z = np.exp(1j * w * period)
    h = (1 - 1 / z) / (1j * w * period)
    if velocity.estimator == "filtered":
        assert velocity.cutoff_hz is not None
        b, a = lowpass(velocity.order, velocity.cutoff_hz, period)
        h = h * np.polyval(b[::-1], 1 / z) / np.polyval(a[::-1], 1 / z)
    return h
