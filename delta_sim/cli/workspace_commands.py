"""The `workspace` command: the robot's workspace, singularity, dexterity and force-capability
analysis (delta_sim.workspace), its robot and conditions taken from a scenario or robot file and
the command line's overrides.

Imports what it uses when it runs (scipy, tqdm, the analysis), so that `--help` stays fast.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable, Iterator
from functools import partial
from typing import TYPE_CHECKING, TypeVar

from delta_sim.cli.exits import EXIT_OK, EXIT_OUTPUT, EXIT_SCENARIO, EXIT_USAGE, error

if TYPE_CHECKING:
    from tqdm import tqdm

    from delta_sim.workspace.output import WorkspaceSource
    from delta_sim.workspace.spec import WorkspaceSpec

T = TypeVar("T")

__all__ = ["cmd_workspace"]


def _workspace_specs(args: argparse.Namespace) -> tuple[WorkspaceSource, list[WorkspaceSpec]]:
    import math
    from dataclasses import replace

    from delta_sim.model.params import PAPER_PARAMS
    from delta_sim.workspace.output import load_source
    from delta_sim.workspace.spec import WorkspaceSpec, symmetric

    source = load_source(args.source)
    lengths = {k: getattr(args, k) for k in ("r", "a", "b", "h") if getattr(args, k) is not None}
    if args.phi is not None:
        lengths["phi"] = tuple(math.radians(v) for v in args.phi)
    geometry = replace(source.params.geometry, **lengths)
    spec = WorkspaceSpec(
        params=replace(source.params, geometry=geometry),
        branch=args.branch or source.branch,
        torque_limit=source.torque_limit if args.torque_limit is None else args.torque_limit,
        payload=source.payload if args.payload is None else args.payload,
        margin=source.margin if args.margin is None else args.margin,
        joint_limits=None if args.joint_limits is None else tuple(args.joint_limits),
        name="paper" if geometry == PAPER_PARAMS.geometry else "robot",
    )
    specs = [spec] + ([symmetric(spec)] if args.compare == "symmetric" else [])
    return source, specs


def _ticking(items: Iterable[T], bar: tqdm) -> Iterator[T]:
    """Yield items, advancing the progress bar after each."""
    for item in items:
        yield item
        bar.update()


def cmd_workspace(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from delta_sim import __version__
    from delta_sim.experiment.scenario import ScenarioError
    from delta_sim.runtime.atomic import OutputError
    from delta_sim.workspace.analysis import analyse
    from delta_sim.workspace.grid import check_grid_size
    from delta_sim.workspace.output import (
        reference_times,
        summary_text,
        with_reference,
        write_outputs,
    )

    if min(args.grid) < 4:
        return error(f"--grid needs at least 4 points per axis, got {args.grid}", EXIT_USAGE)
    robots = 2 if args.compare == "symmetric" else 1
    try:
        check_grid_size(args.grid, robots)
    except ValueError as exc:
        flags = "--grid " + " ".join(str(n) for n in args.grid)
        return error(f"{flags}{' with --compare' if robots > 1 else ''}: {exc}", EXIT_USAGE)
    for point in args.point:
        if not all(math.isfinite(v) for v in point):
            given = " ".join(f"{v:g}" for v in point)
            return error(f"--point {given}: coordinates must be finite numbers (m)", EXIT_USAGE)
    try:
        source, specs = _workspace_specs(args)
    except ScenarioError as exc:
        return error(str(exc), EXIT_SCENARIO)
    except ValueError as exc:
        return error(f"bad robot or conditions: {exc}", EXIT_SCENARIO)
    times = reference_times(source.duration)
    analyses = []
    for spec in specs:
        bar = tqdm(
            desc=f"{spec.name} grid",
            unit="slab",
            disable=True if args.no_progress else None,
            leave=False,
            total=args.grid[0],
        )
        try:
            with bar:
                analysis = analyse(spec, args.grid, progress=partial(_ticking, bar=bar))
        except ValueError as exc:  # the robot (e.g. it reaches nothing below its base plane)
            return error(f"bad robot or conditions: {spec.name}: {exc}", EXIT_SCENARIO)
        analysis, warning = with_reference(analysis, source.reference, times)
        if warning:
            print(
                f"delta_sim: warning: {spec.name}: {warning}; no trajectory report", file=sys.stderr
            )
        analyses.append(analysis)
    header = {
        "delta_sim_version": __version__,
        "source": source.description,
        "reference_samples": len(times),
    }
    try:
        written = write_outputs(
            analyses, args.out, header, source.reference(times).p, not args.no_recording, args.point
        )
    except OutputError as exc:  # a file of the set (named), earlier files unchanged
        return error(str(exc), EXIT_OUTPUT)
    except OSError as exc:  # the folder itself
        return error(f"cannot write to {args.out}: {exc.strerror or exc}", EXIT_OUTPUT)
    print(summary_text(analyses, args.point))
    print("wrote " + ", ".join(str(p) for p in written))
    return EXIT_OK
