"""Type aliases shared by the package (one place, so every module means the same thing)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["Array"]

Array = NDArray[np.float64]
"""A float64 numpy array; shapes and units are given where it is used."""
