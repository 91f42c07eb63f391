"""The recording's default Rerun blueprint, laid out like the paper's Figs. 7-9."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import rerun.blueprint as rrb

from delta_sim.recording.layout import _AXES, _GAIN_NAMES, TIMELINE, _entity_parts

__all__ = ["make_blueprint"]

_FIG7_QUANTITIES = (("q", "rad"), ("qdot", "rad/s"), ("qddot", "rad/s²"), ("tau", "N·m"))


def _series_view(name: str, entities: Iterable[str]) -> rrb.TimeSeriesView:
    contents = [f"+ /{path}" for path in entities]
    return rrb.TimeSeriesView(origin="/", contents=contents or ["- /**"], name=name)


def make_blueprint(
    controllers: Sequence[str],
    fuzzy: Sequence[str] | None = None,
) -> rrb.Blueprint:
    """The default blueprint, laid out like the paper's figures.

    controllers: run names in order; fuzzy: those whose gains are scheduled (default: names
    containing "fuzzy"; when there are none, the gains tab shows every run). Tabs: "Fig. 7
    joint motion" (q, qdot, qddot, tau: one view per quantity and joint, all runs), "Fig. 8
    tracking" (per run: q and q_d per joint, and the joint errors), "Fig. 9 gains" (Kp, Ki, Kd
    per joint), "3D" (one Spatial3DView per run: robot and paths), "Cartesian and loop
    closure".
    """
    parts = _entity_parts(controllers)
    if fuzzy is None:
        fuzzy = [c for c in controllers if "fuzzy" in c.lower()]
    gain_runs = [parts[c] for c in (fuzzy or controllers)]
    runs = [parts[c] for c in controllers]
    joints = (1, 2, 3)

    fig7 = rrb.Grid(
        contents=[
            _series_view(f"{sig} {j} ({unit})", (f"runs/{r}/joint_{j}/{sig}" for r in runs))
            for sig, unit in _FIG7_QUANTITIES
            for j in joints
        ],
        grid_columns=3,
        name="Fig. 7 joint motion",
    )
    fig8 = rrb.Horizontal(
        contents=[
            rrb.Vertical(
                contents=[
                    *(
                        _series_view(
                            f"{c}: q {j}, q_d {j} (rad)",
                            (f"runs/{parts[c]}/joint_{j}/q", f"runs/{parts[c]}/joint_{j}/q_d"),
                        )
                        for j in joints
                    ),
                    _series_view(
                        f"{c}: e = q_d - q (rad)", (f"runs/{parts[c]}/joint_{j}/e" for j in joints)
                    ),
                ],
                name=c,
            )
            for c in controllers
        ],
        name="Fig. 8 tracking",
    )
    fig9 = rrb.Grid(
        contents=[
            _series_view(
                f"{gain.capitalize()} {j}", (f"runs/{r}/joint_{j}/{gain}" for r in gain_runs)
            )
            for gain in _GAIN_NAMES
            for j in joints
        ],
        grid_columns=3,
        name="Fig. 9 gains",
    )
    spatial = rrb.Horizontal(
        contents=[
            rrb.Spatial3DView(
                origin="/",
                contents=[f"+ /runs/{parts[c]}/robot/**", f"+ /runs/{parts[c]}/path/**"],
                name=f"{c}: robot and paths",
            )
            for c in controllers
        ],
        name="3D",
    )
    cartesian = rrb.Grid(
        contents=[
            *(
                _series_view(
                    f"p_{a}, p_d_{a} (m)",
                    (f"runs/{r}/cartesian/{a}/{s}" for r in runs for s in ("p", "p_d")),
                )
                for a in _AXES
            ),
            _series_view("|p_d - p| (m)", (f"runs/{r}/cartesian/error_norm" for r in runs)),
            _series_view("loop closure (m)", (f"runs/{r}/loop_closure" for r in runs)),
        ],
        grid_columns=3,
        name="Cartesian and loop closure",
    )
    return rrb.Blueprint(
        rrb.Tabs(fig7, fig8, fig9, spatial, cartesian, active_tab=0),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=False,
    )
