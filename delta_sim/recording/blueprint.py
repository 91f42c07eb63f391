"""The recording's default Rerun blueprint: the paper's Figs. 7-9 and what else a user checks.

Tabs: "Summary" (status and IAE of every run), "Fig. 7 joint motion" (q, qdot, qddot with the
reference, tau; one view per quantity and joint, every run), "Fig. 8 tracking" (per run: q
against q_d, and the error), "Fig. 9 gains" (scheduled K_P, K_I, K_D per joint), "3D" (robot
and paths per run), "Cartesian and loop closure", "Disturbance and saturation" (disturbance,
tau against tau_command and the actuator limit), and, only in a recording with runs whose
sensing or drives are not ideal, "Sensing and actuation" (q, qdot against what the controller
was told, the measurement error, tau against the torque produced). "Fig. 8 tracking" is open at
start.

Styling is done per view with overrides (Rerun 0.41 ``overrides=`` of a view), so one entity
can be drawn in the colour of its controller kind where runs are compared and in per-joint
colours where the joints of one run are; a view that shows one joint of a three-joint entity
hides the others with ``visible_series``. Rerun 0.41 plots have no dashed lines: desired
signals are drawn light and wide, underneath the measured ones. Each legend goes to the
corner where the plotted data leave the most room (computed from the data when given).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from delta_sim._types import Array
from delta_sim.recording.layout import (
    GROUPS,
    REFERENCE,
    TIMELINE,
    RunPlan,
    _entity_parts,
)
from delta_sim.recording.style import JOINT_RGB, LIMIT_RGB, RunStyle, run_styles, tint

__all__ = ["ViewData", "make_blueprint"]

_RGB = tuple[int, int, int]
_DESIRED_WIDTH = 4.0
_WIDTH = 1.5
_CORNERS = (
    rrb.Corner2D.RightBottom,
    rrb.Corner2D.RightTop,
    rrb.Corner2D.LeftTop,
    rrb.Corner2D.LeftBottom,
)
_LEGEND_ROWS_IN_A_QUARTER = 7
"""Legend entries that fit a plot a quarter of a 1080-pixel screen high (about 17 px each)."""
_UNITS = {"q": "rad", "qdot": "rad/s", "qddot": "rad/s²", "tau": "N·m"}
_SCREEN = (1920.0, 1000.0)
"""The viewport (px) the views are sized for: a 1080-pixel screen less the viewer's bars."""
_FOV_Y = math.radians(55.0)
"""Rerun's default vertical field of view of a 3D view."""
_FILL = 0.85
"""At most this fraction of a 3D view's width and height is taken by the swept points (the
geoms reach past the bodies' origins)."""
_GAIN_TITLES = {"kp": ("K_P", "1/s²"), "ki": ("K_I", "1/s³"), "kd": ("K_D", "1/s")}


@dataclass(frozen=True)
class ViewData:
    """What the blueprint needs beyond names: the plans, and (optional) data to place legends
    and frame the 3D views. series: entity path -> (t (n,), values (n, k)); points: (n, 3) a
    sample of what the robot and the paths sweep (m): every body's position at the display
    rate, p and p_d."""

    plans: Sequence[RunPlan]
    series: Mapping[str, tuple[Array, Array]]
    points: Array | None = None


@dataclass(frozen=True)
class _Entry:
    path: str
    names: list[str]
    colors: list[_RGB]
    widths: list[float]
    visible: list[bool] | None = None


def _entry(path: str, group: str, shown: Mapping[str, tuple[str, _RGB]], width: float) -> _Entry:
    """The entity group at path, showing only the scalars in shown (scalar name -> legend name
    and colour); the others are hidden and unnamed (Rerun merges unnamed series into one
    legend entry)."""
    columns = GROUPS[group]
    names = [shown[c][0] if c in shown else "" for c in columns]
    colors = [shown[c][1] if c in shown else (128, 128, 128) for c in columns]
    visible = None if len(shown) == len(columns) else [c in shown for c in columns]
    return _Entry(path, names, colors, [width] * len(columns), visible)


