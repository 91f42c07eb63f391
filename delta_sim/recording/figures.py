"""The paper's figures, rendered with matplotlib from a recording alone (no re-simulation).

Each figure is a function of what :func:`delta_sim.recording.read_recording` returns and gives
back a :class:`matplotlib.figure.Figure` (built without pyplot, so it works headless and keeps
no global state); :data:`RECORDING_FIGURES` names them and :func:`render_recording` writes
them. A study's figures (IAE distributions, sweeps, tuning history) are drawn from its output
files by delta_sim.study.figures, in the same style (STYLE_RC) and written the same way.

- ``fig7``: joint motion along the reference (Eq. 37): q, qdot, qddot with the desired
  signals, and the applied torque tau of one run (the paper's Fig. 7 (a)-(d));
- ``fig8``: tracking per controller, q against q_d and the error e = q_d - q (Fig. 8);
- ``fig9``: the gains the fuzzy supervisor schedules, K_P, K_I, K_D of joint 3 (Fig. 9);
  ``fig9_all_joints`` the same for every joint;
- ``path3d``: the platform's path, desired and actual (m);
- ``iae``: IAE (Eq. 36) per controller and joint, beside the paper's Table IV figures when the
  scenario carries ``reference_iae_rad``;
- ``measured`` (:func:`measured_vs_true`, only for a recording with a run whose sensing or
  drives are not ideal, :data:`OPTIONAL_FIGURES`): what the controller was told against the
  truth (q_meas - q, qdot_meas against qdot) and the torque the drives produced against the
  one commanded, per joint;
- ``cycle`` (:func:`pick_place_cycle`, only for a pick_place reference): the cycle's 3D path
  with the pick and place points, the speed and acceleration profiles against their limits,
  and the distance from the pick and place points after each arrival against the tolerance.

The disturbance instant (the first sample at which any run's recorded disturbance is nonzero)
is marked on every time axis. Runs keep the scenario's order; colours and labels come from
:mod:`delta_sim.recording.style`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from delta_sim._types import Array
from delta_sim.model.pick_place import PickPlace, from_section
from delta_sim.recording import RecordingContents, RunSignals, read_recording
from delta_sim.recording.style import DESIRED_RGB, JOINT_RGB, RunStyle, hex_color, run_styles
from delta_sim.runtime import atomic
from delta_sim.sim.metrics import iae

if TYPE_CHECKING:  # RcKeyType is not in matplotlib 3.9 or 3.10.0 (the lower bound is 3.9)
    from matplotlib.typing import RcKeyType

__all__ = [
    "FORMATS",
    "OPTIONAL_FIGURES",
    "RECORDING_FIGURES",
    "STYLE_RC",
    "RecordingFigure",
    "disturbance_onset",
    "fig7",
    "fig8",
    "fig9",
    "figure_names",
    "has_measured",
    "has_pick_place",
    "iae_chart",
    "measured_vs_true",
    "path3d",
    "pick_place_cycle",
    "pick_place_of",
    "plot_recording",
    "render_recording",
    "save_figure",
    "stage_figure",
]

Format = Literal["png", "pdf", "svg"]
FORMATS: tuple[Format, ...] = ("png", "pdf", "svg")
RecordingFigure = Callable[[RecordingContents], Figure]

_JOINT_COLORS = tuple(hex_color(c) for c in JOINT_RGB)
_DESIRED = hex_color(DESIRED_RGB)
_DISTURBANCE_COLOR = "#555555"
_GAINS = (("K_P", "1/s²"), ("K_I", "1/s³"), ("K_D", "1/s"))
_TEX = {"K_P": "$K_P$", "K_I": "$K_I$", "K_D": "$K_D$"}
STYLE_RC: dict[RcKeyType, Any] = {
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "lines.linewidth": 1.2,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "savefig.dpi": 150,
}
"""matplotlib settings of every figure delta_sim draws (a recording's and a study's)."""


# --------------------------------------------------------------------------------------------
# Helpers


def _styles(contents: RecordingContents) -> dict[str, RunStyle]:
    return run_styles(list(contents.runs), contents.scenario)


def disturbance_onset(contents: RecordingContents) -> float | None:
    """When the disturbance starts (s), or None if no run was disturbed.

    The scenario's profile start where it gives one (the recorded disturbance is sampled after
    the control instant's physics steps, so its first nonzero sample is one period later);
    otherwise the first instant at which a run's recorded disturbance is nonzero.
    """
    recorded = [
        float(run.t[np.argmax(active)])
        for run in contents.runs.values()
        if (active := np.any(run.disturbance != 0.0, axis=1)).any()
    ]
    if not recorded:
        return None
    starts = [
        float(d["profile"]["start"])
        for d in contents.scenario.get("disturbances", []) or []
        if isinstance(d, dict)
        and isinstance(d.get("profile"), dict)
        and isinstance(d["profile"].get("start"), int | float)
        and np.any(np.asarray(d.get("magnitude", 1.0), dtype=float) != 0.0)
    ]
    return min(starts) if starts else min(recorded)


def _mark_disturbance(axes: Iterable[Axes], onset: float | None) -> list[Line2D]:
    """A dotted vertical line at the disturbance instant on each axes; the legend handle."""
    if onset is None:
        return []
    for ax in axes:
        ax.axvline(onset, color=_DISTURBANCE_COLOR, linestyle=":", linewidth=1.0, zorder=1)
    return [
        Line2D(
            [], [], color=_DISTURBANCE_COLOR, linestyle=":", label=f"disturbance, t = {onset:g} s"
        )
    ]


def _title(style: RunStyle, run: RunSignals) -> str:
    if run.status == "complete":
        return style.label
    end = f"{run.t[-1]:.3f} s" if run.n else "the start"
    return f"{style.label} (diverged at {end})"


def _plot(ax: Axes, x: Array, y: Array, gid: str, **kwargs: Any) -> Line2D:
    """One line, tagged with gid "<run>:<signal>:<joint>" so tests can find it again."""
    (line,) = ax.plot(x, y, **kwargs)
    line.set_gid(gid)
    return line


def _joint_handles(desired: str | None) -> list[Line2D]:
    handles = [Line2D([], [], color=c, label=f"joint {i + 1}") for i, c in enumerate(_JOINT_COLORS)]
    if desired:
        handles.append(Line2D([], [], color="#777777", linestyle="--", label=desired))
    return handles


def _legend_below(fig: Figure, handles: Sequence[Any], ncols: int | None = None) -> None:
    """The figure's legend under the axes, off the data."""
    fig.legend(
        handles=list(handles),
        loc="outside lower center",
        ncols=ncols or min(len(handles), 6),
        frameon=False,
    )


