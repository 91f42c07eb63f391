"""Computed torque on the paper's, the identified and the true model, on the same plant: the
IAE sum (Eq. 36) of each, paired per controller.

Each of the scenario's controller entries (its gains, supervisor, integral term and anti-windup)
is run three times through delta_sim.control.base_model.BaseModelComputedTorque (the scenario's
computed-torque law on a base-parameter model), on the scenario's plant and
reference and under its conditions: with the paper's parameters (the scenario's model: Table II,
model.payload, model.mass_scale), with an identification's estimate, and with the plant's true
parameters (delta_sim.identification.truth: the lumped model closest to the MJCF; the rods' own
inertia is what it misses).
"""

from __future__ import annotations

from dataclasses import dataclass

from delta_sim._types import Array
from delta_sim.experiment.runner import run
from delta_sim.experiment.scenario import Scenario
from delta_sim.identification.base import BaseParameters
from delta_sim.identification.truth import true_parameters
from delta_sim.model import regressor

__all__ = ["ModelComparison", "compare_models"]

MODELS = ("paper", "identified", "true")


@dataclass(frozen=True)
class ModelComparison:
    """IAE sums (rad s) per controller entry and model ("paper", "identified", "true"), and
    whether every run completed."""

    iae: dict[str, dict[str, float]]
    complete: bool

    def lines(self) -> list[str]:
        out = [f"{'controller':10s} {'paper':>9s} {'identified':>10s} {'true':>9s} {'change':>8s}"]
        for name, row in self.iae.items():
            change = 100 * (row["identified"] / row["paper"] - 1)
            out.append(
                f"{name:10s} {row['paper']:9.4f} {row['identified']:10.4f} {row['true']:9.4f} "
                f"{change:7.1f}%"
            )
        return out


def compare_models(
    scenario: Scenario, base: BaseParameters, identified: Array, nthread: int | None = None
) -> ModelComparison:
    """Run the scenario's controller entries on the three models (see the module)."""
    params = scenario.model_params()
    spec = scenario.plant_spec()
    betas = {
        "paper": base.of(regressor.paper_parameters(params)),
        "identified": identified,
        "true": base.of(true_parameters(spec)),
    }
    controllers = {
        f"{entry.name}_{model}": scenario.base_model_controller(
            entry, betas[model], base.independent
        )
        for entry in scenario.controllers
        for model in MODELS
    }
    if not controllers:
        raise ValueError(f"scenario {scenario.name!r} has no controller to compare")
    results = run(scenario, controllers, scenario_controllers=False, nthread=nthread)
    iae: dict[str, dict[str, float]] = {}
    for m in results.metrics:
        name, model = m.controller.rsplit("_", 1)
        iae.setdefault(name, {})[model] = float(m.iae_total_rad)
    return ModelComparison(iae, results.complete)
