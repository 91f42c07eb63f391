"""Type aliases shared by the package (one place, so every module means the same thing).

The bounded number types are pydantic ``Annotated`` aliases. Parameter classes are pydantic
dataclasses (``@dataclass(frozen=True, config=PARAMETERS)`` from ``pydantic.dataclasses``)
whose field types carry these bounds: the class is then both the runtime parameter object and
the scenario schema of its section, so each default and each check is written once and holds
whether the object comes from a scenario file or is built in Python.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from numpy.typing import NDArray
from pydantic import ConfigDict, Field

__all__ = [
    "PARAMETERS",
    "Array",
    "BoolArray",
    "FiniteFloat",
    "IndexArray",
    "NonNegativeFloat",
    "PositiveFloat",
    "Vector3",
]

Array = NDArray[np.float64]
"""A float64 numpy array; shapes and units are given where it is used."""

IndexArray = NDArray[np.intp]
"""An array of integer indices (e.g. which runs of a batch); ``np.flatnonzero`` returns one."""

BoolArray = NDArray[np.bool_]
"""A boolean mask (e.g. which runs of a batch are still stepped)."""

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
"""A finite float (no NaN, no inf)."""

PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
"""A finite float > 0."""

NonNegativeFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
"""A finite float >= 0."""

Vector3 = tuple[FiniteFloat, FiniteFloat, FiniteFloat]
"""Three finite floats (a point, a vector or one value per joint)."""

PARAMETERS = ConfigDict(extra="forbid")
"""The pydantic config of every parameter dataclass: unknown fields are errors."""