def _default_run(
    contents: RecordingContents,
    styles: Mapping[str, RunStyle],
    names: Sequence[str] | None = None,
) -> str:
    """The run Fig. 7 shows: the first complete undisturbed one, else the first complete one,
    else the first (of names, default every run)."""
    names = list(contents.runs) if names is None else list(names)
    complete = [n for n in names if contents.runs[n].status == "complete"]
    undisturbed = [n for n in complete if styles[n].disturbed is False]
    return (undisturbed or complete or names)[0]


# --------------------------------------------------------------------------------------------
# Figures of one recording


def fig7(contents: RecordingContents, run: str | None = None) -> Figure:
    """The paper's Fig. 7 for one run (default: see _default_run): (a) q (rad), (b) qdot
    (rad/s), (c) qddot (rad/s²) with the desired signals of Eq. 37 dashed, (d) applied torque
    tau (N·m), one colour per joint."""
    styles = _styles(contents)
    name = run if run is not None else _default_run(contents, styles)
    signals = contents.runs[name]
    fig = Figure(figsize=(7.2, 5.2), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True).ravel()
    panels = (
        ("q", "q_d", "(a) joint angle", "$q$ (rad)"),
        ("qdot", "qdot_d", "(b) joint velocity", r"$\dot q$ (rad/s)"),
        ("qddot", "qddot_d", "(c) joint acceleration", r"$\ddot q$ (rad/s²)"),
        ("tau", None, "(d) joint torque (applied)", r"$\tau$ (N·m)"),
    )
    for ax, (sig, des, title, ylabel) in zip(axes, panels, strict=True):
        for j in range(3):
            _plot(
                ax,
                signals.t,
                getattr(signals, sig)[:, j],
                f"{name}:{sig}:{j + 1}",
                color=_JOINT_COLORS[j],
            )
            if des:
                _plot(
                    ax,
                    signals.t,
                    getattr(signals, des)[:, j],
                    f"{name}:{des}:{j + 1}",
                    color=_JOINT_COLORS[j],
                    linestyle="--",
                    linewidth=0.9,
                    alpha=0.6,
                    zorder=3,
                )
        ax.set_title(title, loc="left")
        ax.set_ylabel(ylabel)
    for ax in axes[2:]:
        ax.set_xlabel("t (s)")
    handles = _mark_disturbance(axes, disturbance_onset(contents))
    fig.suptitle(f"Fig. 7: joint motion along the reference, {_title(styles[name], signals)}")
    _legend_below(fig, [*_joint_handles("desired (Eq. 37)"), *handles])
    return fig


