"""Matplotlib slices of the workspace maps, written as PNG.

Each slice is evaluated afresh on a fine 2D grid of its own plane (workspace.evaluate), so the
pictures do not depend on the 3D grid's resolution. Colour: the measure where the point is
usable pointwise (reachable, home assembly mode, singularity measures >= margin, joint limits);
grey: reachable but not usable; white: unreachable. Lines: the direct-singularity contour
det A = 0 (red, dashed), the reference trajectory's projection (black). Figures are drawn on
matplotlib's Agg canvas directly (no pyplot, no display, no global figure state).
"""

from __future__ import annotations

import errno
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.image import AxesImage

from delta_sim._types import Array
from delta_sim.runtime import atomic
from delta_sim.workspace.analysis import WorkspaceAnalysis
from delta_sim.workspace.measures import Maps, evaluate

__all__ = [
    "MEASURES",
    "Measure",
    "Plane",
    "comparison_figure",
    "plane",
    "planes",
    "slice_figure",
    "slice_heights",
    "stage_png",
    "write_png",
]


@dataclass(frozen=True)
class Measure:
    """A map to colour by: its Maps attribute, a label with units, and whether to invert it."""

    key: str
    label: str
    invert: bool = False

    def values(self, maps: Maps) -> Array:
        v = getattr(maps, self.key)
        return 1.0 / v if self.invert else v


MEASURES = {
    "conditioning": Measure("condition", "1 / condition number of J", invert=True),
    "force": Measure("force", "force capability (N)"),
    "acceleration": Measure("acceleration", "acceleration capability (m/s^2)"),
    "singularity": Measure("direct", "direct singularity measure"),
}


def slice_heights(analysis: WorkspaceAnalysis, n: int = 4) -> Array:
    """n heights (m) evenly inside the usable set's z range (ends excluded)."""
    z = analysis.grid.points()[analysis.usable][:, 2]
    low, high = (z.min(), z.max()) if z.size else (analysis.grid.bounds()[0][2], -0.01)
    return np.linspace(low, high, n + 2)[1:-1]


@dataclass(frozen=True)
class Plane:
    """The maps on one slice: kind "xy", "xz" or "yz" at `level` (m) of the third axis, on
    the regular grid u x v (m) of the two others; maps has shape (v.size, u.size)."""

    kind: str
    level: float
    u: Array
    v: Array
    maps: Maps


_AXES = {"xy": (0, 1, 2), "xz": (0, 2, 1), "yz": (1, 2, 0)}
_NAMES = {"xy": ("x", "y", "z"), "xz": ("x", "z", "y"), "yz": ("y", "z", "x")}


def plane(analysis: WorkspaceAnalysis, kind: str, level: float, n: int = 160) -> Plane:
    """Evaluate every map on an n x n slice over the analysis grid's box."""
    low, high = analysis.grid.bounds()
    a, b, c = _AXES[kind]
    u, v = np.linspace(low[a], high[a], n), np.linspace(low[b], high[b], n)
    p = np.zeros((n, n, 3))
    p[..., a], p[..., b], p[..., c] = u[None, :], v[:, None], level
    return Plane(kind, level, u, v, evaluate(p, analysis.spec))


def planes(
    analysis: WorkspaceAnalysis, heights: Sequence[float] | None = None, n: int = 160
) -> list[Plane]:
    """xy slices at `heights` (default slice_heights), then xz (y = 0) and yz (x = 0)."""
    heights = list(slice_heights(analysis) if heights is None else heights)
    kinds = [("xy", z) for z in heights] + [("xz", 0.0), ("yz", 0.0)]
    return [plane(analysis, kind, level, n) for kind, level in kinds]


