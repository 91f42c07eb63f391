"""Identification and control over random plants: each plant identified, then computed torque
on the paper's, its identified and its true model, paired (identification.comparison).

Plant i of n (seeded): the scenario's plant with payload U(0, 0.2) kg, friction loss U(0, 0.02)
N.m, armature U(0, 5e-4) kg m^2, and m_p, m_a, m_b each within +-10 % of Table II: the
robustness study's ranges. Each is identified with identify() (its own excitation run, on its own
sensing and drives), then compare_models() runs the scenario's controller entries on the three
models. The summary gives per controller the mean IAE sums, the mean paired change identified
against paper with a 95 % bootstrap interval (scipy.stats.bootstrap, seeded), and on how many
plants the identified model did better.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from delta_sim.experiment.scenario import Scenario
from delta_sim.identification.comparison import compare_models
from delta_sim.identification.experiment import identify

__all__ = ["PlantsComparison", "compare_over_plants", "random_plant"]


def random_plant(scenario: Scenario, rng: np.random.Generator) -> Scenario:
    """The scenario with a random plant (see the module)."""
    data = scenario.model_dump()
    plant = data["plant"]
    plant["payload"] = float(rng.uniform(0.0, 0.2))
    if plant["fidelity"] == "realistic":
        plant["friction_loss"] = float(rng.uniform(0.0, 0.02))
        plant["armature"] = float(rng.uniform(0.0, 5e-4))
    masses = plant["robot"]["masses"]
    for name, nominal in (("m_p", 0.4), ("m_a", 0.3), ("m_b", 0.1)):
        masses[name] = float(nominal * rng.uniform(0.9, 1.1))
    return scenario.replace(plant=plant)


@dataclass(frozen=True)
class PlantsComparison:
    """One row per plant (its parameters and IAE sums per controller and model)."""

    rows: list[dict[str, Any]]
    seed: int

    def summary(self) -> dict[str, dict[str, float]]:
        out: dict[str, dict[str, float]] = {}
        for name in self.rows[0]["iae"]:
            paper = np.array([r["iae"][name]["paper"] for r in self.rows])
            ident = np.array([r["iae"][name]["identified"] for r in self.rows])
            true = np.array([r["iae"][name]["true"] for r in self.rows])
            diff = ident - paper
            if len(diff) > 1:
                ci = stats.bootstrap(
                    (diff,),
                    np.mean,
                    confidence_level=0.95,
                    random_state=np.random.default_rng(self.seed),
                ).confidence_interval
                low, high = float(ci.low), float(ci.high)
            else:
                low = high = float(diff[0])
            out[name] = {
                "paper": float(paper.mean()), "identified": float(ident.mean()),
                "true": float(true.mean()), "change": float(diff.mean()),
                "change_low": low, "change_high": high,
                "identified_better": float(np.mean(diff < 0)),
            }  # fmt: skip
        return out

    def lines(self) -> list[str]:
        out = [
            f"{len(self.rows)} random plants, mean IAE sum (rad s) and the paired change "
            "identified - paper (95 % bootstrap CI):",
            f"{'controller':10s} {'paper':>8s} {'identified':>10s} {'true':>8s} {'change':>24s} "
            f"{'better':>7s}",
        ]
        for name, s in self.summary().items():
            change = f"{s['change']:+.4f} ({s['change_low']:+.4f}, {s['change_high']:+.4f})"
            out.append(
                f"{name:10s} {s['paper']:8.4f} {s['identified']:10.4f} {s['true']:8.4f} "
                f"{change:>24s} {100 * s['identified_better']:6.0f}%"
            )
        return out


def compare_over_plants(scenario: Scenario, n: int, seed: int = 0) -> PlantsComparison:
    """Identify n random plants of the scenario and compare the three models on each."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        plant = random_plant(scenario, rng)
        ident = identify(plant, seed=seed + i)
        result = compare_models(plant, ident.base, ident.estimates["iv"].beta)
        rows.append(
            {
                "plant": plant.model_dump(mode="json")["plant"],
                "validation_residual_fraction": {
                    k: v / ident.validation_torque_rms for k, v in ident.validation_rms.items()
                },
                "iae": result.iae,
                "complete": result.complete,
            }
        )
    return PlantsComparison(rows, seed)