def fig8(contents: RecordingContents) -> Figure:
    """The paper's Fig. 8: per run (up to four per row, scenario order), q against q_d (rad)
    and the error e = q_d - q (rad) per joint; the rows share their y range."""
    styles = _styles(contents)
    names = list(contents.runs)
    ncols = max(1, min(4, len(names)))
    blocks = max(1, -(-len(names) // ncols))
    fig = Figure(figsize=(2.4 * ncols + 0.8, 4.2 * blocks), layout="constrained")
    grid = fig.subplots(2 * blocks, ncols, sharex=True, sharey="row", squeeze=False)
    for k, name in enumerate(names):
        run = contents.runs[name]
        top, bottom = grid[2 * (k // ncols), k % ncols], grid[2 * (k // ncols) + 1, k % ncols]
        e = run.q_d - run.q
        for j in range(3):
            c = _JOINT_COLORS[j]
            _plot(top, run.t, run.q[:, j], f"{name}:q:{j + 1}", color=c)
            _plot(
                top,
                run.t,
                run.q_d[:, j],
                f"{name}:q_d:{j + 1}",
                color=c,
                linestyle="--",
                linewidth=0.9,
                alpha=0.6,
                zorder=3,
            )
            _plot(bottom, run.t, e[:, j], f"{name}:e:{j + 1}", color=c)
        top.set_title(f"({chr(ord('a') + k)}) {_title(styles[name], run)}", loc="left")
        bottom.set_xlabel("t (s)")
        if k % ncols == 0:
            top.set_ylabel("$q$, $q_d$ (rad)")
            bottom.set_ylabel("$e = q_d - q$ (rad)")
    for k in range(len(names), blocks * ncols):
        grid[2 * (k // ncols), k % ncols].set_visible(False)
        grid[2 * (k // ncols) + 1, k % ncols].set_visible(False)
    handles = _mark_disturbance(grid.ravel(), disturbance_onset(contents))
    builtin = all(styles[n].kind for n in names)  # a user's controller is not computed torque
    of = " of the computed-torque controllers" if builtin else ""
    fig.suptitle(f"Fig. 8: trajectory tracking{of}")
    _legend_below(fig, [*_joint_handles("desired $q_d$"), *handles])
    return fig


def _gain_runs(contents: RecordingContents, styles: Mapping[str, RunStyle]) -> list[str]:
    """Runs whose gains are scheduled (fuzzy kinds, or gains that change); all if none."""
    scheduled = [
        n
        for n, run in contents.runs.items()
        if styles[n].kind.startswith("fuzzy")
        or (run.n > 1 and bool(np.any(np.ptp(run.gains, axis=0) > 0)))
    ]
    return scheduled or list(contents.runs)


def fig9(contents: RecordingContents, joints: Sequence[int] = (3,)) -> Figure:
    """The paper's Fig. 9: K_P (1/s²), K_I (1/s³), K_D (1/s) as the fuzzy supervisor schedules
    them, one row per joint in joints (1-based; the paper shows joint 3), one colour per run."""
    styles = _styles(contents)
    names = _gain_runs(contents, styles)
    fig = Figure(figsize=(7.2, 2.3 * len(joints) + 0.9), layout="constrained")
    grid = fig.subplots(len(joints), 3, sharex=True, squeeze=False)
    for row, j in enumerate(joints):
        for col, (gain, unit) in enumerate(_GAINS):
            ax = grid[row, col]
            for name in names:
                run = contents.runs[name]
                _plot(
                    ax,
                    run.t,
                    run.gains[:, j - 1, col],
                    f"{name}:{gain}:{j}",
                    color=styles[name].color,
                )
            ax.set_title(f"({chr(ord('a') + col)}) {_TEX[gain]}, joint {j}", loc="left")
            ax.set_ylabel(f"{_TEX[gain]} ({unit})")
            if row == len(joints) - 1:
                ax.set_xlabel("t (s)")
    handles = [Line2D([], [], color=styles[n].color, label=styles[n].label) for n in names]
    handles += _mark_disturbance(grid.ravel(), disturbance_onset(contents))
    fig.suptitle("Fig. 9: gains readjusted by the fuzzy supervisor")
    _legend_below(fig, handles, ncols=min(len(handles), 3))
    return fig


def path3d(contents: RecordingContents) -> Figure:
    """The platform's path (m): the desired path (Eq. 37) dashed, each run's actual path in
    its colour, start marked."""
    styles = _styles(contents)
    fig = Figure(figsize=(6.0, 5.4), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    handles: list[Any] = []
    first = next(iter(contents.runs.values()), None)
    if first is not None and first.n:
        (line,) = ax.plot(*first.p_d.T, color="#222222", linestyle="--", linewidth=1.0, zorder=5)
        line.set_gid(f"{first.controller}:p_d:xyz")
        ax.scatter(*first.p_d[0], color="#222222", marker="o", s=12)
        handles.append(Line2D([], [], color="#222222", linestyle="--", label="desired (Eq. 37)"))
    for name, run in contents.runs.items():
        (line,) = ax.plot(*run.p.T, color=styles[name].color, linewidth=1.0)
        line.set_gid(f"{name}:p:xyz")
        handles.append(Line2D([], [], color=styles[name].color, label=_title(styles[name], run)))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_box_aspect(None, zoom=0.85)
    ax.ticklabel_format(useOffset=False)
    ax.locator_params(nbins=5)
    fig.suptitle("Platform path: desired and actual")
    _legend_below(fig, handles, ncols=min(len(handles), 3))
    return fig


def _reference_iae(contents: RecordingContents) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for spec in contents.scenario.get("controllers", []) or []:
        if isinstance(spec, dict) and spec.get("reference_iae_rad"):
            out[str(spec.get("name"))] = [float(x) for x in spec["reference_iae_rad"]]
    return out


def iae_chart(contents: RecordingContents) -> Figure:
    """IAE (Eq. 36, rad s; the paper labels it rad) per run and joint, recomputed from the
    recorded errors; beside each bar, hatched, the paper's Table IV figure where the scenario
    gives one (reference_iae_rad)."""
    styles = _styles(contents)
    names = list(contents.runs)
    reference = _reference_iae(contents)
    has_reference = any(n in reference for n in names)
    fig = Figure(figsize=(max(5.0, 1.05 * len(names) + 2.0), 3.6), layout="constrained")
    ax = fig.add_subplot()
    per_group = 6 if has_reference else 3
    width = 0.8 / per_group
    groups = np.arange(len(names), dtype=float)

    def at(slot: int) -> Array:
        return groups - 0.4 + (slot + 0.5) * width

    for j in range(3):
        measured = [
            float(iae(contents.runs[n].t, contents.runs[n].q_d - contents.runs[n].q)[j])
            for n in names
        ]
        slot = 2 * j if has_reference else j
        ax.bar(at(slot), measured, width, color=_JOINT_COLORS[j], gid=f"measured:iae:{j + 1}")
        if has_reference:
            paper = [reference.get(n, [np.nan] * 3)[j] for n in names]
            ax.bar(
                at(slot + 1),
                paper,
                width,
                color="white",
                edgecolor=_JOINT_COLORS[j],
                hatch="////",
                linewidth=0.8,
                gid=f"paper:iae:{j + 1}",
            )
    ax.set_xticks(np.arange(len(names)), [styles[n].label for n in names])
    if len(names) > 4:
        ax.tick_params(axis="x", labelrotation=25)
    ax.set_ylabel("IAE (rad s)")
    ax.grid(axis="x", visible=False)
    handles: list[Any] = [
        Patch(color=c, label=f"joint {j + 1}") for j, c in enumerate(_JOINT_COLORS)
    ]
    if has_reference:
        handles.append(
            Patch(facecolor="white", edgecolor="#555555", hatch="////", label="paper, Table IV")
        )
    ax.set_title(
        "IAE per controller and joint (Eq. 36)"
        + (", against the paper's Table IV" if has_reference else "")
    )
    _legend_below(fig, handles)
    return fig


@dataclass(frozen=True)
class _Row:
    """One row of measured_vs_true: the told (measured, produced) signal, (n, 3), drawn thin
    over the true one (wide, light) where there is one."""

    title: str
    signal: str
    values: Array
    ylabel: str
    true: str | None = None
    true_values: Array | None = None


def has_measured(contents: RecordingContents) -> bool:
    """Whether a run of the recording has measured signals (q_meas, qdot_meas) or the torque
    its drives produced (tau_produced): sensing or drives that are not ideal."""
    return any(
        run.q_meas is not None or run.tau_produced is not None for run in contents.runs.values()
    )


def measured_vs_true(contents: RecordingContents, run: str | None = None) -> Figure:
    """What the controller was told against the truth, and the torque produced against the
    one commanded, for one run (default: of the runs that have both, else either, the one
    _default_run picks), one column per joint, the rows the run has:

    (a) q_meas - q (rad): the encoder's quantization, the delay and the noise (far below what a
    plot of q shows); (b) qdot (wide, light) and qdot_meas (rad/s): the velocity estimate;
    (c) tau, the command applied (wide, light), and tau_produced (N·m), the drives' torque.

    Raises ValueError when the run (or, by default, every run) has neither q_meas nor
    tau_produced: ideal sensing and drives tell the controller the truth.
    """
    styles = _styles(contents)
    if run is None:
        both = [
            n
            for n, r in contents.runs.items()
            if r.q_meas is not None and r.tau_produced is not None
        ]
        either = [
            n
            for n, r in contents.runs.items()
            if r.q_meas is not None or r.tau_produced is not None
        ]
        if not either:
            raise ValueError(
                f"{contents.path}: no run has measured signals or produced torque "
                "(ideal sensing and drives): no measured vs true figure"
            )
        run = _default_run(contents, styles, both or either)
    signals = contents.runs[run]
    rows: list[_Row] = []
    if signals.q_meas is not None and signals.qdot_meas is not None:
        rows.append(_Row("position error", "q_meas_error", signals.q_meas - signals.q,
                         r"$q_{meas} - q$ (rad)"))  # fmt: skip
        rows.append(_Row("velocity", "qdot_meas", signals.qdot_meas,
                         r"$\dot q$, $\dot q_{meas}$ (rad/s)", "qdot", signals.qdot))  # fmt: skip
    if signals.tau_produced is not None:
        rows.append(_Row("torque", "tau_produced", signals.tau_produced,
                         r"$\tau$, $\tau_{produced}$ (N·m)", "tau", signals.tau))  # fmt: skip
    if not rows:
        raise ValueError(
            f"{contents.path}: run {run!r} has no measured signals or produced torque "
            "(ideal sensing and drives)"
        )
    fig = Figure(figsize=(7.2, 1.9 * len(rows) + 1.0), layout="constrained")
    grid = fig.subplots(len(rows), 3, sharex=True, squeeze=False)
    for r, row in enumerate(rows):
        for j in range(3):
            ax = grid[r, j]
            c = _JOINT_COLORS[j]
            if row.true is not None and row.true_values is not None:
                _plot(ax, signals.t, row.true_values[:, j], f"{run}:{row.true}:{j + 1}", color=c,
                      linewidth=2.6, alpha=0.35, zorder=2)  # fmt: skip
            _plot(ax, signals.t, row.values[:, j], f"{run}:{row.signal}:{j + 1}", color=c,
                  linewidth=0.8, zorder=3)  # fmt: skip
            ax.set_title(f"({chr(ord('a') + r)}) {row.title}, joint {j + 1}", loc="left")
            if j == 0:
                ax.set_ylabel(row.ylabel)
            if r == len(rows) - 1:
                ax.set_xlabel("t (s)")
    handles = [
        Line2D([], [], color="#777777", linewidth=2.6, alpha=0.35, label="true / commanded"),
        Line2D([], [], color="#777777", linewidth=0.8, label="measured / produced"),
        *_joint_handles(None),
        *_mark_disturbance(grid.ravel(), disturbance_onset(contents)),
    ]
    fig.suptitle(
        "Measured vs true: what the controller was told and what the drives produced, "
        f"{_title(styles[run], signals)}"
    )
    _legend_below(fig, handles, ncols=3)
    return fig


def pick_place_of(contents: RecordingContents) -> tuple[PickPlace, float] | None:
    """The recording's pick_place reference and its settle tolerance (m), or None."""
    section = contents.scenario.get("trajectory") if isinstance(contents.scenario, dict) else None
    if not isinstance(section, dict) or section.get("kind") != "pick_place":
        return None
    try:
        return from_section(section), float(section.get("settle_tolerance", 2e-4))
    except (ValueError, TypeError):
        return None


def _speed(t: Array, p: Array) -> tuple[Array, Array]:
    """|v| (m/s) and |a| (m/s^2) of a sampled path by central differences."""
    if len(t) < 3:
        return np.zeros(len(t)), np.zeros(len(t))
    v = np.gradient(p, t, axis=0)
    a = np.gradient(v, t, axis=0)
    return np.linalg.norm(v, axis=-1), np.linalg.norm(a, axis=-1)


def pick_place_cycle(contents: RecordingContents) -> Figure:
    """A pick-and-place run's cycle: (a) the 3D path, desired dashed and each run's, the pick
    (circle) and place (square) points; (b) speed (m/s) and (c) acceleration (m/s^2), the
    reference's (exact, from the trajectory) and each run's (central differences of p),
    against the limits; (d) distance (m, log scale) from the pick or place point after each
    arrival until the reference leaves again (the dwell; 50 ms without one), against the
    settle tolerance."""
    found = pick_place_of(contents)
    if found is None:
        raise ValueError("the recording's reference is not a pick_place cycle")
    cycle, tolerance = found
    styles = _styles(contents)
    limits = cycle.limits.scaled(cycle.scale)
    fig = Figure(figsize=(11.0, 7.6), layout="constrained")
    grid = fig.add_gridspec(2, 2)
    ax3 = fig.add_subplot(grid[0, 0], projection="3d")
    ax_v, ax_a, ax_e = (fig.add_subplot(grid[i, j]) for i, j in ((0, 1), (1, 0), (1, 1)))
    runs = [r for r in contents.runs.values() if r.n]
    handles: list[Any] = [Line2D([], [], color=_DESIRED, linestyle="--", label="desired")]
    if runs:
        t = runs[0].t
        ref = cycle(t)
        (line,) = ax3.plot(*ref.p.T, color=_DESIRED, linestyle="--", linewidth=1.0, zorder=5)
        line.set_gid("reference:p_d:xyz")
        _plot(ax_v, t, np.linalg.norm(ref.pdot, axis=-1), "reference:speed:0", color=_DESIRED,
              linestyle="--")  # fmt: skip
        _plot(ax_a, t, np.linalg.norm(ref.pddot, axis=-1), "reference:acceleration:0",
              color=_DESIRED, linestyle="--")  # fmt: skip
    ax3.scatter(*cycle.pick, color="#222222", marker="o", s=30, zorder=6)
    ax3.scatter(*cycle.place, color="#222222", marker="s", s=30, zorder=6)
    schedule = cycle.schedule
    window = cycle.dwell if cycle.dwell > 0 else 0.05  # until the reference leaves
    for run in runs:
        color = styles[run.controller].color
        (line,) = ax3.plot(*run.p.T, color=color, linewidth=1.0)
        line.set_gid(f"{run.controller}:p:xyz")
        speed, acc = _speed(run.t, run.p)
        _plot(ax_v, run.t, speed, f"{run.controller}:speed:0", color=color)
        _plot(ax_a, run.t, acc, f"{run.controller}:acceleration:0", color=color)
        for k, (arrive, target) in enumerate(zip(schedule.arrivals, schedule.targets,
                                                 strict=True)):  # fmt: skip
            near = (run.t >= arrive - 1e-9) & (run.t <= arrive + window)
            if not near.any():
                continue
            error = np.maximum(np.linalg.norm(run.p[near] - target, axis=-1), 1e-9)
            marker = "-" if schedule.is_pick[k] else ":"
            _plot(ax_e, run.t[near] - arrive, error, f"{run.controller}:arrival{k}:0",
                  color=color, linestyle=marker)  # fmt: skip
        handles.append(Line2D([], [], color=color, label=_title(styles[run.controller], run)))
    for ax, limit in ((ax_v, limits.max_speed), (ax_a, limits.max_acceleration)):
        ax.axhline(limit, color="#aa0000", linewidth=0.8, linestyle="-.")
        ax.set_xlabel("t (s)")
    ax_v.set_ylabel("speed |v| (m/s)")
    ax_a.set_ylabel("acceleration |a| (m/s²)")
    ax_v.set_title(f"(b) speed; limit {limits.max_speed:g} m/s (dash-dot)")
    ax_a.set_title(f"(c) acceleration; limit {limits.max_acceleration:g} m/s² (dash-dot)")
    ax_e.axhline(tolerance, color="#aa0000", linewidth=0.8, linestyle="-.")
    ax_e.set_yscale("log")
    ax_e.set_xlabel("time since the reference arrived (s)")
    ax_e.set_ylabel("distance from the point (m)")
    ax_e.set_title(
        f"(d) {cycle.dwell * 1e3:g} ms dwell: pick (solid), place (dotted); "
        f"tolerance {tolerance * 1e3:g} mm"
    )
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    _equal_axes(ax3, np.vstack([cycle.pick, cycle.place, cycle.corners]))
    ax3.ticklabel_format(useOffset=False)
    ax3.locator_params(nbins=4)
    ax3.set_title("(a) path; pick (circle), place (square)")
    fig.suptitle(
        f"Pick and place: span {cycle.span * 1e3:g} mm, height {cycle.height * 1e3:g} mm, "
        f"cycle {schedule.cycle_time:.3f} s ({60 / schedule.cycle_time:.1f} picks/min)"
    )
    _legend_below(fig, handles, ncols=min(len(handles), 5))
    return fig


def _equal_axes(ax: Any, points: Array) -> None:
    """Equal scale on the three axes, centred on points (m): a flat path looks flat."""
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    half = 0.6 * float(np.ptp(points, axis=0).max())
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0), zoom=0.85)


def has_pick_place(contents: RecordingContents) -> bool:
    """Whether the recording's reference is a pick_place cycle."""
    return pick_place_of(contents) is not None


RECORDING_FIGURES: dict[str, RecordingFigure] = {
    "fig7": fig7,
    "fig8": fig8,
    "fig9": fig9,
    "fig9_all_joints": partial(fig9, joints=(1, 2, 3)),
    "path3d": path3d,
    "iae": iae_chart,
}
"""File stem -> figure of a recording, in the order they are written (every recording)."""

OPTIONAL_FIGURES: dict[str, tuple[RecordingFigure, Callable[[RecordingContents], bool]]] = {
    "measured": (measured_vs_true, has_measured),
    "cycle": (pick_place_cycle, has_pick_place),
}
"""File stem -> (figure, whether the recording has what it shows): written after
RECORDING_FIGURES, and only for the recordings it applies to (``measured``: not for a
recording of ideal sensing and drives, which would show the truth against itself)."""


def figure_names(contents: RecordingContents) -> list[str]:
    """The figures render_recording writes for contents by default, in order: every one of
    RECORDING_FIGURES, then those of OPTIONAL_FIGURES that apply to it."""
    return [
        *RECORDING_FIGURES,
        *(name for name, (_, applies) in OPTIONAL_FIGURES.items() if applies(contents)),
    ]


# --------------------------------------------------------------------------------------------
# Writing


def stage_figure(fig: Figure, path: Path, dpi: float | None = None) -> atomic.StagedFile:
    """Save fig (format from path's suffix) to a verified temporary file beside path, not yet
    renamed into place (delta_sim.runtime.atomic): commit it together with the other figures
    of the same set. Raises atomic.OutputError naming path and the cause."""
    path = Path(path)

    def write(tmp: Path) -> None:
        fig.savefig(
            tmp,
            dpi=dpi if dpi is not None else "figure",
            format=path.suffix.lstrip(".").lower(),
            metadata=_metadata(path),
        )

    return atomic.stage(path, write)


def save_figure(fig: Figure, path: Path, dpi: float | None = None) -> Path:
    """Save fig to path (format from its suffix), atomically: staged beside it, fsynced, then
    renamed into place, so an earlier figure survives a failed write (atomic.OutputError)."""
    atomic.commit([stage_figure(fig, path, dpi)])
    return Path(path)


def _metadata(path: Path) -> dict[str, Any] | None:
    """Reproducible files: no creation date in PDF/SVG (the same recording, the same bytes)."""
    suffix = path.suffix.lower()
    if suffix == ".pdf":
        return {"CreationDate": None}
    if suffix == ".svg":
        return {"Date": None}
    return None


def render_recording(
    contents: RecordingContents,
    out_dir: Path,
    fmt: Format = "png",
    only: Sequence[str] | None = None,
    dpi: float | None = None,
) -> list[Path]:
    """Write the figures of a recording to out_dir as <name>.<fmt>; returns their paths.

    only: names from RECORDING_FIGURES and OPTIONAL_FIGURES (default: figure_names(contents),
    every figure that applies); dpi: for png (default 150). Every figure is staged before any
    replaces an earlier one, so a failure leaves the earlier set whole. Raises ValueError for
    an unknown name or format or an optional figure the recording has nothing for (``measured``
    of ideal sensing and drives), OSError (atomic.OutputError for a figure) when out_dir cannot
    be written.
    """
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}: expected one of {', '.join(FORMATS)}")
    names = figure_names(contents) if only is None else list(only)
    known = [*RECORDING_FIGURES, *OPTIONAL_FIGURES]
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown figure {', '.join(unknown)}: expected one of {', '.join(known)}")
    inapplicable = [
        n for n in names if n in OPTIONAL_FIGURES and not OPTIONAL_FIGURES[n][1](contents)
    ]
    if inapplicable:
        raise ValueError(
            f"figure {', '.join(inapplicable)}: {contents.path} has no run with measured signals "
            "or produced torque (ideal sensing and drives)"
        )
    figures = {**RECORDING_FIGURES, **{n: f for n, (f, _) in OPTIONAL_FIGURES.items()}}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    staged: list[atomic.StagedFile] = []
    try:
        with rc_context(STYLE_RC):
            for name in names:
                fig = figures[name](contents)
                staged.append(stage_figure(fig, out_dir / f"{name}.{fmt}", dpi))
        atomic.commit(staged)  # every figure staged: the set is replaced at once
    except BaseException:
        for f in staged:
            f.discard()
        raise
    return [f.path for f in staged]


def plot_recording(
    path: Path,
    out_dir: Path,
    fmt: Format = "png",
    only: Sequence[str] | None = None,
    dpi: float | None = None,
) -> list[Path]:
    """read_recording(path), then render_recording: the figures from the file alone."""
    return render_recording(read_recording(path), out_dir, fmt, only, dpi)