def _quiet_corner(
    entries: Sequence[_Entry], data: Mapping[str, tuple[Array, Array]]
) -> rrb.Corner2D:
    """The corner whose legend-sized box holds the fewest plotted points (RightBottom on ties
    or without data)."""
    curves = []
    for e in entries:
        if e.path not in data:
            continue
        t, values = data[e.path]
        values = values.reshape(len(t), -1)
        for i in range(values.shape[1]):
            if e.visible is None or e.visible[i]:
                step = max(1, len(t) // 400)
                curves.append((t[::step], values[::step, i]))
    if not curves:
        return _CORNERS[0]
    t = np.concatenate([c[0] for c in curves])
    y = np.concatenate([c[1] for c in curves])
    keep = np.isfinite(t) & np.isfinite(y)
    t, y = t[keep], y[keep]
    if len(t) == 0 or np.ptp(t) == 0:
        return _CORNERS[0]
    x = (t - t.min()) / np.ptp(t)
    span = np.ptp(y)
    v = (y - y.min()) / span if span > 0 else np.full_like(y, 0.5)
    entries_shown = len({n for e in entries for n in e.names if n})
    w, h = 0.3, min(0.9, 0.07 * entries_shown + 0.06)
    counts = [
        np.count_nonzero((x > 1 - w) & (v < h)),  # right bottom
        np.count_nonzero((x > 1 - w) & (v > 1 - h)),  # right top
        np.count_nonzero((x < w) & (v > 1 - h)),  # left top
        np.count_nonzero((x < w) & (v < h)),  # left bottom
    ]
    return _CORNERS[int(np.argmin(counts))]


def _series_view(
    name: str,
    entries: Sequence[_Entry],
    data: Mapping[str, tuple[Array, Array]],
    legend: bool = True,
) -> rrb.TimeSeriesView:
    if not entries:
        return rrb.TimeSeriesView(origin="/", contents=["- /**"], name=name)
    overrides = {
        f"/{e.path}": rr.SeriesLines(
            names=e.names, colors=e.colors, widths=e.widths, visible_series=e.visible
        )
        for e in entries
    }
    return rrb.TimeSeriesView(
        origin="/",
        contents=[f"+ /{e.path}" for e in entries],
        name=name,
        overrides=overrides,  # type: ignore[arg-type]
        plot_legend=rrb.PlotLegend(_quiet_corner(entries, data), visible=legend),
    )


def _title(style: RunStyle, plan: RunPlan, status: str, t_end: float | None) -> str:
    if status == "complete":
        return style.label
    at = f" at {t_end:.3f} s" if t_end is not None else ""
    return f"{style.label}: DIVERGED{at}"


def _default_plans(controllers: Sequence[str]) -> list[RunPlan]:
    """Plans as if every series were stored and the reference shared (no data given)."""
    parts = _entity_parts(controllers)
    plans = []
    for c in controllers:
        plan = RunPlan(c, parts[c], 1, shared_reference=True)
        plan.series = dict.fromkeys(
            ("joints", "tau_command", "gains", "disturbance/joint_torque", "cartesian"),
            np.zeros(0),
        )
        plans.append(plan)
    return plans


def make_blueprint(
    controllers: Sequence[str],
    fuzzy: Sequence[str] | None = None,
    *,
    scenario: Mapping[str, object] | None = None,
    data: ViewData | None = None,
    status: Mapping[str, tuple[str, float | None]] | None = None,
) -> rrb.Blueprint:
    """The default blueprint (see the module docstring).

    controllers: run names in scenario order; fuzzy: those whose gains are scheduled (default:
    the runs whose gains are stored as series, else names containing "fuzzy"); scenario: the
    scenario dict (for the paper's controller names and colours); data: the write plans and
    series (for which series exist, legend corners and the 3D framing); status: run -> (status,
    last instant) for titles.
    """
    scenario = scenario or {}
    styles = run_styles(list(controllers), scenario)
    plans = list(data.plans) if data is not None else _default_plans(controllers)
    series = data.series if data is not None else {}
    status = status or {}
    by_name = {p.controller: p for p in plans}
    order = [by_name[c] for c in controllers if c in by_name]
    titles = {
        p.controller: _title(styles[p.controller], p, *status.get(p.controller, ("complete", None)))
        for p in order
    }
    shown = [p for p in order if p.series]
    if fuzzy is None:
        fuzzy = [p.controller for p in shown if "gains" in p.series and data is not None]
        fuzzy = fuzzy or [c for c in controllers if "fuzzy" in c.lower()]
    gain_runs = [by_name[c] for c in fuzzy if c in by_name and by_name[c].series]

    def run_entry(
        p: RunPlan,
        group: str,
        columns: Sequence[str],
        names: Sequence[str] | None = None,
        colors: Sequence[_RGB] | None = None,
        width: float = _WIDTH,
    ) -> _Entry:
        """Scalars of a run's group, named after the run (or names) in its colour (or colors)."""
        style = styles[p.controller]
        names = names or [style.legend] * len(columns)
        colors = colors or [style.rgb] * len(columns)
        shown = {c: (n, rgb) for c, n, rgb in zip(columns, names, colors, strict=True)}
        return _entry(f"{p.entity}/{group}", group, shown, width)

    def desired_entries(
        plans_: Sequence[RunPlan],
        columns: Sequence[str],
        names: Sequence[str],
        colors: Sequence[_RGB],
    ) -> list[_Entry]:
        """The reference, once when shared, else once per run that has its own."""
        out = []
        shown = {c: (n, rgb) for c, n, rgb in zip(columns, names, colors, strict=True)}
        if any(p.shared_reference for p in plans_):
            out.append(_entry(f"{REFERENCE}/signals", "reference", shown, _DESIRED_WIDTH))
        for p in plans_:
            if not p.shared_reference and p.series:
                own = {
                    c: (f"{n} ({styles[p.controller].legend})", rgb)
                    for c, (n, rgb) in shown.items()
                }
                out.append(_entry(f"{p.entity}/reference", "reference", own, _DESIRED_WIDTH))
        return out

    light = [tint(c, 0.55) for c in JOINT_RGB]
    grey: _RGB = (200, 200, 200)
    joints = (1, 2, 3)

    compact = len(shown) + 2 <= _LEGEND_ROWS_IN_A_QUARTER
    # Fig. 7: one view per quantity and joint, every run (colour of its kind), reference under.
    fig7_views = []
    for sig in ("q", "qdot", "qddot", "tau"):
        for j in joints:
            entries = (
                []
                if sig == "tau"
                else desired_entries(shown, [f"{sig}_d {j}"], ["desired"], [grey])
            )
            entries += [run_entry(p, "joints", [f"{sig} {j}"]) for p in shown]
            # One legend per row (colours are those of the controller kinds throughout), or,
            # when it would not fit a quarter of the height, one full-height legend beside.
            fig7_views.append(
                _series_view(
                    f"{sig} {j} ({_UNITS[sig]})", entries, series, legend=j == 3 and compact
                )
            )
    fig7: rrb.Container = rrb.Grid(contents=fig7_views, grid_columns=3)
    if compact:
        fig7 = rrb.Grid(contents=fig7_views, grid_columns=3, name="Fig. 7 joint motion")
    else:
        entries = [
            *desired_entries(shown, ["q_d 1"], ["desired"], [grey]),
            *(run_entry(p, "joints", ["q 1"]) for p in shown),
        ]
        side = _series_view("legend (q 1, rad)", entries, series)
        fig7 = rrb.Horizontal(fig7, side, column_shares=[6, 1], name="Fig. 7 joint motion")

    # Fig. 8: per run, q against q_d (per-joint colours, desired light and wide) and e.
    columns = max(1, min(4, len(order)))
    fig8_views = []
    for start in range(0, max(len(order), 1), columns):
        block = order[start : start + columns]
        for p in block:
            entries = [
                *desired_entries(
                    [p], [f"q_d {j}" for j in joints], [f"q_d {j}" for j in joints], light
                ),
                run_entry(
                    p,
                    "joints",
                    [f"q {j}" for j in joints],
                    [f"q {j}" for j in joints],
                    list(JOINT_RGB),
                ),
            ]
            # No legend: the error view below has the same joint colours and its legend.
            fig8_views.append(
                _series_view(
                    f"{titles[p.controller]}: q and q_d (wide, light) (rad)",
                    entries if p.series else [],
                    series,
                    legend=False,
                )
            )
        for p in block:
            names = [f"e {j}" for j in joints]
            entries = [run_entry(p, "joints", names, names, list(JOINT_RGB))]
            fig8_views.append(
                _series_view(
                    f"{titles[p.controller]}: e = q_d - q (rad)",
                    entries if p.series else [],
                    series,
                )
            )
    fig8 = rrb.Grid(contents=fig8_views, grid_columns=columns, name="Fig. 8 tracking")

    # Fig. 9: the scheduled gains, one view per gain and joint.
    if gain_runs:
        fig9_views = []
        for gain in ("kp", "ki", "kd"):
            title, unit = _GAIN_TITLES[gain]
            for j in joints:
                entries = [run_entry(p, "gains", [f"{gain} {j}"]) for p in gain_runs]
                fig9_views.append(
                    _series_view(f"{title} {j} ({unit})", entries, series, legend=j == 3)
                )
        fig9: rrb.Container = rrb.Grid(contents=fig9_views, grid_columns=3, name="Fig. 9 gains")
    else:
        fig9 = rrb.Vertical(
            *_status_views(order, titles, "constant gains: "),
            name="Fig. 9 gains",
        )

    # 3D: one view per run, framed on what the robot sweeps; a grid as square as can be, so
    # each view is wider than high like the robot and its motion (a row of four tall views
    # left the robot a third of each).
    columns_3d = max(1, math.ceil(math.sqrt(len(order))))
    rows_3d = max(1, -(-len(order) // columns_3d))
    eye = _eye(
        data.points if data is not None else None,
        (_SCREEN[0] / columns_3d) / (_SCREEN[1] / rows_3d),
    )
    spatial_views = [
        rrb.Spatial3DView(
            origin="/",
            contents=[
                f"+ /{p.entity}/robot/**",
                f"+ /{p.entity}/path/**",
                *([f"+ /{REFERENCE}/path"] if p.shared_reference else []),
            ],
            name=titles[p.controller],
            eye_controls=eye,
        )
        for p in order
    ]
    spatial = rrb.Grid(contents=spatial_views, grid_columns=columns_3d, name="3D")

    # Cartesian and loop closure.
    axis_views = []
    for axis in "xyz":
        entries = [
            *desired_entries(shown, [f"p_d {axis}"], ["desired"], [grey]),
            *(run_entry(p, "cartesian", [f"p {axis}"]) for p in shown),
        ]
        axis_views.append(_series_view(f"p_{axis} (m)", entries, series, legend=axis == "z"))
    error = _series_view(
        "|p_d - p| (mm)",
        [run_entry(p, "cartesian", ["error_norm_mm"]) for p in shown],
        series,
        legend=False,
    )
    loop = _series_view(
        "loop closure (µm)",
        [run_entry(p, "cartesian", ["loop_closure_um"]) for p in shown],
        series,
    )
    cartesian = rrb.Vertical(
        rrb.Horizontal(*axis_views), rrb.Horizontal(error, loop), name="Cartesian and loop closure"
    )

    # Disturbance and saturation.
    rows: list[rrb.Container] = []
    disturbed = [p for p in shown if "disturbance/joint_torque" in p.series]
    if disturbed:
        rows.append(
            rrb.Horizontal(
                *(
                    _series_view(
                        f"disturbance at joint {j} (N·m)",
                        [
                            run_entry(p, "disturbance/joint_torque", [f"joint_torque {j}"])
                            for p in disturbed
                        ],
                        series,
                        legend=j == 3,
                    )
                    for j in joints
                )
            )
        )
    platform = []
    for group, what, unit in (
        ("disturbance/platform_force", "force", "N"),
        ("disturbance/platform_torque", "torque", "N·m"),
    ):
        runs = [p for p in shown if group in p.series]
        if runs:
            entries = [
                run_entry(
                    p,
                    group,
                    list(GROUPS[group]),
                    [f"{styles[p.controller].legend} {a}" for a in "xyz"],
                    [styles[p.controller].rgb] * 3,
                )
                for p in runs
            ]
            platform.append(
                _series_view(f"disturbance on the platform: {what} ({unit})", entries, series)
            )
    if platform:
        rows.append(rrb.Horizontal(*platform))
    saturation = []
    for j in joints:
        entries = []
        for p in shown:
            style = styles[p.controller]
            if "tau_command" in p.series:
                entries.append(
                    run_entry(
                        p,
                        "tau_command",
                        [f"tau_command {j}"],
                        [f"{style.legend} τ_command"],
                        [tint(style.rgb, 0.5)],
                        _DESIRED_WIDTH,
                    )
                )
            entries.append(run_entry(p, "joints", [f"tau {j}"], [f"{style.legend} τ"]))
        if "limits/torque" in series or data is None:
            entries.append(
                _Entry("limits/torque", ["+limit", "-limit"], [LIMIT_RGB] * 2, [1.0, 1.0])
            )
        saturated = any("tau_command" in p.series for p in shown)
        title = "applied and commanded" if saturated else "applied (= commanded: never saturated)"
        saturation.append(_series_view(f"τ {j} {title} (N·m)", entries, series, legend=j == 3))
    rows.append(rrb.Horizontal(*saturation))
    if not disturbed and not platform:
        rows.insert(0, rrb.Horizontal(*_status_views(order, titles, "no disturbance: ")))
    disturbance = rrb.Vertical(*rows, name="Disturbance and saturation")

    sensing = _sensing_tab(shown, run_entry, styles, series)

    summary = rrb.Horizontal(
        rrb.TextDocumentView(origin="/summary", name="runs, status and IAE"),
        rrb.Vertical(*_status_views(order, titles, "")),
        column_shares=[3, 2],
        name="Summary",
    )
    return rrb.Blueprint(
        rrb.Tabs(
            summary,
            fig7,
            fig8,
            fig9,
            spatial,
            cartesian,
            disturbance,
            *([sensing] if sensing is not None else []),
            active_tab=2,
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
    )


class _RunEntry(Protocol):
    """make_blueprint's run_entry: scalars of a run's group, named and coloured."""

    def __call__(
        self,
        p: RunPlan,
        group: str,
        columns: Sequence[str],
        names: Sequence[str] | None = ...,
        colors: Sequence[_RGB] | None = ...,
        width: float = ...,
    ) -> _Entry: ...


def _sensing_tab(
    shown: Sequence[RunPlan],
    run_entry: _RunEntry,
    styles: Mapping[str, RunStyle],
    series: Mapping[str, tuple[Array, Array]],
) -> rrb.Container | None:
    """The "Sensing and actuation" tab: what the controller was told against the truth, and
    the torque the drives produced against the one commanded; one view per quantity and joint,
    every run that has them (true or commanded light and wide beneath, measured or produced in
    the run's colour). Rows: q and q_meas (rad), q_meas - q (rad: the encoder's and the delay's
    error, too small to see beside q), qdot and qdot_meas (rad/s), tau and tau_produced (N·m).
    None when no run has any (ideal sensing and drives: the blueprint is as before)."""
    measured = [p for p in shown if "measured" in p.series]
    produced = [p for p in shown if "tau_produced" in p.series]
    if not measured and not produced:
        return None
    joints = (1, 2, 3)

    def against(
        runs: Sequence[RunPlan], true: tuple[str, str], told: tuple[str, str], j: int
    ) -> list[_Entry]:
        """Per run: the true signal (group, name) light and wide, the told one over it."""
        out = []
        for p in runs:
            style = styles[p.controller]
            (t_group, t_name), (m_group, m_name) = true, told
            out.append(run_entry(p, t_group, [f"{t_name} {j}"], [f"{style.legend} {t_name}"],
                                 [tint(style.rgb, 0.55)], _DESIRED_WIDTH))  # fmt: skip
            out.append(run_entry(p, m_group, [f"{m_name} {j}"], [f"{style.legend} {m_name}"]))
        return out

    rows: list[rrb.Container] = []

    def row(title: str, entries_of: Callable[[int], list[_Entry]], legend: bool = True) -> None:
        """One view per joint; the legend (if any) on joint 3's."""
        rows.append(
            rrb.Horizontal(
                *(
                    _series_view(title.format(j=j), entries_of(j), series, legend and j == 3)
                    for j in joints
                )
            )
        )

    # Two entries per run: past a quarter's worth of rows the legend would hide the data, and
    # the error row's legend (one entry per run, the same colours) says which run is which.
    fits = 2 * len(measured) <= _LEGEND_ROWS_IN_A_QUARTER
    if measured:
        row(
            "q {j} true (wide, light) and measured (rad)",
            lambda j: against(measured, ("joints", "q"), ("measured", "q_meas"), j),
            fits,
        )
        row(
            "q_meas {j} - q {j}: measurement error (rad)",
            lambda j: [run_entry(p, "measured", [f"q_meas_error {j}"]) for p in measured],
        )
        row(
            "qdot {j} true (wide, light) and measured (rad/s)",
            lambda j: against(measured, ("joints", "qdot"), ("measured", "qdot_meas"), j),
            fits,
        )
    if produced:
        row(
            "τ {j} commanded (wide, light) and produced by the drive (N·m)",
            lambda j: against(produced, ("joints", "tau"), ("tau_produced", "tau_produced"), j),
            2 * len(produced) <= _LEGEND_ROWS_IN_A_QUARTER or not measured,
        )
    return rrb.Vertical(*rows, name="Sensing and actuation")


def _status_views(
    plans: Sequence[RunPlan], titles: Mapping[str, str], prefix: str
) -> list[rrb.TextDocumentView]:
    """One text view per run (a text view shows one document): status, message, constants."""
    return [
        rrb.TextDocumentView(origin=f"/{p.entity}/status", name=f"{prefix}{titles[p.controller]}")
        for p in plans
    ]


def _eye(points: Array | None, aspect: float = 1.0) -> rrb.EyeControls3D | None:
    """An orbital eye on points (m, (n, 3)): looking at the centre of their box, from the front
    and a little above, z up, as close as lets every point fill at most _FILL of the view's
    width and height (a pinhole of Rerun's default 55-degree vertical field of view, for a
    view of width/height aspect). None without finite points."""
    if points is None:
        return None
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        return None
    centre = (pts.min(axis=0) + pts.max(axis=0)) / 2
    back = np.array([0.9, -1.6, 0.7])
    back /= np.linalg.norm(back)  # from the centre towards the eye
    forward = -back
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half_y = math.tan(_FOV_Y / 2) * _FILL
    half_x = half_y * max(aspect, 0.2)
    for _ in range(4):  # the box's centre projects off the middle: recentre, refit
        rel = pts - centre
        # The eye at centre + d back sees a point at depth d + rel.forward; it is in view when
        # its offsets along up and right are within half_y and half_x of that depth.
        depth = rel @ forward
        need = np.maximum(np.abs(rel @ up) / half_y, np.abs(rel @ right) / half_x)
        distance = max(float(np.max(need - depth)), 1e-3)
        x = (rel @ right) / (distance + depth)
        y = (rel @ up) / (distance + depth)
        shift = (x.max() + x.min()) / 2 * right + (y.max() + y.min()) / 2 * up
        centre = centre + distance * shift
    position = centre + distance * back
    return rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital,
        position=position.tolist(),
        look_target=centre.tolist(),
        eye_up=[0.0, 0.0, 1.0],
    )
