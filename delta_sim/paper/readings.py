"""The paper's Table IV as data: its eight runs and 24 IAE readings, and the two ways every
analysis of this folder reads them per joint.

PAPER_TABLE4 holds the table (IAE per joint; the paper labels it rad, it is rad s), keyed by
the run names of scenarios/paper_table4.yaml; DISTURBANCE_START is when the paper's step
disturbance begins (Section V). j2_ratio is the table's joint pattern (joint 2 over the mean of
joints 1 and 3), which both the claims (delta_sim.paper.claims) and the reference match
(delta_sim.paper.reference) compare. TABLE4_DURATION is how long each of the table's runs
lasts (Eq. 37 over 4 s): its figures describe runs of that length only. Numbers only, no
computation: the figures that every other module of delta_sim.paper checks against live in one
place.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "DISTURBANCE_START",
    "PAPER_TABLE4",
    "TABLE4_DURATION",
    "PaperRun",
    "j2_ratio",
    "per_joint",
]

DISTURBANCE_START = 1.15  # s, "exerted ... at t = 1.15 sec" (Section V)
TABLE4_DURATION = 4.0  # s, each run of Table IV: Eq. 37 over 4 s (Section V, Fig. 7)


@dataclass(frozen=True)
class PaperRun:
    """One column of Table IV: controller kind, with or without the disturbance, IAE per joint
    (the paper's unit label rad; it is rad s)."""

    kind: str
    disturbed: bool
    iae_rad: tuple[float, float, float]


PAPER_TABLE4: dict[str, PaperRun] = {
    "pd": PaperRun("pd", False, (0.0487, 0.0484, 0.0501)),
    "pid": PaperRun("pid", False, (0.0089, 0.0078, 0.0082)),
    "fuzzy_pd": PaperRun("fuzzy_pd", False, (0.0485, 0.0481, 0.0498)),
    "fuzzy_pid": PaperRun("fuzzy_pid", False, (0.0080, 0.0068, 0.0073)),
    "pd_disturbed": PaperRun("pd", True, (0.9494, 0.7993, 0.9695)),
    "pid_disturbed": PaperRun("pid", True, (0.8562, 0.7165, 0.8650)),
    "fuzzy_pd_disturbed": PaperRun("fuzzy_pd", True, (0.5925, 0.4982, 0.5975)),
    "fuzzy_pid_disturbed": PaperRun("fuzzy_pid", True, (0.4525, 0.4161, 0.5604)),
}
"""Table IV of the paper, keyed by the run names of scenarios/paper_table4.yaml."""


def per_joint(values: Any) -> tuple[float, float, float]:
    """Three values, one per joint (any iterable of three numbers), as a tuple of floats."""
    a, b, c = (float(v) for v in values)
    return (a, b, c)


def j2_ratio(values: Sequence[float]) -> float:
    """Joint 2's value over the mean of joints 1 and 3 (Table IV's PD disturbed row: 0.833)."""
    return float(values[1] / (0.5 * (values[0] + values[2])))
