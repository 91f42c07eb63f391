"""Figures of merit of one run, from its recorded signals (Table IV and more).

Every metric is a pure function of arrays that the recording stores, so `inspect` recomputes
exactly what `run` printed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any, Protocol

import numpy as np

from delta_sim._types import Array
from delta_sim.sim.cycle_metrics import CycleMetrics, CycleSpec, cycle_metrics

__all__ = ["RecordedRun", "RunMetrics", "compute_metrics", "iae", "metrics_of"]


def iae(t: Array, e: Array) -> Array:
    """Integral of absolute error (Eq. 36) per column, trapezoidal over t (s): rad s for rad.

    The paper quotes it in rad; we keep its unit label (iae_rad) for comparison.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 2.0, 201)
    >>> iae(t, np.column_stack([np.full_like(t, -0.1), t]))  # 0.1 rad for 2 s; int t dt
    array([0.2, 2. ])
    """
    if len(t) < 2:
        return np.zeros(e.shape[1:])
    return np.trapezoid(np.abs(e), t, axis=0)


@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one controller's run. Errors are e = q_d - q (rad); Cartesian error is
    |p_d - p| (m); peak torque is of the applied (saturated) torque (N.m)."""

    controller: str
    iae_rad: list[float]
    iae_total_rad: float
    max_abs_error_rad: list[float]
    rms_error_rad: list[float]
    cartesian_rms_m: float
    cartesian_max_m: float
    peak_torque_nm: list[float]
    max_loop_closure_m: float
    disturbed: bool
    duration_s: float
    complete: bool
    status: str
    message: str
    cycle: CycleMetrics | None = None

    def to_dict(self) -> dict[str, Any]:
        """Every metric by name; a pick-and-place run's cycle metrics (cycle_time_s, ...)
        beside the others, none for other references."""
        data = asdict(self)
        cycle = data.pop("cycle")
        return {**data, **(cycle or {})}


def compute_metrics(
    controller: str,
    t: Array,
    q: Array,
    q_d: Array,
    p: Array,
    p_d: Array,
    tau: Array,
    loop_closure: Array,
    disturbance: Array,
    status: str = "complete",
    message: str = "",
) -> RunMetrics:
    """Metrics from the signals of one run (all sampled at the control instants t)."""
    e = q_d - q
    per_joint = iae(t, e)
    cart = np.linalg.norm(p_d - p, axis=-1)
    empty = len(t) == 0
    return RunMetrics(
        controller=controller,
        iae_rad=[float(x) for x in per_joint],
        iae_total_rad=float(np.sum(per_joint)),
        max_abs_error_rad=[float(x) for x in (np.zeros(3) if empty else np.max(np.abs(e), 0))],
        rms_error_rad=[float(x) for x in (np.zeros(3) if empty else np.sqrt(np.mean(e**2, 0)))],
        cartesian_rms_m=0.0 if empty else float(np.sqrt(np.mean(cart**2))),
        cartesian_max_m=0.0 if empty else float(np.max(cart)),
        peak_torque_nm=[float(x) for x in (np.zeros(3) if empty else np.max(np.abs(tau), 0))],
        max_loop_closure_m=0.0 if empty else float(np.max(loop_closure)),
        disturbed=bool(np.any(disturbance != 0.0)),
        duration_s=0.0 if empty else float(t[-1] - t[0]),
        complete=status == "complete",
        status=status,
        message=message,
    )


class RecordedRun(Protocol):
    """The signals metrics need: a RunResult in memory or a run read back from a recording.

    Read-only members, so any class holding them matches, status typed as narrowly as it likes
    (RunResult and RunSignals use Literal["complete", "diverged"]).
    """

    @property
    def controller(self) -> str: ...
    @property
    def t(self) -> Array: ...
    @property
    def q(self) -> Array: ...
    @property
    def q_d(self) -> Array: ...
    @property
    def p(self) -> Array: ...
    @property
    def p_d(self) -> Array: ...
    @property
    def tau(self) -> Array: ...
    @property
    def tau_command(self) -> Array: ...
    @property
    def qdot(self) -> Array: ...
    @property
    def loop_closure(self) -> Array: ...
    @property
    def disturbance(self) -> Array: ...
    @property
    def status(self) -> str: ...
    @property
    def message(self) -> str: ...


def metrics_of(run: RecordedRun, cycle: CycleSpec | None = None) -> RunMetrics:
    """Metrics of a run from its signals: the same function for `run` and for `inspect`.

    Parameters
    ----------
    run : RecordedRun
        A RunResult (``delta_sim.run(...)[name]``) or a run read back from a recording
        (``delta_sim.read_recording(path).runs[name]``).
    cycle : CycleSpec, optional
        For a pick-and-place reference (Scenario.cycle_spec()): its schedule, accuracy and
        torque limit; the metrics then include the cycle metrics (delta_sim.sim.cycle_metrics).

    Returns
    -------
    RunMetrics
        IAE per joint and their sum (Eq. 36, rad s), max and RMS joint error (rad),
        Cartesian RMS and max error (m), peak applied torque (N.m), largest loop-closure
        error (m), whether the run was disturbed, its duration and status; with cycle, the
        cycle metrics.

    Examples
    --------
    >>> import delta_sim
    >>> scenario = delta_sim.load_scenario("scenarios/nominal.yaml").replace(duration=0.1)
    >>> results = delta_sim.run(scenario)
    >>> m = delta_sim.metrics_of(results["pd"])
    >>> m == results.metrics[0], len(m.iae_rad), m.disturbed, m.complete
    (True, 3, False, True)
    >>> m.iae_total_rad == sum(m.iae_rad)
    True
    """
    metrics = compute_metrics(
        run.controller, run.t, run.q, run.q_d, run.p, run.p_d, run.tau, run.loop_closure,
        run.disturbance, run.status, run.message,
    )  # fmt: skip
    if cycle is None:
        return metrics
    found = cycle_metrics(cycle, run.t, run.p, run.p_d, run.tau, run.tau_command, run.qdot)
    return replace(metrics, cycle=found)
