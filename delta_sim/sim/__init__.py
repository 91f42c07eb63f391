"""The closed loop: one or many runs of plant + controller stepped together (`closed_loop`, the
entry points; `group`, the runs of one timing on one mujoco.batch.Batch), what a run is
(`config`: its timing, conditions and faults, and the job that names its plant, controller and
reference), its result (`result`, `signals`), the initial state it starts from (`initial`),
the size limits that bound their memory and time (`limits`) and the metrics of a finished run
(`metrics`, Eq. 36's IAE and the rest).

May import: mujoco, numpy, `delta_sim._types`, `delta_sim.compiled`, `delta_sim.model`,
`delta_sim.plant` and `delta_sim.control`.
"""

__all__ = ["closed_loop", "config", "group", "initial", "limits", "metrics", "result", "signals"]
