"""Figures of a study, rendered with matplotlib from its output files alone (nothing re-run).

A study's Parquet table holds its runs, the summary JSON beside it says what kind of study it
was and holds the paired comparisons (delta_sim.study.report), and a tuning study's Optuna
journal holds its trials. One set of figures per kind, each figure a function of what
:func:`read_study_output` returns:

- Monte Carlo (`random`), ``iae_distribution``: (a) the IAE sum (Eq. 36, rad s) of each
  controller's complete runs as a box plot (median, quartiles, whiskers to the farthest run
  within 1.5 IQR, the runs beyond as points), (b) every pair of controllers compared on the
  same samples: the mean of IAE_b - IAE_a (rad s) with its 95 % bootstrap interval, as the
  summary's `paired` entries give them (negative: b has the lower error);
- sweep (`grid`), ``iae_sweep``: the IAE sum against the first swept value, one line per
  controller through its complete runs; a run that diverged is a cross at its value and the IAE
  it had gathered when it stopped, labelled with that time (the IAE of a cut run is not
  comparable with the others'). One panel per combination of the other swept values;
- tuning (`tune`), per tuning group, ``tuning_history_<group>`` and
  ``tuning_importances_<group>``: Optuna's optimisation history and parameter importances
  (optuna.visualization.matplotlib, fANOVA) of the Optuna study in ``<study>.optuna.journal``.

A workspace analysis writes its own figures (delta_sim.workspace.plots), and a suite's report
(`report: table4`) is printed, not drawn. Files are written like a recording's figures
(delta_sim.recording.figures: staged, then renamed together), in the controllers' colours.
"""

from __future__ import annotations

import itertools
import json
import math
import textwrap
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from delta_sim.recording.style import RunStyle, run_styles

__all__ = [
    "FIGURE_NAMES",
    "STUDY_FIGURES",
    "StudyOutput",
    "StudyOutputError",
    "feasible_limits",
    "find_study_outputs",
    "iae_distribution",
    "iae_sweep",
    "read_study_output",
    "render_study",
    "tuning_figures",
]

Row = dict[str, Any]


class StudyOutputError(Exception):
    """A study's output files that cannot be read or drawn, with a message meant for the user."""


@dataclass(frozen=True)
class StudyOutput:
    """A study's output as read back: its name and kind (grid, random, tune), the Parquet's
    rows (one per run), the summary JSON, the Parquet's own metadata (the base scenario, for
    the controllers' names and colours) and where the Parquet is."""

    name: str
    kind: str
    rows: list[Row]
    summary: dict[str, Any]
    metadata: dict[str, Any]
    parquet_path: Path

    @property
    def journal_path(self) -> Path:
        """The Optuna journal of a tuning study, beside its Parquet."""
        return self.parquet_path.with_name(f"{self.name}.optuna.journal")

    def controllers(self) -> list[str]:
        """The controllers in the scenario's order (the summary's), then any other."""
        names = dict.fromkeys(self.summary.get("per_controller", {}))
        names.update(dict.fromkeys(r["controller"] for r in self.rows))
        return list(names)

    def styles(self) -> dict[str, RunStyle]:
        return run_styles(self.controllers(), self.metadata.get("base_scenario") or {})


def _summary_path(parquet: Path) -> Path:
    return parquet.with_name(f"{parquet.stem}.summary.json")


