"""Many runs of one scenario. In the order a study flows:

- `schema`: the study file's sections (distributions, `random`, `tune`, suites);
- `paths`: field paths into a scenario document (`controllers[pd].gains.kp`);
- `groups`: which controllers one Optuna study tunes together;
- `spec`: a loaded study: its base scenario, checks and variants;
- `tasks`: variants grouped into tasks, run, and journalled as rows;
- `journal`: the journals (rows, Optuna's, a suite's cache) as a kill leaves them, repaired;
- `executors`: where tasks run (serial, process pool, Dask);
- `objectives` and `tuning`: gain tuning with Optuna on named objectives;
- `runner` and `suite`: running and resuming a study or a suite of studies;
- `report`: the summary and the Parquet table;
- `reading_fit`: the fit of Table IV's readings (the fit_table4 suite);
- `cycle_time`: the fastest pick-and-place cycle per controller, checked (the cycle_time suite);
- `figures`: a study's figures, drawn from its output files.

May import: `delta_sim._types`, `delta_sim.model`, `delta_sim.sim`, `delta_sim.experiment`,
`delta_sim.runtime`, `delta_sim.paper` (the Table IV reference an objective matches) and
`delta_sim.recording` (the figures' style and colours, and how figures are written).
"""

__all__ = [
    "cycle_time", "executors", "figures", "groups", "journal", "objectives", "paths",
    "reading_fit", "report", "runner", "schema", "spec", "suite", "tasks", "tuning",
]  # fmt: skip
