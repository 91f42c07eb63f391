"""The closed loop: one or many runs of plant + controller stepped together (`closed_loop`, the
entry points), what a run is (`config`: its timing, conditions and faults, and the job that
names its plant, controller and reference), its result (`result`, `signals`), the initial
state it starts from (`initial`), the joint sensors' state and arithmetic (`measurement`),
the size limits that bound their memory and time (`limits`)
and the metrics of a finished run (`metrics`, Eq. 36's IAE and the rest; `cycle_metrics`, a
pick-and-place run's cycle time, accuracy at pick and place, settling and energy).

The runs of one timing and MuJoCo layout are stepped as one mujoco.batch.Batch by a group,
built in layers, one module each: `group_state` (the set-up: batch, references, controllers,
buffers), `plant_step` (the plant's side of a control period: faults, disturbances, physics
substeps), `control_step` (one control step, numpy or compiled, and its divergence check) and
`group` (the loop and the results).

May import: mujoco, numpy, `delta_sim._types`, `delta_sim.compiled`, `delta_sim.model`,
`delta_sim.plant` and `delta_sim.control`.
"""

__all__ = [
    "closed_loop",
    "config",
    "control_step",
    "cycle_metrics",
    "group",
    "group_state",
    "initial",
    "limits",
    "measurement",
    "metrics",
    "plant_step",
    "result",
    "signals",
]