def read_study_output(path: Path) -> StudyOutput:
    """The study whose Parquet is `path` (its summary beside it). StudyOutputError naming the
    file for a missing or unreadable file, a suite's report or a table that is no study's."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise StudyOutputError(f"{path}: no such file")
    summary_path = _summary_path(path)
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as exc:
        raise StudyOutputError(f"{path}: not a readable Parquet file ({exc})") from None
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StudyOutputError(
            f"{path}: no {summary_path.name} beside it (a study writes both together: rerun "
            "the same `study` command with the same --out to write them again)"
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StudyOutputError(f"{summary_path}: not a readable summary ({exc})") from None
    if not isinstance(summary, dict):
        raise StudyOutputError(f"{summary_path}: not the summary of a study")
    if summary.get("report") is not None and "kind" not in summary:
        raise StudyOutputError(
            f"{path}: the report of suite {summary.get('suite', '?')!r}, not a study: its "
            "figures are its studies' (plot each study's Parquet, or the folder)"
        )
    kind = summary.get("kind")
    if kind not in STUDY_FIGURES or "study" not in summary:
        raise StudyOutputError(f"{summary_path}: not the summary of a study (no study kind)")
    meta = (table.schema.metadata or {}).get(b"delta_sim")
    metadata = json.loads(meta) if meta else {}
    rows = table.to_pylist()
    if rows and not {"controller", "status", "iae_total_rad"} <= set(rows[0]):
        raise StudyOutputError(f"{path}: not a study's table (no controller, status, IAE)")
    return StudyOutput(str(summary["study"]), str(kind), rows, summary, metadata, path)


def find_study_outputs(folder: Path) -> list[Path]:
    """The Parquet files of the studies in folder (each with its summary beside it, suites'
    reports left out), by name. StudyOutputError when there is none, saying what the folder
    holds instead (a workspace analysis)."""
    folder = Path(folder)
    found = []
    for parquet in sorted(folder.glob("*.parquet")):
        try:
            summary = json.loads(_summary_path(parquet).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            continue
        if isinstance(summary, dict) and summary.get("kind") in STUDY_FIGURES:
            found.append(parquet)
    if found:
        return found
    if (folder / "workspace.json").is_file():
        raise StudyOutputError(
            f"{folder} is the output of `workspace`, which wrote its figures there already "
            "(slices_*.png); plot takes a recording, a study's Parquet or a folder of studies"
        )
    raise StudyOutputError(
        f"{folder}: no study output in it (<study>.parquet with <study>.summary.json)"
    )


# --------------------------------------------------------------------------------------------
# Monte Carlo


def _complete_iae(out: StudyOutput, name: str) -> list[float]:
    return [
        float(r["iae_total_rad"])
        for r in out.rows
        if r["controller"] == name and r["status"] == "complete" and r.get("group") != "baseline"
    ]


def iae_distribution(out: StudyOutput) -> Figure:
    """(a) The IAE sum (rad s) of each controller's complete runs, box plots in the scenario's
    order; (b) the paired differences IAE_b - IAE_a (rad s), mean and 95 % bootstrap interval,
    of every pair the summary compares."""
    styles = out.styles()
    names = [n for n in out.controllers() if _complete_iae(out, n)]
    paired = [p for p in out.summary.get("paired", []) if p.get("n")]
    fig = Figure(figsize=(10.0, max(3.4, 0.5 * len(paired) + 1.6)), layout="constrained")
    box_ax, pair_ax = fig.subplots(1, 2, width_ratios=(1.0, 1.15))
    data = [_complete_iae(out, n) for n in names]
    boxes = box_ax.boxplot(
        data,
        patch_artist=True,
        widths=0.6,
        medianprops={"color": "#222222", "linewidth": 1.4},
        flierprops={"marker": ".", "markersize": 4, "markeredgecolor": "#555555"},
    )
    for name, patch, median in zip(names, boxes["boxes"], boxes["medians"], strict=True):
        patch.set_facecolor(styles[name].color)
        patch.set_alpha(0.75)
        median.set_gid(f"{name}:median")
    counts = {n: sum(r["controller"] == n for r in out.rows) for n in names}
    box_ax.set_xticks(
        range(1, len(names) + 1),
        [f"{styles[n].label}\n{len(d)}/{counts[n]}" for n, d in zip(names, data, strict=True)],
    )
    box_ax.set_ylabel("IAE sum over the joints (rad s)")
    box_ax.set_title("(a) IAE sum of the complete runs (complete/all)", loc="left")
    box_ax.grid(axis="x", visible=False)
    y = np.arange(len(paired))[::-1]
    for k, p in zip(y, paired, strict=True):
        colour = styles[p["b"]].color if p["b"] in styles else "#333333"
        mean, low, high = p["mean_diff"], p["ci_low"], p["ci_high"]
        container = pair_ax.errorbar(
            [mean],
            [k],
            xerr=[[mean - low], [high - mean]],
            fmt="o",
            color=colour,
            capsize=3,
            markersize=5,
        )
        container.lines[0].set_gid(f"{p['b']}-{p['a']}:mean_diff")
        container.lines[2][0].set_gid(f"{p['b']}-{p['a']}:ci")
    pair_ax.axvline(0.0, color="#555555", linewidth=0.9, linestyle=":")
    labels = [f"{_label(styles, p['b'])} - {_label(styles, p['a'])}" for p in paired]
    pair_ax.set_yticks(y, labels)
    pair_ax.set_xlabel("mean difference B - A (rad s); negative: B has the lower IAE")
    pair_ax.set_title("(b) B - A on the same samples, 95 % bootstrap interval", loc="left")
    pair_ax.grid(axis="y", visible=False)
    samples = len({r.get("variant") for r in out.rows})
    fig.suptitle(
        f"study {out.name}: IAE sum (Eq. 36) on {samples} samples, per controller and paired"
    )
    return fig


def _label(styles: dict[str, RunStyle], name: str) -> str:
    return styles[name].label if name in styles else name


# --------------------------------------------------------------------------------------------
# Sweeps


def _grid_paths(out: StudyOutput) -> list[str]:
    points = out.summary.get("grid") or []
    return list(points[0]["values"]) if points else []


def _numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def _key(value: Any) -> str:
    return json.dumps(value, sort_keys=True)


def _short(value: Any) -> str:
    """A swept value as a panel title or tick shows it: 4 significant digits, a mapping as
    its values only (``filtered 150 2``), a list compactly."""
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, dict):  # the values set (a section's unset fields are None)
        return ", ".join(f"{k} {_short(v)}" for k, v in value.items() if v is not None)
    return json.dumps(value) if isinstance(value, list) else str(value)


_DASHES: tuple[Literal["-", "--", ":", "-."], ...] = ("-", "--", ":", "-.")
"""Line styles of a sweep's further swept fields (iae_sweep)."""


