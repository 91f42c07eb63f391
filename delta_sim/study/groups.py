"""Tuning groups: which controllers one Optuna study tunes together, and on which parameters.

In mode `each` every tuned controller is a group of its own with the parameters whose paths
address it (or address every controller); in mode `joint` all of them form one group with every
parameter. Read from the study file alone, so the study's checks and the tuner share them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from delta_sim.study.paths import parse_path
from delta_sim.study.schema import TuneSection

__all__ = ["Group", "tuning_groups"]


@dataclass(frozen=True)
class Group:
    """One Optuna study: the controllers its trials run and the parameters it tunes."""

    name: str
    controllers: tuple[str, ...]
    parameters: tuple[str, ...]


def _path_controllers(path: str, names: Sequence[str]) -> list[str] | None:
    """The controllers a path addresses, or None for a scenario-level path."""
    steps = parse_path(path)
    if steps[0] != "controllers" or len(steps) < 2:
        return None
    step = steps[1]
    if step == "*":
        return list(names)
    if isinstance(step, int):
        return [names[step]]
    return [str(step)[1:]]


def tuning_groups(tune: TuneSection, names: Sequence[str]) -> list[Group]:
    """The tuning groups of a tune section (see TuneSection.mode) for a base scenario whose
    controllers are `names`, in its order."""
    tuned = tune.controllers or names
    if tune.mode == "joint":
        return [Group("joint", tuple(tuned), tuple(tune.parameters))]
    out = []
    for name in tuned:
        params = tuple(
            p for p in tune.parameters if (_path_controllers(p, names) or [name]).count(name)
        )
        if params:
            out.append(Group(name, (name,), params))
    return out