def _draw(
    ax: Axes, sl: Plane, margin: float, measure: Measure, vmax: float, path: Array | None
) -> AxesImage:
    maps = sl.maps
    usable = maps.usable_pointwise(margin)
    extent = (sl.u[0], sl.u[-1], sl.v[0], sl.v[-1])
    grey = np.where(maps.reachable & ~usable, 0.5, np.nan)
    ax.imshow(grey, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=1)
    shown = np.where(usable, measure.values(maps), np.nan)
    image = ax.imshow(shown, origin="lower", extent=extent, cmap="viridis", vmin=0, vmax=vmax)
    det = np.where(maps.reachable, maps.det_a, np.nan)
    if np.nanmin(det, initial=np.inf) < 0 < np.nanmax(det, initial=-np.inf):
        ax.contour(sl.u, sl.v, det, levels=[0.0], colors="red", linestyles="--", linewidths=0.8)
    if path is not None:
        a, b, _ = _AXES[sl.kind]
        ax.plot(path[:, a], path[:, b], "k-", lw=0.8)
    names = _NAMES[sl.kind]
    ax.set_title(f"{names[2]} = {sl.level:+.3f} m", fontsize=8)
    ax.set_xlabel(f"{names[0]} (m)", fontsize=7)
    ax.set_ylabel(f"{names[1]} (m)", fontsize=7, labelpad=1)
    ax.tick_params(labelsize=6)
    return image


def _vmax(analyses: Sequence[WorkspaceAnalysis], measure: Measure) -> float:
    values = np.concatenate([measure.values(a.maps)[a.usable] for a in analyses])
    values = values[np.isfinite(values)]
    return float(np.percentile(values, 99)) if values.size else 1.0


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def slice_figure(
    analysis: WorkspaceAnalysis,
    measure: Measure,
    path: Array | None = None,
    slices: Sequence[Plane] | None = None,
) -> Figure:
    """The slices (default planes(analysis)) coloured by one measure, three per row."""
    slices = planes(analysis) if slices is None else slices
    cols = 3
    rows = -(-len(slices) // cols)
    fig = _figure(3.3 * cols + 1.0, 3.0 * rows + 0.4)
    axes = fig.subplots(rows, cols, squeeze=False)
    fig.subplots_adjust(left=0.07, right=0.86, bottom=0.07, top=0.9, wspace=0.35, hspace=0.4)
    vmax = _vmax([analysis], measure)
    images = [
        _draw(ax, sl, analysis.spec.margin, measure, vmax, path)
        for ax, sl in zip(axes.ravel(), slices, strict=False)
    ]
    for ax in axes.ravel()[len(slices) :]:
        ax.axis("off")
    fig.suptitle(
        f"{analysis.spec.name}: {measure.label} (grey: reachable, not usable; red dashed: "
        "det A = 0; black: reference)",
        fontsize=9,
    )
    fig.colorbar(images[-1], cax=fig.add_axes((0.89, 0.2, 0.015, 0.6)), label=measure.label)
    return fig


def comparison_figure(
    analyses: Sequence[WorkspaceAnalysis],
    measure: Measure,
    height: float,
    path: Array | None = None,
    n: int = 120,
) -> Figure:
    """One row per robot: xy at `height`, xz and yz through the axis, one shared colour scale."""
    fig = _figure(8.6, 2.6 * len(analyses) + 0.2)
    axes = fig.subplots(len(analyses), 3, squeeze=False)
    fig.subplots_adjust(left=0.08, right=0.86, bottom=0.1, top=0.95, wspace=0.35, hspace=0.4)
    vmax = _vmax(analyses, measure)
    images = []
    for row, analysis in zip(axes, analyses, strict=True):
        for ax, (kind, level) in zip(row, (("xy", height), ("xz", 0.0), ("yz", 0.0)), strict=True):
            sl = plane(analysis, kind, level, n)
            images.append(_draw(ax, sl, analysis.spec.margin, measure, vmax, path))
        row[0].annotate(
            analysis.spec.name, (0.03, 0.96), xycoords="axes fraction", fontsize=8, va="top"
        )
    fig.colorbar(images[-1], cax=fig.add_axes((0.89, 0.2, 0.015, 0.6)), label=measure.label)
    return fig


def stage_png(fig: Figure, path: Path, dpi: int = 110) -> atomic.StagedFile:
    """Save fig as PNG to a verified temporary file beside path, not yet renamed into place
    (delta_sim.runtime.atomic); atomic.OutputError naming path and the cause."""
    path.parent.mkdir(parents=True, exist_ok=True)

    def verify(tmp: Path) -> None:
        with open(tmp, "rb") as fh:
            if fh.read(8) != b"\x89PNG\r\n\x1a\n":
                raise OSError(errno.EIO, "the written file is not a PNG")

    return atomic.stage(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"), verify)


def write_png(fig: Figure, path: Path, dpi: int = 110) -> Path:
    """Save fig to path through a staged temporary file (an earlier file survives a failure)."""
    atomic.commit([stage_png(fig, path, dpi)])
    return path
