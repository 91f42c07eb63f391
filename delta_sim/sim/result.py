"""What a closed-loop run gives back: RunResult, every signal of the run (signals.Signals: t in
s; q, qdot, qddot in rad, rad/s, rad/s^2; torques in N.m; p in m; the loop-closure error in m)
sampled at the control instants t_k = k T, plus the display poses (body positions in m and
quaternions, float32, at the display rate), how many samples are valid and whether the run
completed or diverged (with the message saying when and why).

Its own module so that what reads results (recording, experiment, study) need not import the
loop that produces them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from delta_sim._types import Array
from delta_sim.sim.signals import Signals

__all__ = ["RunResult"]


@dataclass
class RunResult(Signals):
    """Every signal of one run (Signals), sampled at the control instants; the first n are
    valid. Poses: body positions
    (m) and quaternions (w, x, y, z) at pose_t (float32: for display). signals: a user
    controller's own named signals (ControlOutput.signals), (n, ...) each. q_meas, qdot_meas:
    what the controller was told (rad, rad/s; the same instants as q; None where the sensing
    is ideal: the controller read q, qdot plus the run's noise); tau_produced: the torque the
    drives produced at the joints (N.m, None for ideal drives, where it is tau). Arrays that are
    the same for every step or every run (t and the reference of runs that share them,
    constant gains, an absent
    disturbance) may be shared read-only views; copy before writing into them.
    """

    pose_t: Array
    body_pos: NDArray[np.float32]
    body_quat: NDArray[np.float32]
    body_names: tuple[str, ...]
    n: int = 0
    status: Literal["complete", "diverged"] = "complete"
    message: str = ""
    signals: dict[str, Array] = field(default_factory=dict)
    q_meas: Array | None = None
    qdot_meas: Array | None = None
    tau_produced: Array | None = None

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    def truncated(self) -> RunResult:
        """The valid part of every signal."""
        n = self.n
        m = int(np.searchsorted(self.pose_t, self.t[n - 1], side="right")) if n else 0
        fields = {
            name: getattr(self, name)[:n]
            for name in (
                "t", "q", "qdot", "qddot", "q_d", "qdot_d", "qddot_d", "tau", "tau_command",
                "gains", "disturbance", "p", "p_d", "loop_closure",
            )
        }  # fmt: skip
        return RunResult(
            controller=self.controller,
            pose_t=self.pose_t[:m],
            body_pos=self.body_pos[:m],
            body_quat=self.body_quat[:m],
            body_names=self.body_names,
            n=n,
            status=self.status,
            message=self.message,
            signals={k: v[:n] for k, v in self.signals.items()},
            q_meas=None if self.q_meas is None else self.q_meas[:n],
            qdot_meas=None if self.qdot_meas is None else self.qdot_meas[:n],
            tau_produced=None if self.tau_produced is None else self.tau_produced[:n],
            **fields,
        )
