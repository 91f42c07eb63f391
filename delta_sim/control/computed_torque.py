"""Computed-torque control with PD / PID feedback and fuzzy supervisory gain scheduling.

Section IV of the paper. The control law is Eq. 28, tau = M-hat(q) u + H-hat(q, qdot), with the
analytic model evaluated at the MEASURED state and its own parameters (so a scenario can give
the controller a wrong payload or mass on purpose), and u from Eq. 32 (PD) or Eq. 33 (PID):

    u = qddot_d + K_D (qdot_d - qdot) + K_P (q_d - q) [+ K_I int (q_d - q) dt].

With an exact model this leaves the linear error dynamics of Eqs. 34-35. Torques saturate to
the actuator range; the integral uses conditional integration (anti-windup): a joint whose
command is saturated does not integrate an error that would push it further into saturation.

Sampled-data hold compensation: the torque is computed at t_k and held for one control period
T. Held constant, it lags the torque the reference needs by half a period on average, which
leaves a tracking error of order T (5e-4 rad at 1 kHz on Eq. 37). With hold_compensation the
controller adds tau_d(t_k + T/2) - tau_d(t_k), the change of the model's inverse-dynamics
torque along the reference over half a period (precomputed for the whole reference by
hold_corrections); the feedback is unchanged.

The fuzzy supervisor (Figs. 5, 6, 9) re-tunes the gains of each joint from (e, edot) while the
robot runs; the gain law and its reasoning are in docs/control.md.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike
from pydantic.dataclasses import dataclass as checked_dataclass

from delta_sim._types import PARAMETERS, Array, IndexArray, PositiveFloat
from delta_sim.compiled import kernels
from delta_sim.control.fuzzy import FuzzyEngine, FuzzySystem, engine_for
from delta_sim.model import dynamics
from delta_sim.model.fastmodel import FastModel, evaluate_many
from delta_sim.model.kinematics import JointMotion
from delta_sim.model.params import RobotParams

__all__ = [
    "ComputedTorque",
    "ComputedTorqueBatch",
    "ControlOutput",
    "Controller",
    "ControllerKind",
    "FuzzySupervisor",
    "GainBounds",
    "Gains",
    "SupervisorScaling",
]

ControllerKind = Literal["pd", "pid", "fuzzy_pd", "fuzzy_pid"]
GAIN_NAMES = ("kp", "ki", "kd")


def _per_joint(value: float | ArrayLike, name: str, allow_zero: bool = True) -> Array:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    ok = np.all(np.isfinite(arr)) and (np.all(arr >= 0) if allow_zero else np.all(arr > 0))
    if not ok:
        kind = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name} must be {kind} (one number or one per joint), got {value!r}")
    return arr


@dataclass(frozen=True)
class Gains:
    """Diagonal feedback gains per joint: kp in 1/s^2, ki in 1/s^3, kd in 1/s (Eqs. 32-33)."""

    kp: Array
    kd: Array
    ki: Array = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in GAIN_NAMES:
            object.__setattr__(self, name, _per_joint(getattr(self, name), name))

    def as_matrix(self) -> Array:
        """Gains as a (3 joints, 3) array with columns kp, ki, kd."""
        return np.stack([self.kp, self.ki, self.kd], axis=-1)


@dataclass(frozen=True)
class GainBounds:
    """The interval [low, high] each gain of each joint stays in under the supervisor."""

    low: Gains
    high: Gains

    def __post_init__(self) -> None:
        lo, hi = self.low.as_matrix(), self.high.as_matrix()
        if np.any(hi < lo):
            j, k = np.argwhere(hi < lo)[0]
            raise ValueError(
                f"gain bound of {GAIN_NAMES[k]} on joint {j + 1}: high {hi[j, k]} < low {lo[j, k]}"
            )


@checked_dataclass(frozen=True, config=PARAMETERS)
class SupervisorScaling:
    """Input scalings of the fuzzy systems: the error (rad) and error rate (rad/s) that map to
    the edge of the normalised universe [-1, 1]; one pair per gain (kp, ki, kd)."""

    e: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (0.02, 0.02, 0.02)
    edot: tuple[PositiveFloat, PositiveFloat, PositiveFloat] = (0.2, 0.2, 0.2)


@dataclass(frozen=True)
class FuzzySupervisor:
    """Fuzzy gain scheduling: 9 fuzzy systems (3 joints x kp, ki, kd) evaluated in one call.

    For joint i and gain k, the Table III system gives u_ik from the normalised (e_i, edot_i);
    the gain is K_ik = low_ik + (high_ik - low_ik) |u_ik| / u_max, with u_max the largest
    output the system can give. Table III's output is signed like e + edot, so its magnitude is
    large when the error is large and growing and small when the error is already decaying on
    its own: the gains rise above their conventional values only while an error builds up, and
    every gain stays inside [low, high].
    """

    bounds: GainBounds
    scaling: SupervisorScaling = field(default_factory=SupervisorScaling)
    system: FuzzySystem = field(default_factory=FuzzySystem)
    engine: FuzzyEngine = field(init=False, repr=False, compare=False)
    _e_scale: Array = field(init=False, repr=False, compare=False)
    _edot_scale: Array = field(init=False, repr=False, compare=False)
    _low: Array = field(init=False, repr=False, compare=False)
    _span: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "engine", engine_for(self.system))
        set_(self, "_e_scale", np.asarray(self.scaling.e, dtype=float))
        set_(self, "_edot_scale", np.asarray(self.scaling.edot, dtype=float))
        set_(self, "_low", self.bounds.low.as_matrix())
        set_(self, "_span", self.bounds.high.as_matrix() - self.bounds.low.as_matrix())

    def levels(self, e: ArrayLike, edot: ArrayLike) -> Array:
        """|u| / u_max in [0, 1] of the 9 systems, shape (3 joints, 3 gains)."""
        e_n = np.asarray(e, dtype=float)[:, None] / self._e_scale
        edot_n = np.asarray(edot, dtype=float)[:, None] / self._edot_scale
        level = np.abs(self.engine.evaluate(e_n, edot_n)) / self.engine.output_limit
        return np.minimum(level, 1.0)

    def gains(self, e: ArrayLike, edot: ArrayLike) -> Array:
        """Scheduled gains, shape (3 joints, 3) with columns kp, ki, kd, for errors e (rad)
        and error rates edot (rad/s) of the three joints."""
        return self._low + self._span * self.levels(e, edot)


@dataclass(frozen=True)
class ControlOutput:
    """One control step of one run: the torque to apply (N.m, within the controller's range)
    and what the run records about it.

    tau_command: the unsaturated command (N.m; default tau); gains: the gains used (3 joints x
    kp, ki, kd; default NaN for a controller without such gains); e, edot: the joint error
    q_d - q (rad) and its rate (rad/s) (default: from the reference and measured state);
    signals: any other named values to record, each a float or a fixed-shape array per step.
    """

    tau: Array
    tau_command: Array | None = None
    gains: Array | None = None
    e: Array | None = None
    edot: Array | None = None
    signals: Mapping[str, float | Array] = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    """What the closed loop needs from a controller of one run (the plug-in interface).

    The loop calls reset() once before the run, then at every control instant t_k
    ``controller(q, qdot, ref, dt)`` with the MEASURED actuated joint angles q (rad) and rates
    qdot (rad/s), each of shape (3,), the reference at t_k (``ref.q``, ``ref.qdot``,
    ``ref.qddot``: rad, rad/s, rad/s^2, shape (3,)) and the control period dt (s). It returns a
    ControlOutput (or just the torque, shape (3,), N.m), held on the plant for one period; the
    loop checks it (delta_sim.control.output) and stops the run, saying why, if it is not.
    kind names the controller in recordings when the run has no name of its own. The plant
    saturates the torque to its actuator range; divergence, recording and metrics are the
    loop's. ComputedTorque implements this protocol and is evaluated for all the runs of a
    batch in one vectorised call; any other Controller is called once per run and step. A
    controller that also has ``hold_corrections(ref, ref_mid)`` (as ComputedTorque's) gets,
    when the run's hold_compensation is on, its row at t_k as ``hold_correction=`` (N.m).
    delta_sim.run(scenario, controllers={name: controller}) runs one under a scenario's
    conditions; examples/pd_gravity.py is a complete one.

    Examples
    --------
    >>> import numpy as np, delta_sim
    >>> from delta_sim.model import dynamics
    >>> class SpringAndGravity:  # tau = K_P e - K_D qdot + G-hat(q)
    ...     kind = "spring_gravity"
    ...     def __init__(self, model):
    ...         self.model = model
    ...     def reset(self):
    ...         pass
    ...     def __call__(self, q, qdot, ref, dt):
    ...         tau = 40.0 * (ref.q - q) - 3.0 * qdot + dynamics.gravity(q, self.model)
    ...         return delta_sim.ControlOutput(tau=tau, signals={"spring": 40.0 * (ref.q - q)})
    >>> scenario = delta_sim.load_scenario("scenarios/nominal.yaml").replace(duration=0.1)
    >>> mine = SpringAndGravity(scenario.model_params())
    >>> isinstance(mine, delta_sim.Controller)
    True
    >>> results = delta_sim.run(scenario, {"mine": mine}, scenario_controllers=False)
    >>> [(m.controller, m.status) for m in results.metrics]
    [('mine', 'complete')]
    >>> results["mine"].signals["spring"].shape
    (101, 3)
    """

    @property
    def kind(self) -> str: ...

    def reset(self) -> None: ...

    def __call__(
        self, q: Array, qdot: Array, ref: JointMotion, dt: float
    ) -> ControlOutput | Array: ...


class ComputedTorque:
    """Computed-torque controller (Eq. 28) with PD or PID feedback, optionally supervised.

    model: the controller's own robot parameters (M-hat, H-hat). integral: PID if True.
    torque_limit: actuator range (N.m). supervisor: fuzzy gain scheduling, or None for
    constant gains. anti_windup: conditional integration (off only to study windup). The
    integrator state is the only state; reset() clears it. The control law itself lives in
    ComputedTorqueBatch (one implementation for a single run and for a batch); calling this
    object runs a batch of one.
    """

    def __init__(
        self,
        model: RobotParams,
        gains: Gains,
        integral: bool,
        torque_limit: float,
        supervisor: FuzzySupervisor | None = None,
        anti_windup: bool = True,
    ) -> None:
        if not torque_limit > 0:
            raise ValueError(f"torque_limit must be positive (N.m), got {torque_limit!r}")
        self.model = model
        self.base_gains = gains
        self.integral = integral
        self.torque_limit = float(torque_limit)
        self.supervisor = supervisor
        self.anti_windup = anti_windup
        self.fast_model = FastModel(model)
        self._single: ComputedTorqueBatch | None = None

    @property
    def kind(self) -> ControllerKind:
        base = "pid" if self.integral else "pd"
        return f"fuzzy_{base}" if self.supervisor else base  # type: ignore[return-value]

    @property
    def integral_state(self) -> Array:
        """int_0^t e dt per joint (rad s)."""
        return np.zeros(3) if self._single is None else self._single.int_e[0].copy()

    def reset(self) -> None:
        if self._single is not None:
            self._single.reset()

    def hold_corrections(self, ref: JointMotion, ref_mid: JointMotion) -> Array:
        """tau_d(t_k + T/2) - tau_d(t_k) (N.m) for references sampled at the control instants
        and half a period later, shape (n, 3); from the controller's own model."""
        now = dynamics.inverse_dynamics(ref.q, ref.qdot, ref.qddot, self.model)
        mid = dynamics.inverse_dynamics(ref_mid.q, ref_mid.qdot, ref_mid.qddot, self.model)
        return mid - now

    def __call__(
        self,
        q: ArrayLike,
        qdot: ArrayLike,
        ref: JointMotion,
        dt: float,
        hold_correction: ArrayLike | None = None,
    ) -> ControlOutput:
        """Torque for the measured state (q rad, qdot rad/s) and the reference at this instant;
        dt (s) is the control period, used to integrate the error; hold_correction (N.m) is
        this instant's row of hold_corrections, or None for none. Raises like the model
        (kinematics.UnreachableError, numpy.linalg.LinAlgError) at a state it cannot assemble."""
        if self._single is None:
            self._single = ComputedTorqueBatch([self])
        rows = np.zeros(1, dtype=np.intp)
        hold = None if hold_correction is None else np.asarray(hold_correction, float)[None]
        step = self._single.step(
            rows,
            np.asarray(q, dtype=float)[None],
            np.asarray(qdot, dtype=float)[None],
            np.asarray(ref.q, dtype=float)[None],
            np.asarray(ref.qdot, dtype=float)[None],
            np.asarray(ref.qddot, dtype=float)[None],
            np.array([dt]),
            hold,
        )
        if step.failures:
            raise step.failures[0]
        return ControlOutput(
            tau=step.tau[0],
            tau_command=step.command[0],
            gains=step.gains[0],
            e=step.e[0],
            edot=step.edot[0],
        )


@dataclass(frozen=True)
class BatchStep:
    """One control step of the rows of a ComputedTorqueBatch: torque (N.m, saturated), command
    (unsaturated), gains (rows, 3 joints, kp ki kd), error and rate (rad, rad/s), and the
    model's failure per row position (an exception) where it could not assemble the state."""

    tau: Array
    command: Array
    gains: Array
    e: Array
    edot: Array
    failures: dict[int, Exception]


class ComputedTorqueBatch:
    """The computed-torque law (Eqs. 28, 32, 33) of N controllers, evaluated for all at once.

    Each controller keeps its own model, gains, bounds, torque range and integrator; the
    fuzzy supervisors of all rows with the same FuzzySystem are evaluated in one engine call
    on (rows, 3 joints, 3 gains) inputs, and the models through fastmodel.evaluate_many. The
    per-row arithmetic does not depend on which other rows share the batch.
    """

    def __init__(self, controllers: Sequence[ComputedTorque]) -> None:
        n = len(controllers)
        self.controllers = tuple(controllers)
        self.models = tuple(c.fast_model for c in controllers)
        self.base = np.array([c.base_gains.as_matrix() for c in controllers]).reshape(n, 3, 3)
        self.limit = np.array([c.torque_limit for c in controllers])[:, None]
        self.integral = np.array([c.integral for c in controllers])
        self.anti_windup = np.array([c.anti_windup for c in controllers])[:, None]
        self.int_e = np.zeros((n, 3))
        self.saturated = np.zeros((n, 3))
        self._state: tuple[Array, ...] | None = None
        self._tables: tuple[tuple[Array, ...], float] = ((), 1.0)
        groups: dict[FuzzySystem, tuple[FuzzyEngine, list[int]]] = {}
        for i, c in enumerate(controllers):
            if c.supervisor is not None:
                groups.setdefault(c.supervisor.system, (c.supervisor.engine, []))[1].append(i)
        self.fuzzy = np.zeros(n, dtype=bool)
        self.fuzzy[[i for _, rows in groups.values() for i in rows]] = True
        self._groups = [(engine, np.array(rows, dtype=np.intp)) for engine, rows in groups.values()]
        sup = [c.supervisor for c in controllers]
        one, zero = np.ones(3), np.zeros((3, 3))
        self.e_scale = np.array([one if s is None else s._e_scale for s in sup]).reshape(n, 3)
        self.edot_scale = np.array([one if s is None else s._edot_scale for s in sup]).reshape(n, 3)
        self.low = np.array(
            [
                c.base_gains.as_matrix() if s is None else s._low
                for c, s in zip(controllers, sup, strict=True)
            ]
        ).reshape(n, 3, 3)
        self.span = np.array([zero if s is None else s._span for s in sup]).reshape(n, 3, 3)

    def reset(self) -> None:
        self.int_e[:] = 0.0
        self.saturated[:] = 0.0

    def gains(self, rows: IndexArray, e: Array, edot: Array) -> Array:
        """Gains (len(rows), 3 joints, kp ki kd) of the given rows for their errors (rad) and
        rates (rad/s), each (len(rows), 3): constant, or scheduled by the supervisor."""
        gains = self.base[rows]
        if not self._groups:
            return gains
        position = np.full(len(self.controllers), -1, dtype=np.intp)
        position[rows] = np.arange(len(rows))
        for engine, members in self._groups:
            at = position[members]
            at = at[at >= 0]
            if not len(at):
                continue
            idx = rows[at]
            e_n = e[at, :, None] / self.e_scale[idx, None, :]
            edot_n = edot[at, :, None] / self.edot_scale[idx, None, :]
            if kernels.ENABLED:
                u = engine.evaluate(e_n, edot_n)
            else:
                # One (3, 3) call per run: numpy's matrix products inside the engine may round
                # differently for other batch sizes, and a run must not see its batch.
                u = np.stack([engine.evaluate(a, b) for a, b in zip(e_n, edot_n, strict=True)])
            level = np.minimum(np.abs(u) / engine.output_limit, 1.0)
            gains[at] = self.low[idx] + self.span[idx] * level
        return gains

    def step(
        self,
        rows: IndexArray,
        q: Array,
        qdot: Array,
        q_d: Array,
        qdot_d: Array,
        qddot_d: Array,
        dt: Array,
        hold: Array | None,
    ) -> BatchStep:
        """Torques of the controllers at rows (indices, increasing) for their measured states
        and references, each (len(rows), 3); dt (len(rows),) the control periods (s); hold the
        rows' hold corrections (N.m) or None. Updates the rows' integrators."""
        if self.compiled:
            return self._compiled_step(rows, q, qdot, q_d, qdot_d, qddot_d, dt, hold)
        e = q_d - q
        edot = qdot_d - qdot
        gains = self.gains(rows, e, edot)
        kp, ki, kd = gains[:, :, 0], gains[:, :, 1], gains[:, :, 2]
        u = qddot_d + kd * edot + kp * e
        integral = self.integral[rows]
        if integral.any():
            at = rows[integral]
            e_i = e[integral]
            # Conditional integration: skip joints whose last command was saturated in the
            # direction this error would push.
            winding = (self.saturated[at] * e_i > 0) & self.anti_windup[at]
            self.int_e[at] += np.where(winding, 0.0, e_i) * dt[integral, None]
            u[integral] = u[integral] + ki[integral] * self.int_e[at]
        M, H, failures = evaluate_many([self.models[i] for i in rows], q, qdot)
        command = (
            M[:, :, 0] * u[:, 0, None] + M[:, :, 1] * u[:, 1, None] + M[:, :, 2] * u[:, 2, None]
        )
        command += H
        if hold is not None:
            command = command + hold
        limit = self.limit[rows]
        tau = np.clip(command, -limit, limit)
        self.saturated[rows] = np.sign(command) * (np.abs(command) > limit)
        return BatchStep(tau, command, gains, e, edot, failures)

    def compiled_state(self) -> tuple[tuple[Array, ...], tuple[tuple[Array, ...], float]]:
        """The per-row arrays and fuzzy tables the compiled kernels take (views of this
        batch's state: the kernels update int_e and saturated in place)."""
        if self._state is None:
            self._state = (
                np.array([m._k for m in self.models], dtype=float).reshape(-1, 14),
                self.base, self.low, self.span, self.e_scale, self.edot_scale, self.fuzzy,
                self.integral, self.anti_windup[:, 0].copy(), self.limit[:, 0].copy(),
                self.int_e, self.saturated,
            )  # fmt: skip
            engine = self._groups[0][0] if self._groups else engine_for(FuzzySystem())
            self._tables = (engine.kernel_tables, engine.output_limit)
        return self._state, self._tables

    @property
    def compiled(self) -> bool:
        """Whether step() runs as one compiled call (kernels on, at most one FuzzySystem)."""
        return kernels.ENABLED and len(self._groups) <= 1

    def _compiled_step(
        self,
        rows: IndexArray,
        q: Array,
        qdot: Array,
        q_d: Array,
        qdot_d: Array,
        qddot_d: Array,
        dt: Array,
        hold: Array | None,
    ) -> BatchStep:
        """step() in one compiled call (delta_sim.compiled.kernels.computed_torque), same
        arithmetic; degenerate model states finish through the single-state model, as in step()."""
        state, tables = self.compiled_state()
        rows = np.ascontiguousarray(rows, dtype=np.intp)
        step_dt = float(dt[0]) if len(dt) else 0.0
        zero_hold = np.zeros((len(rows), 3)) if hold is None else hold
        tau, command, gains, u, ok = kernels.computed_torque(
            rows, q, qdot, q_d, qdot_d, qddot_d, zero_hold, step_dt, state, *tables
        )
        failures: dict[int, Exception] = {}
        for r in np.flatnonzero(~ok).tolist():
            M, H, failed = evaluate_many([self.models[rows[r]]], q[r : r + 1], qdot[r : r + 1])
            if failed:
                failures[r] = failed[0]
                tau[r] = command[r] = np.nan
                continue
            c = M[0, :, 0] * u[r, 0] + M[0, :, 1] * u[r, 1] + M[0, :, 2] * u[r, 2] + H[0]
            if hold is not None:
                c = c + hold[r]
            limit = self.limit[rows[r]]
            command[r], tau[r] = c, np.clip(c, -limit, limit)
            self.saturated[rows[r]] = np.sign(c) * (np.abs(c) > limit)
        return BatchStep(tau, command, gains, q_d - q, qdot_d - qdot, failures)
