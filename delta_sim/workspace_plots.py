"""Matplotlib slices of the workspace maps, written as PNG.

Each slice is evaluated afresh on a fine 2D grid of its own plane (workspace.evaluate), so the
pictures do not depend on the 3D grid's resolution. Colour: the measure where the point is
usable pointwise (reachable, home assembly mode, singularity measures >= margin, joint limits);
grey: reachable but not usable; white: unreachable. Lines: the direct-singularity contour
det A = 0 (red, dashed), the reference trajectory's projection (black). Figures are drawn on
matplotlib's Agg canvas directly (no pyplot, no display, no global figure state).
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from delta_sim._types import Array
from delta_sim.workspace import Maps, WorkspaceAnalysis, evaluate

__all__ = ["MEASURES", "Measure", "comparison_figure", "slice_figure", "slice_heights", "write_png"]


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


def _plane(
    analysis: WorkspaceAnalysis, kind: str, level: float, n: int
) -> tuple[Array, Array, Maps]:
    low, high = analysis.grid.bounds()
    axes = {"xy": (0, 1, 2), "xz": (0, 2, 1), "yz": (1, 2, 0)}[kind]
    u = np.linspace(low[axes[0]], high[axes[0]], n)
    v = np.linspace(low[axes[1]], high[axes[1]], n)
    uu, vv = np.meshgrid(u, v, indexing="xy")
    p = np.zeros((*uu.shape, 3))
    p[..., axes[0]], p[..., axes[1]], p[..., axes[2]] = uu, vv, level
    return uu, vv, evaluate(p, analysis.spec)


def _draw(
    ax: Axes,
    analysis: WorkspaceAnalysis,
    kind: str,
    level: float,
    measure: Measure,
    vmax: float,
    path: Array | None,
    n: int,
) -> object:
    uu, vv, maps = _plane(analysis, kind, level, n)
    usable = maps.usable_pointwise(analysis.spec.margin)
    grey = np.where(maps.reachable & ~usable, 0.5, np.nan)
    ax.pcolormesh(uu, vv, grey, cmap="Greys", vmin=0, vmax=1, shading="auto")
    shown = np.where(usable, measure.values(maps), np.nan)
    mesh = ax.pcolormesh(uu, vv, shown, cmap="viridis", vmin=0, vmax=vmax, shading="auto")
    det = np.where(maps.reachable, maps.det_a, np.nan)
    if np.nanmin(det, initial=np.inf) < 0 < np.nanmax(det, initial=-np.inf):
        ax.contour(uu, vv, det, levels=[0.0], colors="red", linestyles="--", linewidths=0.8)
    if path is not None:
        cols = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}[kind]
        ax.plot(path[:, cols[0]], path[:, cols[1]], "k-", lw=0.8)
    names = {"xy": ("x", "y", "z"), "xz": ("x", "z", "y"), "yz": ("y", "z", "x")}[kind]
    ax.set_title(f"{names[2]} = {level:+.3f} m", fontsize=8)
    ax.set_xlabel(f"{names[0]} (m)", fontsize=7)
    ax.set_ylabel(f"{names[1]} (m)", fontsize=7)
    ax.tick_params(labelsize=6)
    ax.set_aspect("equal")
    return mesh


def _vmax(analyses: Sequence[WorkspaceAnalysis], measure: Measure) -> float:
    values = np.concatenate([measure.values(a.maps)[a.usable] for a in analyses])
    values = values[np.isfinite(values)]
    return float(np.percentile(values, 99)) if values.size else 1.0


def slice_figure(
    analysis: WorkspaceAnalysis,
    measure: Measure,
    path: Array | None = None,
    heights: Sequence[float] | None = None,
    n: int = 160,
) -> Figure:
    """xy slices at several heights, then xz (y = 0) and yz (x = 0) through the z axis."""
    heights = list(slice_heights(analysis) if heights is None else heights)
    panels = [("xy", z) for z in heights] + [("xz", 0.0), ("yz", 0.0)]
    cols = 3
    rows = -(-len(panels) // cols)
    fig = Figure(figsize=(3.2 * cols, 3.0 * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    vmax = _vmax([analysis], measure)
    mesh = None
    for ax, (kind, level) in zip(axes.ravel(), panels, strict=False):
        mesh = _draw(ax, analysis, kind, level, measure, vmax, path, n)
    for ax in axes.ravel()[len(panels) :]:
        ax.axis("off")
    fig.suptitle(f"{analysis.spec.name}: {measure.label}", fontsize=10)
    fig.colorbar(mesh, ax=axes.ravel().tolist(), shrink=0.6, label=measure.label)
    return fig


def comparison_figure(
    analyses: Sequence[WorkspaceAnalysis],
    measure: Measure,
    height: float,
    path: Array | None = None,
    n: int = 120,
) -> Figure:
    """One row per robot: xy at `height`, xz and yz through the axis, one shared colour scale."""
    fig = Figure(figsize=(8.4, 2.7 * len(analyses)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(analyses), 3, squeeze=False)
    vmax = _vmax(analyses, measure)
    mesh = None
    for row, analysis in zip(axes, analyses, strict=True):
        for ax, (kind, level) in zip(row, (("xy", height), ("xz", 0.0), ("yz", 0.0)), strict=True):
            mesh = _draw(ax, analysis, kind, level, measure, vmax, path, n)
        row[0].annotate(
            analysis.spec.name, (0.02, 0.95), xycoords="axes fraction", fontsize=8, va="top"
        )
    fig.colorbar(mesh, ax=axes.ravel().tolist(), shrink=0.7, label=measure.label)
    return fig


def write_png(fig: Figure, path: Path, dpi: int = 110) -> Path:
    """Save fig to path through a temporary file (an earlier file survives a failure)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        fig.savefig(tmp, dpi=dpi, format="png")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