def iae_sweep(out: StudyOutput) -> Figure:
    """The IAE sum (rad s) against the first swept field, per controller: complete runs joined
    by a line, diverged runs a cross at the IAE they had when they stopped, labelled with the
    time (s); one panel per value of the second swept field and, with three or more, the
    further fields as line styles where they make at most four combinations (else panels
    too)."""
    styles = out.styles()
    paths = _grid_paths(out)
    if not paths:
        raise StudyOutputError(f"{out.parquet_path}: the summary of sweep {out.name} has no grid")
    x_path, others = paths[0], paths[1:]
    xs = list(dict.fromkeys(_key(p["values"][x_path]) for p in out.summary["grid"]))
    x_values = [json.loads(k) for k in xs]
    numeric = _numeric(x_values)
    position = {
        k: float(v) if numeric else float(i)
        for i, (k, v) in enumerate(zip(xs, x_values, strict=True))
    }
    dashed = others[1:]
    kinds = list(dict.fromkeys(_key([r.get(p) for p in dashed]) for r in out.rows))
    if not dashed or len(kinds) > len(_DASHES):
        dashed, kinds = [], [_key([])]
    others = others[: len(others) - len(dashed)]
    dash = {k: _DASHES[i] for i, k in enumerate(kinds)}
    panels = list(dict.fromkeys(_key([r.get(p) for p in others]) for r in out.rows))
    ncols = min(3, len(panels))
    nrows = math.ceil(len(panels) / ncols)
    fig = Figure(figsize=(max(7.2, 3.6 * ncols + 1.4), 3.6 * nrows + 1.0), layout="constrained")
    grid = fig.subplots(nrows, ncols, squeeze=False, sharey=True)
    for i, panel in enumerate(panels):
        ax: Axes = grid[i // ncols, i % ncols]
        fixed = json.loads(panel)
        mine = [r for r in out.rows if _key([r.get(p) for p in others]) == panel]
        for (index, name), kind in itertools.product(enumerate(out.controllers()), kinds):
            runs = sorted(
                (
                    r for r in mine
                    if r["controller"] == name and _key([r.get(p) for p in dashed]) == kind
                ),
                key=lambda r: position[_key(r.get(x_path))],
            )  # fmt: skip
            complete = [r for r in runs if r["status"] == "complete"]
            (line,) = ax.plot(
                [position[_key(r.get(x_path))] for r in complete],
                [r["iae_total_rad"] for r in complete],
                marker="o",
                markersize=3.5,
                color=styles[name].color,
                linestyle=dash[kind],
            )
            line.set_gid(f"{name}:complete" if not dashed else f"{name}:{kind}:complete")
            diverged = [r for r in runs if r["status"] == "diverged"]
            if diverged:
                dx = [position[_key(r.get(x_path))] for r in diverged]
                dy = [r["iae_total_rad"] for r in diverged]
                (cross,) = ax.plot(
                    dx, dy, linestyle="none", marker="x", markersize=7, color=styles[name].color
                )
                cross.set_gid(f"{name}:diverged")
                for r, x, yv in zip(diverged, dx, dy, strict=True):
                    ax.annotate(
                        f"{r['duration_s']:.2f} s",
                        (x, yv),
                        xytext=(5, 9 * index - 4),  # one line per controller, in order
                        textcoords="offset points",
                        fontsize=7,
                        color=styles[name].color,
                    )
        if not numeric:
            ax.set_xticks(list(position.values()), [_short(v) for v in x_values])
        ax.set_xlabel(x_path)
        if i % ncols == 0:
            ax.set_ylabel("IAE sum over the joints (rad s)")
        if others:  # the last part of each path: the panels are narrow
            title = ", ".join(
                f"{p.rsplit('.', 1)[-1]} = {_short(v)}" for p, v in zip(others, fixed, strict=True)
            )
            ax.set_title("\n".join(textwrap.wrap(title, 48)), loc="left", fontsize=8)
    for k in range(len(panels), nrows * ncols):
        grid[k // ncols, k % ncols].set_visible(False)
    handles = [
        Line2D([], [], color=styles[n].color, marker="o", label=styles[n].label)
        for n in out.controllers()
    ]
    if dashed:
        handles += [
            Line2D([], [], color="#555555", linestyle=dash[k], label=", ".join(
                f"{p.rsplit('.', 1)[-1]} = {_short(v)}"
                for p, v in zip(dashed, json.loads(k), strict=True)
            ))
            for k in kinds
        ]  # fmt: skip
    if any(r["status"] == "diverged" for r in out.rows):
        handles.append(
            Line2D(
                [],
                [],
                color="#555555",
                marker="x",
                linestyle="none",
                label="diverged: IAE when it stopped, at the time given",
            )
        )
    fig.legend(
        handles=handles, loc="outside lower center", ncols=min(len(handles), 3), frameon=False
    )
    fig.suptitle(f"study {out.name}: IAE sum against {x_path}")
    return fig


# --------------------------------------------------------------------------------------------
# Tuning


def _optuna_studies(out: StudyOutput) -> Iterator[tuple[str, Any]]:
    """(group, Optuna study) of every tuning group in the study's journal, read only."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    journal = out.journal_path
    if not journal.is_file():
        raise StudyOutputError(
            f"{out.parquet_path}: no {journal.name} beside it (the trials of tuning study "
            f"{out.name} live there)"
        )
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = JournalStorage(JournalFileBackend(str(journal)))
    prefix = f"{out.name}."
    names = sorted(s.study_name for s in storage.get_all_studies())
    groups = out.summary.get("tuning", {}).get("groups", {})
    for group in groups or [n[len(prefix) :] for n in names if n.startswith(prefix)]:
        if prefix + group not in names:
            raise StudyOutputError(f"{journal}: no Optuna study {prefix + group!r} in it")
        yield group, optuna.load_study(study_name=prefix + group, storage=storage)


def _laid_out(ax: Axes, title: str, size: tuple[float, float]) -> Figure:
    """The figure an Optuna plot drew ax on, at size (inches), titled in place of Optuna's
    own title and laid out so that long parameter names fit."""
    fig = ax.figure
    assert isinstance(fig, Figure)
    for loc in ("left", "center", "right"):
        ax.set_title("", loc=loc)
    ax.set_title(title, loc="left")
    fig.set_size_inches(*size)
    fig.tight_layout()
    return fig


def feasible_limits(scored: Sequence[tuple[float, bool]]) -> tuple[float, float] | None:
    """y limits of a tuning history that show the trials without diverged runs: their range
    with 8 % margins, or None when there is nothing to leave out (scored: (objective,
    diverged) per trial). A diverged trial's objective is a penalty (about 100 rad s) that
    would squeeze every other trial onto the axis."""
    feasible = [v for v, bad in scored if not bad]
    if not feasible or len(feasible) == len(scored):
        return None
    lo, hi = min(feasible), max(feasible)
    pad = 0.08 * (hi - lo) if hi > lo else 0.08 * max(abs(hi), 1e-12)
    return lo - pad, hi + pad


def tuning_figures(out: StudyOutput) -> list[tuple[str, Figure]]:
    """Per tuning group: Optuna's optimisation history (each finished trial's objective and
    the best so far) and its parameter importances (fANOVA; needs two complete trials, else
    the figure says so), as (file stem, figure). The figures are pyplot's (Optuna draws with
    pyplot): save them, then close them (render_study does both)."""
    import optuna
    from optuna.visualization import matplotlib as vis

    from delta_sim.study.tuning import diverged_constraint  # imports optuna: only here

    figures = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        for group, ostudy in _optuna_studies(out):
            label = ostudy.metric_names[0] if ostudy.metric_names else "objective"
            ax = vis.plot_optimization_history(ostudy, target_name=label)
            ax.set_xlabel("trial")
            ax.legend(loc="best")
            trials = ostudy.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
            scored = [(float(t.value), diverged_constraint(t) > 0) for t in trials]
            limits = feasible_limits(scored)
            if limits is not None:  # the penalties of diverged trials would flatten the rest
                ax.set_ylim(*limits)
                off = sum(bad for _, bad in scored)
                ax.text(
                    0.01, 0.98, f"{off} trial(s) with diverged runs: penalty values above the axis",
                    transform=ax.transAxes, va="top", fontsize=8,
                )  # fmt: skip
            title = f"tuning {group}: optimisation history"
            figures.append((f"tuning_history_{group}", _laid_out(ax, title, (7.2, 4.2))))
            complete = ostudy.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
            if len(complete) >= 2:
                ax = vis.plot_param_importances(ostudy)
                size = (8.0, 0.7 * len(ostudy.best_params) + 2.0)
                title = f"tuning {group}: parameter importances (fANOVA)"
                figures.append((f"tuning_importances_{group}", _laid_out(ax, title, size)))
            else:
                fig = Figure(figsize=(6.0, 2.0))
                fig.text(
                    0.5,
                    0.5,
                    f"{len(complete)} complete trial(s): importances need two",
                    ha="center",
                    va="center",
                )
                figures.append((f"tuning_importances_{group}", fig))
    return figures


STUDY_FIGURES: dict[str, Callable[[StudyOutput], list[tuple[str, Figure]]]] = {
    "random": lambda out: [("iae_distribution", iae_distribution(out))],
    "grid": lambda out: [("iae_sweep", iae_sweep(out))],
    "tune": tuning_figures,
}
"""Study kind -> its figures as (file stem, figure)."""

FIGURE_NAMES = ("iae_distribution", "iae_sweep", "tuning_history", "tuning_importances")
"""What `--only` may name: the file stems, without a tuning group's suffix."""


