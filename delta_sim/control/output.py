"""What a controller must return at each control step, checked before the loop uses it.

A user's Controller returns a torque (N.m, one per actuator) or a ControlOutput
(delta_sim.control.computed_torque). check_output() turns either into a ControlOutput whose
arrays are float64 of the shapes the loop records: tau and, when given, tau_command, e and
edot of shape (3,) (or (N, 3) for a batch of N runs), gains (3 joints x kp, ki, kd) of shape
(3, 3) (or (N, 3, 3)), each signal a real number or array. Anything else (a scalar or a
5-vector broadcast or cut to three, complex numbers silently made real, booleans, text, None)
is refused with a ValueError saying what was returned and what is expected, so the loop stops
that run with the message instead of driving the robot with a torque the controller did not
mean. Finiteness is not checked here: a NaN torque is the loop's divergence, like a NaN state.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from delta_sim._types import Array
from delta_sim.control.computed_torque import ControlOutput

__all__ = ["ACTUATORS", "check_output", "describe"]

ACTUATORS = 3
_REAL = "iuf"  # numpy dtype kinds accepted: signed and unsigned integers, floats


def describe(value: Any) -> str:
    """What value is, briefly: its type and, for array-likes, shape and dtype."""
    if value is None:
        return "None"
    if isinstance(value, str | bytes):
        text = repr(value)
        return f"a {type(value).__name__} {text if len(text) <= 20 else text[:17] + '...'}"
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError):
        return f"a {type(value).__name__} that is not an array (ragged or of objects)"
    kind = "an array" if isinstance(value, np.ndarray) else f"a {type(value).__name__}"
    if arr.dtype == object:
        return f"{kind} of objects"
    return f"{kind} of shape {arr.shape} ({arr.dtype})"


def _real_array(value: Any, name: str, shape: tuple[int, ...], meaning: str) -> Array:
    """value as a float64 array of exactly `shape`; ValueError naming it otherwise."""
    expected = f"expected {meaning}: shape {shape}, real numbers"
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError):
        arr = None
    if arr is None or arr.dtype.kind not in _REAL or arr.shape != shape:
        raise ValueError(f"{name} that is {describe(value)}; {expected}")
    return arr.astype(np.float64)


def _shapes(runs: int | None) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The shapes of a torque and of gains: for one run, or a batch of `runs`."""
    if runs is None:
        return (ACTUATORS,), (ACTUATORS, 3)
    return (runs, ACTUATORS), (runs, ACTUATORS, 3)


def check_output(raw: Any, runs: int | None = None) -> ControlOutput:
    """The controller's return value as a checked ControlOutput (see the module docstring);
    runs: None for one run's call, N for a batch of N runs. Raises ValueError whose message
    continues "returned ...", e.g. "a torque that is an array of shape (5,) (float64);
    expected one torque per actuator (N.m) or a ControlOutput: shape (3,), real numbers"."""
    torque, gains_shape = _shapes(runs)
    per = "one torque per actuator (N.m)" if runs is None else f"{torque[1]} torques per run"
    if not isinstance(raw, ControlOutput):
        tau = _real_array(raw, "a torque", torque, per + " or a ControlOutput")
        return ControlOutput(tau=tau)
    signals = raw.signals
    if not isinstance(signals, Mapping):
        raise ValueError(f"signals that are {describe(signals)}; expected a mapping name -> value")
    checked = {}
    for key, value in signals.items():
        try:
            arr = np.asarray(value)
        except (ValueError, TypeError):
            arr = None
        if not isinstance(key, str) or arr is None or arr.dtype.kind not in _REAL + "b":
            raise ValueError(
                f"signal {key!r} that is {describe(value)}; expected a name (str) and a real "
                "number or array of a fixed shape"
            )
        checked[key] = arr.astype(np.float64)
    optional = {
        "tau_command": (raw.tau_command, torque, "the unsaturated command, " + per),
        "e": (raw.e, torque, "the joint error (rad) per joint"),
        "edot": (raw.edot, torque, "the joint error rate (rad/s) per joint"),
        "gains": (raw.gains, gains_shape, "kp, ki, kd of each joint"),
    }
    fields = {
        name: None if value is None else _real_array(value, f"{name} in its output", shape, what)
        for name, (value, shape, what) in optional.items()
    }
    tau = _real_array(raw.tau, "tau in its output", torque, per)
    return ControlOutput(tau=tau, signals=checked, **fields)
