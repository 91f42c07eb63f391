"""Runs a scenario: every controller on a fresh plant state, metrics, and the two output files.

scenario -> plant + model + controller -> simulation.simulate -> metrics + recording. Output
files are written beside their final name and renamed into place, so an earlier result is only
replaced by a complete new one.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from tqdm import tqdm

from delta_sim.metrics import RunMetrics, metrics_of
from delta_sim.plant import Plant
from delta_sim.scenario import Scenario
from delta_sim.simulation import RunResult, simulate

__all__ = ["OutputError", "ScenarioOutcome", "package_versions", "run_scenario"]


class OutputError(OSError):
    """The output folder or files cannot be written."""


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
    for name in ("delta_sim", "mujoco", "numpy", "scikit-fuzzy", "rerun-sdk", "pydantic"):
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


def write_json_atomic(path: Path, data: dict[str, Any]) -> Path:
    """Write JSON beside path, then rename it into place."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=2)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def metrics_document(
    scenario: Scenario, source: str, metrics: Sequence[RunMetrics]
) -> dict[str, Any]:
    return {
        "scenario_file": source,
        "scenario": scenario.resolved(),
        "versions": package_versions(),
        "complete": all(m.complete for m in metrics),
        "runs": [m.to_dict() for m in metrics],
    }


def run_scenario(
    scenario: Scenario,
    out_dir: Path,
    source: str = "<scenario>",
    show_progress: bool | None = None,
) -> ScenarioOutcome:
    """Run every controller of the scenario and write <name>.rrd and <name>.metrics.json.

    show_progress None: a progress bar on a terminal only, and only for runs longer than a
    moment. Divergence never raises: the run is kept, marked incomplete.
    """
    from delta_sim.recording import write_recording

    _writable_dir(out_dir)
    plant = Plant(scenario.plant_spec())
    reference = scenario.reference()
    steps = round(scenario.duration * scenario.control_rate) + 1
    results: list[RunResult] = []
    disable = None if show_progress is None else not show_progress
    with tqdm(
        total=steps * len(scenario.controllers),
        desc=scenario.name,
        unit="step",
        unit_scale=True,
        delay=1.0,
        disable=disable,
        file=sys.stderr,
        leave=False,
    ) as bar:
        for spec in scenario.controllers:
            bar.set_postfix_str(spec.name)
            done = [0]

            def advance(k: int, done: list[int] = done) -> None:
                bar.update(k - done[0])
                done[0] = k

            result = simulate(
                plant,
                scenario.controller(spec),
                reference,
                scenario.run_config(spec),
                name=spec.name,
                progress=advance,
            )
            bar.update(steps - done[0])
            results.append(result)
    metrics = [metrics_of(r) for r in results]
    document = metrics_document(scenario, source, metrics)
    rrd_path = out_dir / f"{scenario.name}.rrd"
    metrics_path = out_dir / f"{scenario.name}.metrics.json"
    try:
        write_recording(
            rrd_path, scenario.name, document["scenario"], document, results, plant.model
        )
        write_json_atomic(metrics_path, document)
    except OSError as exc:
        raise OutputError(f"cannot write results to {out_dir}: {exc}") from None
    return ScenarioOutcome(scenario, results, metrics, rrd_path, metrics_path)
