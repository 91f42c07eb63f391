# The shortest pick-and-place cycle per controller at a 0.5 kg payload (studies/cycle_time.yaml).
# One cycle (rise, traverse, descent, 200 ms dwell, and back), run for 3.95 s: long enough for the
# slowest scale searched (0.3) to complete its cycle and dwell at the pick point.
name: cycle_time_payload_05
description: "Shortest cycle that holds, 0.5 kg payload"
scenario: ../../scenarios/pick_place.yaml
set:
  duration: 3.95
  plant.payload: 0.5
  model.payload: 0.5
  trajectory.cycles: 1
  trajectory.dwell: 0.2
runs_per_task: 4
tune:
  mode: each
  trials: 16
  batch: 4
  sampler: tpe
  n_startup_trials: 6
  seed: 23
  objective:
    name: min_cycle_time
  parameters:
    trajectory.scale: {low: 0.3, high: 2.0, log: true}
