"""Robot parameters: the single source for the analytic model and the MJCF generator.

Table I (geometry) and Table II (masses) of the paper, in SI units. The base joint angles
phi_i = 0, 90, 180 degrees make the robot asymmetric (Eq. 10: phi_i = pi/2 (i - 1)).
The parallelogram rod spacing is not given in the paper; it only matters to the MJCF plant,
because the analytic model lumps each rod's mass at its two ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

__all__ = ["PAPER_PARAMS", "Geometry", "Masses", "RobotParams"]


@dataclass(frozen=True)
class Geometry:
    """Architecture of the 3-RRPaR robot (Table I), lengths in m, angles in rad.

    r: base radius OA_i; a: upper link A_iB_i; b: connecting rod B_iC_i; h: platform radius PC_i;
    phi: angle of each limb frame x_i from the base x axis; rod_spacing: distance between the two
    rods of one parallelogram, along the joint axis y_i (MJCF only).
    """

    r: float = 0.160
    a: float = 0.200
    b: float = 0.200
    h: float = 0.120
    phi: tuple[float, float, float] = (0.0, math.pi / 2, math.pi)
    rod_spacing: float = 0.050

    def __post_init__(self) -> None:
        for name in ("r", "a", "b", "h", "rod_spacing"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"Geometry.{name} must be a positive length in m, got {value!r}")
        if len(self.phi) != 3:
            raise ValueError(f"Geometry.phi must hold 3 angles (rad), got {self.phi!r}")
        if not all(math.isfinite(v) and abs(v) <= 2 * math.pi for v in self.phi):
            # beyond a turn an angle only loses precision (cos(1e308) is any value)
            angles = ", ".join(f"{v:g}" for v in self.phi)
            raise ValueError(
                f"Geometry.phi must be 3 angles between -2 pi and 2 pi (rad), got {angles}"
            )


@dataclass(frozen=True)
class Masses:
    """Dynamic parameters (Table II), kg and m/s^2.

    m_p: platform; m_a: one upper link (uniform); m_b: ONE connecting rod (each parallelogram has
    two); g: gravity acceleration along -z.
    """

    m_p: float = 0.4
    m_a: float = 0.3
    m_b: float = 0.1
    g: float = 9.8

    def __post_init__(self) -> None:
        for name in ("m_p", "m_a", "m_b"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"Masses.{name} must be a non-negative mass in kg, got {value!r}")
        if not math.isfinite(self.g):
            raise ValueError(f"Masses.g must be finite, got {self.g!r}")

    @property
    def platform_mass(self) -> float:
        """Mass moving with the platform, m_p + 3 m_b (Eqs. 17, 19), kg."""
        return self.m_p + 3.0 * self.m_b


@dataclass(frozen=True)
class RobotParams:
    """Geometry and masses of one robot. The analytic model and the plant each hold their own."""

    geometry: Geometry = field(default_factory=Geometry)
    masses: Masses = field(default_factory=Masses)

    def with_payload(self, payload_kg: float) -> RobotParams:
        """The same robot carrying an extra point mass on the platform, kg."""
        return replace(self, masses=replace(self.masses, m_p=self.masses.m_p + payload_kg))


PAPER_PARAMS = RobotParams()
