"""The command line of delta_sim.paper: the four claims about Table IV with their numbers, and
how close recorded runs come to the table, as text.

`python -m delta_sim.paper [--quick]` prints report_claims (claims (a)-(d) of
delta_sim.paper.claims; --quick searches (b) and (c) on a coarse grid, seconds instead of a
minute); `python -m delta_sim.paper --metrics FILE ...` compares each metrics.json file with
the paper (delta_sim.paper.reference). IAE in rad s, gains in 1/s^2, 1/s, 1/s^3. Formatting
only: every number comes from the modules it names.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from delta_sim.paper.claims import SHIPPED_GAINS, claim_a, claim_b, claim_c, claim_d
from delta_sim.paper.reference import ReferenceMatch, reference_match, runs_from_metrics

__all__ = ["main", "report_claims"]


def _fmt(values: Sequence[float], digits: int = 4) -> str:
    return "(" + ", ".join(f"{v:.{digits}f}" for v in values) + ")"


def _verdict(ok: bool) -> str:
    return "CONFIRMED" if ok else "REFUTED"


def report_claims(quick: bool = False) -> str:
    """The four claims with their numbers, as text (what `python -m delta_sim.paper` prints)."""
    grid: dict[str, Any] = {"kp_grid": (10.0,), "zeta_grid": (8.0,)} if quick else {}
    fewer: dict[str, Any] = {"n_dirs": 30, "n_ki": 12} if quick else {}
    a, d = claim_a(), claim_d()
    b = claim_b(**grid, **fewer)
    c = claim_c(**grid, n_ki=fewer.get("n_ki", 40))
    lines = [
        f"Shipped gains: K_P {SHIPPED_GAINS.kp:g}, K_D {SHIPPED_GAINS.kd:.4f}, "
        f"K_I {SHIPPED_GAINS.ki:g}; horizon 4 s; IAE in rad s.",
        "",
        f"(a) {_verdict(a.confirmed)}: PD undisturbed row {_fmt(a.row)} (max/min {a.spread:.3f})",
        f"    needs e(0) {_fmt(a.offset_needed)} rad started at the reference rates,",
        f"    or e'(0) {_fmt(a.rate_needed, 3)} rad/s started on the path at rest;",
    ]
    for branch in ("out", "in"):
        lines.append(
            f"    at rest at p(0), branch {branch!r}: e'(0) = {_fmt(a.rest_rate_error[branch], 3)}"
            f" rad/s, PD IAE {_fmt(a.rest_iae[branch])}"
        )
    for name, point in (("shipped gains", b.shipped_short), ("any gains", b.any_short)):
        lines.append(
            f"(b) {name}, horizon 2-5 s: lowest IAE_PID/IAE_PD {point.ratio_exact:.4f} at "
            f"K_P {point.kp:g}, K_D {point.kd:.2f}, K_I {point.ki:.3g}, T {point.horizon:g} s"
        )
    for name, point in (("shipped gains", b.shipped_long), ("any gains", b.any_long)):
        lines.append(
            f"    {name}, horizon {point.horizon:g} s: lowest {point.ratio_exact:.4f} "
            f"(K_P {point.kp:g}, K_D {point.kd:.2f}, K_I {point.ki:.3g})"
        )
    lines.append(f"    {_verdict(b.confirmed)}: paper's ratio {b.paper_ratio:.3f} is out of reach")
    for name, r in (("table-sized persistent error", c.consistent), ("any size", c.unconstrained)):
        lines.append(
            f"(c) {name}: lowest undisturbed ratio {r.undisturbed_ratio:.3f} with disturbed "
            f"{r.disturbed_ratio:.3f} (K_P {r.kp:g}, K_D {r.kd:.2f}, K_I {r.ki:.3g}, "
            f"w0/w1 {r.rho:.3f}, PD undisturbed/disturbed {r.pd_size_ratio:.3f}, paper "
            f"{c.paper_size_ratio:.3f})"
        )
    lines.append(
        f"    {_verdict(c.confirmed)}: paper's undisturbed ratio {c.paper_undisturbed:.3f} "
        f"needs a persistent error {c.unconstrained.pd_size_ratio:.1f}x the disturbed one"
    )
    for branch in ("out", "in"):
        lines.append(
            f"(d) branch {branch!r}: mean |M^-1 d| after 1.15 s {_fmt(d.mean_accel[branch], 1)}"
            f" rad/s^2, j2/mean(j1,j3) {d.j2_ratio[branch]:.3f} (paper {d.paper_j2_ratio:.3f})"
        )
    for branch, values in d.offset_iae.items():
        text = (
            "no fixed point in the workspace"
            if values is None
            else (f"{_fmt(values)} rad s, j2/mean(j1,j3) {d.offset_j2_ratio[branch]:.3f}")
        )
        lines.append(
            f"    offset at the offset state, K_P {SHIPPED_GAINS.kp:g}, {branch!r}: {text}"
        )
    others = ", ".join(f"{k} {v:.3f}" for k, v in d.readings.items())
    lines.append(f"    {_verdict(d.confirmed)}: joint 2 largest. Other readings: {others}")
    return "\n".join(lines)


def _match_text(match: ReferenceMatch) -> str:
    def ratio(pair: tuple[float, float] | None) -> str:
        return "n/a" if pair is None else f"{pair[0]:.3f} (paper {pair[1]:.3f})"

    return "\n".join(
        [
            f"{match.n_numbers} numbers: median rel. error {match.median_rel_error:.3f}, max "
            f"{match.max_rel_error:.3f} ({match.worst}); within 10 %: {match.within_10}, "
            f"within 25 %: {match.within_25}",
            f"PID/PD undisturbed {ratio(match.pid_pd_undisturbed)}, disturbed "
            f"{ratio(match.pid_pd_disturbed)}; j2/mean(j1,j3) disturbed "
            f"{ratio(match.j2_ratio_disturbed)}"
            + (
                ""
                if match.peak_torque_nm is None
                else f"; peak torque {match.peak_torque_nm:.3f} N.m"
            ),
            "no fit: every number compared"
            if match.n_parameters == 0
            else f"fitted {match.n_fitted} numbers with {match.n_parameters} parameters, "
            f"predicted {match.n_predicted} (median rel. error of the predicted: "
            f"{match.predicted_median_rel_error})",
        ]
    )


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m delta_sim.paper [--quick] [--metrics FILE ...]`."""
    parser = argparse.ArgumentParser(
        prog="python -m delta_sim.paper",
        description="Table IV of the paper: the claims about its error dynamics, computed, and "
        "how close recorded runs come to its figures.",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="a coarse search for (b) and (c): seconds, not a minute",
    )
    parser.add_argument(
        "--metrics", type=Path, nargs="+", help="metrics.json files to compare with the paper"
    )
    args = parser.parse_args(argv)
    if args.metrics:
        for path in args.metrics:
            try:
                document = json.loads(path.read_text(encoding="utf-8"))
                match = reference_match(runs_from_metrics(document))
            except (OSError, ValueError, KeyError, TypeError) as exc:
                print(f"{path}: cannot compare: {exc}")
                return 3
            print(f"{path}:\n{_match_text(match)}")
        return 0
    print(report_claims(quick=args.quick))
    return 0
