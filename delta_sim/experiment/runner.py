"""One scenario as an experiment: every controller run on its plant, metrics, the two output files.

Compute and write are separate steps: run(scenario) -> ScenarioResults (the runs of every controller
stepped together by closed_loop.simulate_batch, and their metrics; no file touched), then
write_results(results, out_dir) -> the recording and the metrics file. run_scenario is the two in a
row, as the CLI uses it. Both output files are staged beside their final names, fsynced and
verified, and only then renamed into place together (delta_sim.runtime.atomic), so an earlier result
is only ever replaced by a complete new one; a write failure raises OutputError naming the file and
the cause.
"""

from __future__ import annotations

import json
import os
import platform
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import mujoco
from tqdm import tqdm

from delta_sim.control.computed_torque import Controller
from delta_sim.experiment.scenario import Scenario, load_scenario
from delta_sim.plant.plant import Plant
from delta_sim.runtime.atomic import OutputError, commit, stage_bytes, write_bytes_atomic
from delta_sim.sim.closed_loop import simulate_batch
from delta_sim.sim.metrics import RunMetrics, metrics_of
from delta_sim.sim.result import RunResult

__all__ = [
    "OutputError",
    "ScenarioOutcome",
    "ScenarioResults",
    "package_versions",
    "run",
    "run_scenario",
    "write_results",
]


@dataclass
class ScenarioOutcome:
    """What one `run` produced."""

    scenario: Scenario
    results: list[RunResult]
    metrics: list[RunMetrics]
    rrd_path: Path
    metrics_path: Path

    @property
    def complete(self) -> bool:
        return all(m.complete for m in self.metrics)


