"""Text tables of run metrics, laid out like the paper's Table IV."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["comparison_table", "cycle_table", "metrics_table"]


def _row(cells: Sequence[str], widths: Sequence[int]) -> str:
    return "  ".join(
        c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(cells, widths, strict=True))
    )


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = [_row(header, widths), "  ".join("-" * w for w in widths)]
    lines += [_row(r, widths) for r in rows]
    return "\n".join(lines)


def metrics_table(
    runs: Sequence[Mapping[str, Any]], references: Mapping[str, Sequence[float]] | None = None
) -> str:
    """One row per run: IAE per joint and total (Eq. 36), max and RMS joint error, Cartesian
    RMS error, peak torque, largest loop-closure error, and status. With references (the
    paper's IAE per joint, by run name), a row of the paper's figures follows each run."""
    header = [
        "run", "IAE j1", "IAE j2", "IAE j3", "IAE sum", "max|e|", "RMS e", "cart RMS",
        "peak tau", "loop err", "status",
    ]  # fmt: skip
    rows = []
    for m in runs:
        rows.append(
            [
                str(m["controller"]),
                *(f"{x:.4f}" for x in m["iae_rad"]),
                f"{m['iae_total_rad']:.4f}",
                f"{max(m['max_abs_error_rad']):.2e}",
                f"{max(m['rms_error_rad']):.2e}",
                f"{m['cartesian_rms_m']:.2e}",
                f"{max(m['peak_torque_nm']):.3f}",
                f"{m['max_loop_closure_m']:.1e}",
                "ok" if m["complete"] else "INCOMPLETE",
            ]
        )
        ref = (references or {}).get(str(m["controller"]))
        if ref is not None:
            rows.append(["  paper", *(f"{x:.4f}" for x in ref), f"{sum(ref):.4f}", *([""] * 6)])
    units = (
        "units: IAE rad s (Eq. 36; the paper labels it rad), errors rad, cart RMS m, "
        "peak tau N.m, loop err m"
    )
    text = _table(header, rows) + "\n" + units
    cycles = [m for m in runs if m.get("cycle_time_s") is not None]
    return text + "\n\n" + cycle_table(cycles) if cycles else text


def cycle_table(runs: Sequence[Mapping[str, Any]]) -> str:
    """One row per pick-and-place run: its cycle metrics (delta_sim.sim.cycle_metrics), in the
    units a datasheet uses (mm, ms)."""
    header = [
        "run", "cycle", "picks/min", "cycles", "path max", "path RMS", "at pick", "at place",
        "settling", "at limit", "energy",
    ]  # fmt: skip
    rows = []
    for m in runs:
        settle = m["settling_time_s"]
        rows.append(
            [
                str(m["controller"]),
                f"{m['cycle_time_s']:.3f}",
                f"{m['picks_per_minute']:.1f}",
                str(m["cycles_completed"]),
                f"{m['path_error_max_m'] * 1e3:.3f}",
                f"{m['path_error_rms_m'] * 1e3:.3f}",
                f"{m['pick_error_m'] * 1e3:.3f}",
                f"{m['place_error_m'] * 1e3:.3f}",
                "unsettled" if settle is None else f"{settle * 1e3:.0f}",
                f"{m['torque_limit_time_s'] * 1e3:.0f}",
                f"{m['energy_per_cycle_j']:.3f}",
            ]
        )
    units = (
        "units: cycle s; path, at pick/place mm; settling ms (within the settle_tolerance, "
        "before the dwell ends); at limit ms (a command at the torque limit); energy J per cycle"
    )
    return _table(header, rows) + "\n" + units


def comparison_table(files: Mapping[str, Sequence[Mapping[str, Any]]]) -> str:
    """Runs of several recordings side by side: one row per (file, run)."""
    header = [
        "file",
        "run",
        "IAE j1",
        "IAE j2",
        "IAE j3",
        "IAE sum",
        "max|e|",
        "peak tau",
        "status",
    ]
    rows = []
    for name, runs in files.items():
        for m in runs:
            rows.append(
                [
                    name,
                    str(m["controller"]),
                    *(f"{x:.4f}" for x in m["iae_rad"]),
                    f"{m['iae_total_rad']:.4f}",
                    f"{max(m['max_abs_error_rad']):.2e}",
                    f"{max(m['peak_torque_nm']):.3f}",
                    "ok" if m["complete"] else "INCOMPLETE",
                ]
            )
    return _table(header, rows)
