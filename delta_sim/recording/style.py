"""How runs and joints look, the same in the matplotlib figures and in the Rerun blueprint.

A run is drawn in the colour of its controller kind (PD, PID, Fuzzy-PD, Fuzzy-PID: the paper's
names), so a kind keeps its colour from one scenario to the next; a joint has its own colour
(where one run's joints share a plot) and its own line style (where runs share one). Desired
signals are light and dashed. Labels come from the scenario dict a recording stores.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "DESIRED_RGB",
    "JOINT_DASH",
    "JOINT_RGB",
    "KIND_RGB",
    "LIMIT_RGB",
    "PAPER_NAMES",
    "RunStyle",
    "hex_color",
    "kind_of",
    "run_styles",
    "tint",
]

PAPER_NAMES: dict[str, str] = {
    "pd": "PD",
    "pid": "PID",
    "fuzzy_pd": "Fuzzy-PD",
    "fuzzy_pid": "Fuzzy-PID",
}
"""Controller kinds (scenario ``kind``) and the names the paper gives them."""

# Okabe-Ito colours (readable for colour-blind readers, on white and on Rerun's dark background).
KIND_RGB: dict[str, tuple[int, int, int]] = {
    "pd": (0, 114, 178),  # blue
    "pid": (230, 159, 0),  # orange
    "fuzzy_pd": (0, 158, 115),  # bluish green
    "fuzzy_pid": (213, 94, 0),  # vermilion
}
_OTHER_RGB = ((204, 121, 167), (86, 180, 233), (240, 228, 66), (150, 150, 150))
"""Colours for runs of a kind not listed above (a user's own controller), in turn."""

JOINT_RGB: tuple[tuple[int, int, int], ...] = ((31, 119, 180), (214, 39, 40), (44, 160, 44))
"""Joint 1, 2, 3 (blue, red, green) where the joints of one run share a plot."""

JOINT_DASH: tuple[str, ...] = ("-", "--", ":")
"""matplotlib line style of joint 1, 2, 3 where several runs share a plot."""

DESIRED_RGB: tuple[int, int, int] = (190, 190, 190)
"""Desired signals: light grey, dashed (visible on white and on a dark background)."""

LIMIT_RGB: tuple[int, int, int] = (255, 80, 80)
"""Actuator limits."""


def tint(rgb: Sequence[int], amount: float) -> tuple[int, int, int]:
    """rgb moved a fraction amount towards white (desired signals, the undisturbed twin)."""
    r, g, b = (round(c + (255 - c) * amount) for c in rgb[:3])
    return (r, g, b)


@dataclass(frozen=True)
class RunStyle:
    """How one run is labelled and drawn. kind: a key of PAPER_NAMES, or "" when unknown."""

    name: str
    kind: str
    label: str
    rgb: tuple[int, int, int]
    disturbed: bool | None
    index: int = 0

    @property
    def tag(self) -> str:
        """The run's letter in scenario order, "(a)", "(b)", ... as the paper labels panels."""
        k = self.index
        return f"({chr(ord('a') + k)})" if k < 26 else f"({k + 1})"

    @property
    def legend(self) -> str:
        """ "(a) PD": legends sort by name, so the letter keeps them in scenario order."""
        return f"{self.tag} {self.label}"

    @property
    def color(self) -> str:
        """The colour as a matplotlib/HTML hex string."""
        return hex_color(self.rgb)


def hex_color(rgb: Sequence[int]) -> str:
    """(r, g, b) in 0..255 -> "#rrggbb"."""
    return "#" + "".join(f"{int(c):02x}" for c in rgb[:3])


def kind_of(name: str, spec: Mapping[str, Any] | None) -> str:
    """The controller kind of a run: from its scenario entry, else guessed from its name;
    "" for a kind that is not one of PAPER_NAMES (a user's own controller, whatever its name:
    "pd_gravity" is not a PD)."""
    if spec and "kind" in spec:
        kind = str(spec["kind"])
        return kind if kind in PAPER_NAMES else ""
    low = name.lower()
    for kind in ("fuzzy_pid", "fuzzy_pd", "pid", "pd"):
        if low == kind or low.startswith(kind + "_"):
            return kind
    return ""


def run_styles(names: Sequence[str], scenario: Mapping[str, Any]) -> dict[str, RunStyle]:
    """Style of each run, in the given (scenario) order.

    The label is the paper's name of the kind; where two runs share a kind it says which is
    disturbed ("PD, disturbed") or, failing that, adds the run's name. The undisturbed twin of
    a disturbed run gets a lighter tint of the kind's colour.
    """
    specs = {
        str(c.get("name")): c for c in scenario.get("controllers", []) or [] if isinstance(c, dict)
    }
    kinds = {n: kind_of(n, specs.get(n)) for n in names}
    out: dict[str, RunStyle] = {}
    others = 0
    for index, n in enumerate(names):
        kind = kinds[n]
        spec = specs.get(n, {})
        disturbed = spec.get("disturbed") if isinstance(spec.get("disturbed"), bool) else None
        same = [m for m in names if kind and kinds[m] == kind]
        label = PAPER_NAMES.get(kind, n)
        if len(same) > 1:
            flags = {specs.get(m, {}).get("disturbed") for m in same}
            if disturbed is not None and len(flags) == len(same):
                label += ", disturbed" if disturbed else ", undisturbed"
            else:
                label += f" ({n})"
        if kind:
            rgb = KIND_RGB[kind]
            if disturbed is False and any(specs.get(m, {}).get("disturbed") for m in same):
                rgb = tint(rgb, 0.5)
        else:
            rgb = _OTHER_RGB[others % len(_OTHER_RGB)]
            others += 1
        out[n] = RunStyle(n, kind, label, rgb, disturbed, index)
    return out
