"""Cycle metrics against synthetic signals with known answers: perfect tracking, a constant
offset, an exponential settle (closed-form settling time), energy of known power, commands at
the torque limit on counted samples, a run cut short."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_sim.model.pick_place import MotionLimits, PickPlace
from delta_sim.sim.cycle_metrics import CycleSpec, cycle_metrics, settling_time
from delta_sim.sim.metrics import compute_metrics, metrics_of

DT = 1e-3
CYCLE = PickPlace(
    centre=(0.0, 0.0, -0.27), span=0.3, limits=MotionLimits(2.0, 20.0, 400.0), blend=0.01,
    dwell=0.06, cycles=2, t_start=0.1,
)  # fmt: skip
SPEC = CycleSpec(CYCLE.schedule, tolerance=2e-4, torque_limit=10.0)


def _signals(end: float | None = None) -> dict[str, np.ndarray]:
    t = np.arange(0.0, (CYCLE.end if end is None else end) + 0.02, DT)
    p_d = CYCLE(t).p
    zeros = np.zeros((len(t), 3))
    return {"t": t, "p": p_d.copy(), "p_d": p_d, "tau": zeros, "tau_command": zeros,
            "qdot": zeros}  # fmt: skip


def test_perfect_tracking() -> None:
    m = cycle_metrics(SPEC, **_signals())
    assert m.cycle_time_s == pytest.approx(CYCLE.schedule.cycle_time)
    assert m.picks_per_minute == pytest.approx(60.0 / CYCLE.schedule.cycle_time)
    assert m.cycles_completed == 2
    assert m.path_error_max_m == m.path_error_rms_m == 0.0
    assert m.pick_error_m == pytest.approx(0.0, abs=1e-12)
    assert m.place_error_m == pytest.approx(0.0, abs=1e-12)
    assert m.settled and m.settling_time_s is not None and m.settling_time_s < DT
    assert m.torque_limit_time_s == 0.0 and m.energy_per_cycle_j == 0.0


def test_a_constant_offset_is_the_path_error_and_never_settles() -> None:
    s = _signals()
    s["p"] = s["p"] + [0.0, 1e-3, 0.0]
    m = cycle_metrics(SPEC, **s)
    assert m.path_error_max_m == pytest.approx(1e-3, rel=1e-9)
    assert m.path_error_rms_m == pytest.approx(1e-3, rel=1e-9)
    assert m.pick_error_m == pytest.approx(1e-3, rel=1e-6)
    assert m.place_error_m == pytest.approx(1e-3, rel=1e-6)
    assert not m.settled and m.settling_time_s is None
    # within a 2 mm tolerance it is settled on arrival
    loose = cycle_metrics(CycleSpec(CYCLE.schedule, 2e-3, 10.0), **s)
    assert loose.settled and loose.settling_time_s == pytest.approx(0.0, abs=DT)


def test_exponential_settle_takes_tau_ln_e0_over_tol() -> None:
    """After each arrival the platform is e0 exp(-(t - t_a)/tau) off along y: it is within
    tol from tau ln(e0 / tol) on (to one sample)."""
    s = _signals()
    e0, tau = 2e-3, 0.01
    sched = CYCLE.schedule
    offset = np.zeros(len(s["t"]))
    for arrive, leave in zip(sched.arrivals, sched.departures, strict=True):
        inside = (s["t"] >= arrive) & (s["t"] <= leave + 1e-9)
        offset[inside] = e0 * np.exp(-(s["t"][inside] - arrive) / tau)
    s["p"] = s["p"] + offset[:, None] * [0.0, 1.0, 0.0]
    m = cycle_metrics(SPEC, **s)
    assert m.settled
    assert m.settling_time_s == pytest.approx(tau * math.log(e0 / 2e-4), abs=DT)
    assert m.pick_error_m == pytest.approx(e0, rel=0.1)


def test_settling_time_edge_cases() -> None:
    t = np.arange(0.0, 1.0, 0.1)
    e = np.array([3, 3, 1, 0, 0, 3, 0, 0, 0, 0], float)
    assert settling_time(t, e, 0.0, 0.9, 0.5) == pytest.approx(0.6)  # the last excursion counts
    assert settling_time(t, e, 0.0, 0.5, 0.5) is None  # left while above tol
    assert settling_time(t, e, 0.25, 0.45, 0.5) == pytest.approx(0.05)  # first sample is in
    assert settling_time(t, e, 2.0, 3.0, 0.5) is None  # no sample in the window


def test_energy_is_the_integral_of_unrecuperated_power() -> None:
    """tau = (2, -2, 0) N.m, qdot = (sin w t, sin w t, 5) rad/s: power sum |tau qdot| =
    4 |sin w t|; over the completed cycles [t0, t0 + 2 T] its integral is known in closed
    form; per cycle half of it."""
    s = _signals()
    w = 2 * math.pi * 3.0
    t = s["t"]
    s["tau"] = np.tile([2.0, -2.0, 0.0], (len(t), 1))
    s["qdot"] = np.column_stack([np.sin(w * t), np.sin(w * t), np.full(len(t), 5.0)])
    m = cycle_metrics(SPEC, **s)
    t0 = CYCLE.schedule.motion_start
    t1 = t0 + 2 * CYCLE.schedule.cycle_time

    def primitive(x: float) -> float:  # of 4 |sin w x|
        n, r = divmod(w * x, math.pi)
        return 4 * (2 * n + 1 - math.cos(r)) / w

    expected = (primitive(t1) - primitive(t0)) / 2
    assert m.energy_per_cycle_j == pytest.approx(expected, rel=2e-3)


def test_time_at_the_torque_limit_counts_samples() -> None:
    s = _signals()
    command = np.zeros_like(s["tau"])
    command[100:150, 0] = 12.0  # beyond, 50 samples
    command[300:310, 2] = -10.0  # at, 10 samples
    command[400:420, 1] = 9.99  # below
    s["tau_command"] = command
    m = cycle_metrics(SPEC, **s)
    assert m.torque_limit_time_s == pytest.approx(60 * DT)


def test_a_run_cut_short_counts_only_what_it_completed() -> None:
    sched = CYCLE.schedule
    cut = float(sched.departures[1]) + 0.05  # the first cycle and a bit of the second
    m = cycle_metrics(SPEC, **_signals(end=cut - 0.02))
    assert m.cycles_completed == 1
    assert m.settled  # every arrival it reached settled


def test_run_metrics_carry_the_cycle_metrics_by_name() -> None:
    s = _signals()
    n = len(s["t"])
    base = compute_metrics("pd", s["t"], np.zeros((n, 3)), np.zeros((n, 3)), s["p"], s["p_d"],
                           s["tau"], np.zeros(n), np.zeros((n, 3)))  # fmt: skip
    assert "cycle_time_s" not in base.to_dict()

    class Run:
        controller, status, message = "pd", "complete", ""
        t, p, p_d, tau, tau_command, qdot = (s[k] for k in ("t", "p", "p_d", "tau",
                                                            "tau_command", "qdot"))  # fmt: skip
        q = q_d = disturbance = np.zeros((n, 3))
        loop_closure = np.zeros(n)

    with_cycle = metrics_of(Run(), SPEC).to_dict()
    assert with_cycle["cycles_completed"] == 2 and with_cycle["settled"] is True
    assert {k: v for k, v in with_cycle.items() if k in base.to_dict()} == base.to_dict()