def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in ("delta_sim", "mujoco", "numpy", "numba", "rerun-sdk", "pydantic"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def _writable_dir(out_dir: Path) -> None:
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create output folder {out_dir}: {exc.strerror or exc}") from None
    if not out_dir.is_dir() or not os.access(out_dir, os.W_OK):
        raise OutputError(f"output folder {out_dir} is not a writable folder")


def metrics_json(document: dict[str, Any]) -> bytes:
    """The .metrics.json content: indented JSON, UTF-8, one trailing newline."""
    return (json.dumps(document, indent=2) + "\n").encode("utf-8")


def write_json_atomic(path: Path, data: dict[str, Any]) -> Path:
    """Write JSON to path through delta_sim.runtime.atomic (staged, verified, renamed)."""
    return write_bytes_atomic(path, metrics_json(data))


def metrics_document(
    scenario: Scenario | dict[str, Any], source: str, metrics: Sequence[RunMetrics]
) -> dict[str, Any]:
    """The metrics file's contents; scenario: a Scenario or its resolved() data."""
    return {
        "scenario_file": source,
        "scenario": scenario.resolved() if isinstance(scenario, Scenario) else scenario,
        "versions": package_versions(),
        "complete": all(m.complete for m in metrics),
        "runs": [m.to_dict() for m in metrics],
    }


@dataclass
class ScenarioResults:
    """What running a scenario computed, in memory: one RunResult and its RunMetrics per run
    (scenario order, then the user's controllers), and the plant's MuJoCo model (for the
    recording's 3D geometry). Nothing is written until write_results.

    controllers and scenario_controllers are what run() was given: they say which runs these
    are (resolved()); source is the scenario file, when run() was given one.
    """

    scenario: Scenario
    results: list[RunResult]
    metrics: list[RunMetrics]
    model: mujoco.MjModel
    controllers: Mapping[str, Controller] = field(default_factory=dict)
    scenario_controllers: bool = True
    source: str = "<scenario>"

    @property
    def complete(self) -> bool:
        return all(m.complete for m in self.metrics)

    def __getitem__(self, name: str) -> RunResult:
        """The run called name."""
        for result in self.results:
            if result.controller == name:
                return result
        names = ", ".join(r.controller for r in self.results)
        raise KeyError(f"no run named {name!r} in scenario {self.scenario.name!r} ({names})")

    def resolved(self) -> dict[str, Any]:
        """The scenario as run, every default filled in; its ``controllers`` lists these runs
        (Scenario.resolved)."""
        return self.scenario.resolved(self.controllers, self.scenario_controllers)


def run(
    scenario: Scenario | str | Path,
    controllers: Mapping[str, Controller] | None = None,
    *,
    scenario_controllers: bool = True,
    nthread: int | None = None,
    show_progress: bool | None = False,
) -> ScenarioResults:
    """Run a scenario without writing anything.

    Every run is stepped together with the others (closed_loop.simulate_batch). Divergence
    never raises: the run is kept up to where it stopped, marked incomplete.

    Parameters
    ----------
    scenario : Scenario or path
        A Scenario (load_scenario, parse_scenario) or the path of a scenario file.
    controllers : mapping of run name to Controller, optional
        The user's own controllers (delta_sim.Controller), each run after the scenario's
        entries on the same plant and reference under the same conditions: initial state,
        timing, every disturbance, sensor noise, faults, torque limit and divergence limits.
        Each is reset() before its run; one object given twice gets a copy per run.
    scenario_controllers : bool, default True
        Run the scenario's own controller entries too; False runs only `controllers`.
    nthread : int, optional
        Physics threads (None: one per core, at most one per run); the results do not
        depend on it.
    show_progress : bool or None, default False
        A progress bar on stderr; None: on a terminal only, for runs longer than a moment.

    Returns
    -------
    ScenarioResults
        ``.results`` (one RunResult per run, its signals), ``.metrics`` (RunMetrics), and
        ``results[name]`` for the run called name.

    Raises
    ------
    ScenarioError
        For a scenario file that cannot be loaded.
    ValueError, TypeError
        For a bad or repeated run name, an object that is not a Controller.

    Examples
    --------
    >>> import delta_sim
    >>> scenario = delta_sim.load_scenario("scenarios/disturbance.yaml")
    >>> results = delta_sim.run(scenario.replace(duration=0.05))
    >>> [m.controller for m in results.metrics]
    ['pd', 'pid', 'fuzzy_pd', 'fuzzy_pid']
    >>> results["pd"].q.shape  # one row per control instant (1 kHz) from t = 0 to 0.05 s
    (51, 3)
    >>> results.complete
    True
    """
    source = "<scenario>"
    if not isinstance(scenario, Scenario):
        source = str(scenario)
        scenario = load_scenario(scenario)
    user = dict(controllers or {})
    jobs = scenario.jobs(user, scenario_controllers)
    total = sum(round(j.config.duration / j.config.control_period) + 1 for j in jobs)
    disable = None if show_progress is None else not show_progress
    with tqdm(
        total=total,
        desc=scenario.name,
        unit="step",
        unit_scale=True,
        delay=1.0,
        disable=disable,
        file=sys.stderr,
        leave=False,
    ) as bar:

        def advance(done: int) -> None:
            bar.update(done - bar.n)

        results = simulate_batch(jobs, nthread=nthread, progress=advance)
    cycle = scenario.cycle_spec()
    metrics = [metrics_of(r, cycle) for r in results]
    model = Plant(scenario.plant_spec()).model
    return ScenarioResults(scenario, results, metrics, model, user, scenario_controllers, source)


def write_results(
    results: ScenarioResults, out_dir: str | Path, source: str | None = None
) -> tuple[Path, Path]:
    """Write the recording and the metrics file of computed results.

    Parameters
    ----------
    results : ScenarioResults
        What run() returned.
    out_dir : path
        The folder (created if missing) that receives ``<scenario name>.rrd`` (every run's
        signals, the scenario and the metrics; read it back with read_recording) and
        ``<scenario name>.metrics.json`` (the scenario as run, package versions, per run
        the RunMetrics). Both are staged beside their final names, fsynced and verified,
        then renamed into place together, so earlier files are only ever replaced by a
        complete new pair (delta_sim.runtime.atomic).
    source : str, optional
        Where the scenario came from, recorded in the metrics file (default: the file
        run() loaded, else "<scenario>").

    Returns
    -------
    (Path, Path)
        The recording and the metrics file.

    Raises
    ------
    OutputError
        When the folder or a file cannot be written (the message names the file and the
        cause; earlier files are left byte-identical).

    Examples
    --------
    >>> import tempfile, delta_sim
    >>> scenario = delta_sim.load_scenario("scenarios/nominal.yaml")
    >>> results = delta_sim.run(scenario.replace(duration=0.05))
    >>> rrd, metrics = delta_sim.write_results(results, tempfile.mkdtemp())
    >>> rrd.name, metrics.name
    ('nominal.rrd', 'nominal.metrics.json')
    >>> sorted(delta_sim.read_recording(rrd).runs)
    ['fuzzy_pd', 'fuzzy_pid', 'pd', 'pid']
    """
    from delta_sim.recording.writer import stage_recording

    out_dir = Path(out_dir)
    _writable_dir(out_dir)
    scenario = results.scenario
    source = results.source if source is None else source
    document = metrics_document(results.resolved(), source, results.metrics)
    rrd_path = out_dir / f"{scenario.name}.rrd"
    metrics_path = out_dir / f"{scenario.name}.metrics.json"
    # Both files are staged and verified before either replaces an earlier one.
    try:
        staged = [
            stage_recording(
                rrd_path,
                scenario.name,
                document["scenario"],
                document,
                results.results,
                results.model,
            )
        ]
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(f"cannot write {rrd_path}: {exc.strerror or exc}") from None
    try:
        staged.append(stage_bytes(metrics_path, metrics_json(document)))
        commit(staged)
    except BaseException:
        for f in staged:
            f.discard()
        raise
    return rrd_path, metrics_path


def run_scenario(
    scenario: Scenario,
    out_dir: Path,
    source: str = "<scenario>",
    show_progress: bool | None = None,
    nthread: int | None = None,
) -> ScenarioOutcome:
    """Run every controller of the scenario and write <name>.rrd and <name>.metrics.json:
    run() then write_results(). The output folder is checked before the runs start.

    show_progress None: a progress bar on a terminal only, and only for runs longer than a
    moment. nthread: physics threads, as for run(). Divergence never raises: the run is
    kept, marked incomplete.
    """
    _writable_dir(out_dir)
    results = run(scenario, show_progress=show_progress, nthread=nthread)
    rrd_path, metrics_path = write_results(results, out_dir, source)
    return ScenarioOutcome(scenario, results.results, results.metrics, rrd_path, metrics_path)
