"""Times the workspace analysis on the 100 x 100 x 50 grid (target: all maps in under 10 s).

    python benchmarks/workspace.py [--repeats 3]

Per robot (paper, symmetric): the pointwise maps on the grid (reachability, IK, singularity
measures, det A, condition number, force and acceleration capability), the usable region, the
singularity loci, the largest box and cylinder, the half-resolution convergence grid and the
Eq. 37 trajectory report; then the whole analyse() call. Medians of the repeats, one process.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from statistics import median
from typing import Any

import numpy as np

from delta_sim.model.trajectory import paper_eq37
from delta_sim.workspace.analysis import analyse
from delta_sim.workspace.grid import Grid, grid_for
from delta_sim.workspace.loci import singularity_loci
from delta_sim.workspace.measures import evaluate_grid
from delta_sim.workspace.regions import largest_box, largest_cylinder, usable_region
from delta_sim.workspace.spec import WorkspaceSpec, symmetric
from delta_sim.workspace.trajectory import trajectory_report

SHAPE = (100, 100, 50)


def _timed(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return median(times), out


def _bench(spec: WorkspaceSpec, repeats: int, t: np.ndarray) -> None:
    grid = grid_for(spec.params.geometry, SHAPE)
    steps: dict[str, float] = {}
    steps["grid box (coarse scan)"], _ = _timed(
        lambda: grid_for(spec.params.geometry, SHAPE), repeats
    )
    steps["pointwise maps"], maps = _timed(lambda: evaluate_grid(grid, spec), repeats)
    steps["usable region"], usable = _timed(lambda: usable_region(grid, maps, spec.margin), repeats)
    steps["singularity loci"], loci = _timed(lambda: singularity_loci(grid, maps, spec), repeats)
    steps["largest box + cylinder"], _ = _timed(
        lambda: (largest_box(grid, usable), largest_cylinder(grid, usable)), repeats
    )
    low, high = grid.bounds()
    coarse = Grid.over(low, high, [n // 2 for n in SHAPE])
    steps["convergence grid (half)"], _ = _timed(
        lambda: usable_region(coarse, evaluate_grid(coarse, spec), spec.margin), repeats
    )
    steps["Eq. 37 report (4001 samples)"], _ = _timed(
        lambda: trajectory_report(paper_eq37(), t, spec, loci), repeats
    )
    total, result = _timed(lambda: analyse(spec, SHAPE, (paper_eq37(), t)), repeats)
    n = int(np.prod(SHAPE))
    print(
        f"{spec.name}: {SHAPE[0]} x {SHAPE[1]} x {SHAPE[2]} grid = {n} points, "
        f"{int(maps.reachable.sum())} reachable, {len(loci.inverse) + len(loci.direct)} "
        f"locus points (median of {repeats})"
    )
    for name, seconds in steps.items():
        print(f"  {name:30s} {seconds:7.3f} s")
    verdict = "meets" if total < 10 else "MISSES"
    print(
        f"  {'analyse() total':30s} {total:7.3f} s ({verdict} the 10 s target); "
        f"volume {result.volume_reachable[0] * 1e3:.3f} L"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    repeats = parser.parse_args().repeats
    t = np.linspace(0.0, 4.0, 4001)
    for spec in (WorkspaceSpec(), symmetric(WorkspaceSpec())):
        _bench(spec, repeats, t)


if __name__ == "__main__":
    main()
