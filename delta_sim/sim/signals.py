"""The signals one run records: what the closed loop produces and a recording gives back.

One definition for both ends (result.RunResult adds the poses and the valid-sample count;
recording.RunSignals adds the run's status as read from the file), so a signal added here is
in both.
"""

from __future__ import annotations

from dataclasses import dataclass

from delta_sim._types import Array

__all__ = ["Signals"]


@dataclass
class Signals:
    """Signals of one run at the control instants t (s), shape (n,).

    q, qdot, qddot: actual actuated joint motion (rad, rad/s, rad/s^2); q_d, qdot_d, qddot_d:
    the reference; tau: applied torque, tau_command: unsaturated command (N.m), each (n, 3);
    gains: (n, 3 joints, kp ki kd); disturbance: (n, 9) joint torque (N.m), platform force (N),
    platform torque (N.m); p, p_d: platform actual and desired (m), (n, 3); loop_closure (m),
    (n,).
    """

    controller: str
    t: Array
    q: Array
    qdot: Array
    qddot: Array
    q_d: Array
    qdot_d: Array
    qddot_d: Array
    tau: Array
    tau_command: Array
    gains: Array
    disturbance: Array
    p: Array
    p_d: Array
    loop_closure: Array
