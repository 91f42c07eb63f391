"""Many runs of one scenario: the study file (`spec`: sweeps, random plants, tuning, suites),
the tasks the runs are grouped into and their journal (`tasks`), where they run (`executors`:
serial, process pool, Dask), gain tuning with Optuna (`tuning`) on named objectives
(`objectives`), running and resuming a study (`runner`, `suite`), its summary and Parquet table
(`report`), and the fit of Table IV's readings (`reading_fit`).

May import: `delta_sim._types`, `delta_sim.model`, `delta_sim.sim`, `delta_sim.experiment`,
`delta_sim.runtime` and `delta_sim.paper` (the Table IV reference an objective matches).
"""

__all__ = [
    "executors", "objectives", "reading_fit", "report", "runner", "spec", "suite", "tasks",
    "tuning",
]  # fmt: skip
