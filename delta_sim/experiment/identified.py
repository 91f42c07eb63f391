"""An identified model as a scenario's controller model: `model: {identified: PATH}`.

PATH is an identified.yaml written by `python -m delta_sim identify` (relative to the scenario
file's folder when the scenario is loaded from a file). Its base parameters (the estimate of its
`method`, IV by default) and the standard parameters they stand for (`base_map.independent`)
become the model of control.base_model.BaseModelComputedTorque, the same computed-torque law
on the identified M-hat, H-hat and friction. Without the key the same file runs on the paper's
model, so the two compare directly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

from delta_sim._types import Array
from delta_sim.model import regressor

__all__ = ["IdentifiedModel", "load_identified"]


@dataclass(frozen=True)
class IdentifiedModel:
    """Base parameters beta (their units) standing for the standard parameters at
    `independent` (positions in regressor.PARAMETER_NAMES), and the estimate's method."""

    independent: tuple[int, ...]
    beta: Array
    method: str


@lru_cache(maxsize=16)
def _read(path: str, mtime: float) -> IdentifiedModel:
    try:
        doc = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"model.identified: no such file {path}") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"model.identified: cannot read {path}: {exc}") from None
    try:
        method = str(doc["method"])
        rows = doc["base_parameters"]
        independent = tuple(int(k) for k in doc["base_map"]["independent"])
        beta = np.array([float(r[method]) for r in rows])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(
            f"model.identified: {path} is not an identified.yaml written by "
            f"`python -m delta_sim identify` (missing or bad {exc})"
        ) from None
    if len(independent) != len(beta) or not all(
        0 <= k < regressor.N_PARAMETERS for k in independent
    ):
        raise ValueError(
            f"model.identified: {path}: base_map.independent does not match its parameters"
        )
    if not np.isfinite(beta).all():
        raise ValueError(f"model.identified: {path}: a base parameter is not finite")
    return IdentifiedModel(independent, beta, method)


def load_identified(path: str | Path) -> IdentifiedModel:
    """The identified model in the file at path; ValueError naming the file and the problem."""
    p = Path(path)
    try:
        mtime = p.stat().st_mtime
    except OSError:
        raise ValueError(f"model.identified: no such file {p}") from None
    return _read(str(p), mtime)
