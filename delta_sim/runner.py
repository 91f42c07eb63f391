"""Runs a scenario: every controller on a fresh plant state, metrics, and the two output files.

scenario -> plant + model + controller -> simulation.simulate -> metrics + recording. Both
output files are staged beside their final names, fsynced and verified, and only then renamed
into place together (delta_sim.atomic), so an earlier result is only ever replaced by a complete
new one; a write failure raises OutputError naming the file and the cause.
"""

from __future__ import annotations

import json
import os
import platform
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from tqdm import tqdm

from delta_sim.atomic import OutputError, commit, stage_bytes, write_bytes_atomic
from delta_sim.metrics import RunMetrics, metrics_of
from delta_sim.plant import Plant
from delta_sim.scenario import Scenario
from delta_sim.simulation import RunResult, simulate

__all__ = ["OutputError", "ScenarioOutcome", "package_versions", "run_scenario"]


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


def metrics_json(document: dict[str, Any]) -> bytes:
    """The .metrics.json content: indented JSON, UTF-8, one trailing newline."""
    return (json.dumps(document, indent=2) + "\n").encode("utf-8")


def write_json_atomic(path: Path, data: dict[str, Any]) -> Path:
    """Write JSON to path through delta_sim.atomic (staged, verified, renamed)."""
    return write_bytes_atomic(path, metrics_json(data))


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
    from delta_sim.recording.writer import stage_recording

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
    # Both files are staged and verified before either replaces an earlier one.
    staged = [
        stage_recording(
            rrd_path, scenario.name, document["scenario"], document, results, plant.model
        )
    ]
    try:
        staged.append(stage_bytes(metrics_path, metrics_json(document)))
        commit(staged)
    except BaseException:
        for f in staged:
            f.discard()
        raise
    return ScenarioOutcome(scenario, results, metrics, rrd_path, metrics_path)