def render_study(
    out: StudyOutput,
    out_dir: Path,
    fmt: str = "png",
    only: Sequence[str] | None = None,
    dpi: float | None = None,
) -> list[Path]:
    """Write the figures of a study to out_dir as <name>.<fmt>; returns their paths.

    only: names of FIGURE_NAMES (default all of the study's kind); dpi: for png (default
    150). Every figure is staged before any replaces an earlier one. Raises ValueError for an
    unknown name or format, StudyOutputError for a study that cannot be drawn, OSError
    (atomic.OutputError for a figure) when out_dir cannot be written."""
    import matplotlib.pyplot as plt

    from delta_sim.recording.figures import FORMATS, STYLE_RC, stage_figure
    from delta_sim.runtime import atomic

    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}: expected one of {', '.join(FORMATS)}")
    unknown = [n for n in only or () if n not in FIGURE_NAMES]
    if unknown:
        raise ValueError(
            f"unknown study figure {', '.join(unknown)}: expected one of {', '.join(FIGURE_NAMES)}"
        )
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    staged: list[atomic.StagedFile] = []
    try:
        with rc_context(STYLE_RC):  # also undoes the style Optuna's figures set (ggplot)
            for stem, fig in STUDY_FIGURES[out.kind](out):
                try:
                    if only is None or any(stem == n or stem.startswith(n + "_") for n in only):
                        staged.append(stage_figure(fig, out_dir / f"{stem}.{fmt}", dpi))
                finally:
                    plt.close(fig)  # Optuna's are pyplot figures; closing a Figure is a no-op
        atomic.commit(staged)
    except BaseException:
        for f in staged:
            f.discard()
        raise
    return [f.path for f in staged]
