"""The fastest pick-and-place cycle each controller holds, checked: feasible and tight.

A cycle-time study (studies/cycle_time/*.yaml) tunes `trajectory.scale` of a pick_place
scenario per controller (mode `each`) with the objective `min_cycle_time`
(delta_sim.study.objectives): the shortest cycle whose run completes, settles within the
accuracy at every pick and place before the dwell ends and never commands the torque limit.
The suite (`report: cycle_time`) then checks each answer: it runs the best trial's cycle again
(feasible: it meets every constraint), then the cycle 5 % shorter; while that one holds too it
becomes the answer and the next 5 % is tried (at most MAX_STEPS times: a sampler's best trial
of a few is seldom within 5 % of the edge), so the answer ends tight: a cycle 5 % shorter
breaks a constraint, run and named. One row per controller and payload: the datasheet table.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from matplotlib import rc_context
from matplotlib.figure import Figure

from delta_sim.experiment.runner import Controller, run
from delta_sim.experiment.scenario import Scenario, cycle_spec_of, parse_scenario
from delta_sim.experiment.schema import PickPlaceTrajectory
from delta_sim.sim.closed_loop import simulate_batch
from delta_sim.sim.metrics import metrics_of
from delta_sim.study.objectives import cycle_problem
from delta_sim.study.spec import Study
from delta_sim.study.tasks import Row

__all__ = [
    "FASTER",
    "CycleAnswer",
    "answers",
    "check_answer",
    "cycle_figure",
    "faster_scale",
    "fastest_cycle",
    "format_answers",
    "payload_of",
    "write_cycle_figure",
]

FASTER = 0.95
"""The tightness check runs the cycle at this fraction of the answer's cycle time."""

MAX_STEPS = 12
"""At most this many 5 % steps below the best trial (0.95^12 = 0.54 of its cycle time)."""

SCALE = "trajectory.scale"


@dataclass(frozen=True)
class CycleAnswer:
    """One controller's answer at one payload (kg). tuned_scale: the best trial's
    trajectory.scale (None: no trial was feasible); steps: the 5 % steps taken below it, each
    run and holding; scale, cycle_time_s, picks_per_minute: the answer's; problem: the
    constraint its rerun breaks (None: feasible); faster_scale and faster_problem: the scale of
    a cycle FASTER times as long and the constraint it breaks (None: it does not after
    MAX_STEPS steps, the answer is not tight)."""

    study: str
    controller: str
    kind: str
    payload_kg: float
    trials: int
    tuned_scale: float | None
    steps: int
    scale: float | None
    cycle_time_s: float | None
    picks_per_minute: float | None
    problem: str | None
    faster_scale: float | None
    faster_cycle_time_s: float | None
    faster_problem: str | None

    @property
    def feasible(self) -> bool:
        return self.scale is not None and self.problem is None

    @property
    def tight(self) -> bool:
        return self.feasible and self.faster_problem is not None

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "feasible": self.feasible, "tight": self.tight}


def payload_of(study: Study) -> float:
    """The plant payload (kg) of a study's base scenario as its file sets it."""
    return float(study.base_data.get("plant", {}).get("payload", 0.0))


def faster_scale(trajectory: Mapping[str, Any], scale: float, factor: float = FASTER) -> float:
    """The trajectory.scale whose cycle time is factor times that at scale (bisection on the
    planned cycle time, which falls as the scale grows; to 1e-9 relative)."""
    section = dict(trajectory)

    def cycle(k: float) -> float:
        planned = PickPlaceTrajectory.model_validate({**section, "scale": k}).motion()
        return planned.schedule.cycle_time

    target = factor * cycle(scale)
    lo, hi = scale, scale
    while cycle(hi) > target:
        hi *= 1.25
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if cycle(mid) > target:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-9 * hi:
            break
    return hi


def _rerun(study: Study, controller: str, scale: float, which: str) -> Row:
    """One run of controller at trajectory.scale = scale on the study's base scenario, with the
    study's settings: its metrics row (cycle metrics included) and status."""
    variant = study.variant(f"{which}-{controller}", 0, {SCALE: scale}, controllers=[controller])
    scenario = parse_scenario(variant.data, f"{study.source}: check of {controller}")
    (result,) = simulate_batch(scenario.jobs(), nthread=1)
    row: Row = metrics_of(result, cycle_spec_of(variant.data)).to_dict()
    return row


def check_answer(
    study: Study, controller: str, kind: str, trials: int, scale: float | None
) -> CycleAnswer:
    """Run the answer again, then 5 % faster (FASTER) while that holds (module docstring),
    and say what the first cycle that fails breaks."""
    payload = payload_of(study)
    if scale is None:
        return CycleAnswer(study.name, controller, kind, payload, trials, None, 0, None, None,
                           None, "no feasible trial", None, None, None)  # fmt: skip
    tuned, steps = scale, 0
    row = _rerun(study, controller, scale, "answer")
    trajectory = study.variant("trajectory", 0, {SCALE: scale}).data["trajectory"]
    while True:
        quicker = faster_scale(trajectory, scale)
        faster = _rerun(study, controller, quicker, f"faster{steps}")
        if cycle_problem(row) is not None or cycle_problem(faster) is not None:
            break
        if steps == MAX_STEPS:
            break
        scale, row, steps = quicker, faster, steps + 1
    return CycleAnswer(
        study=study.name, controller=controller, kind=kind, payload_kg=payload, trials=trials,
        tuned_scale=tuned, steps=steps, scale=scale, cycle_time_s=row["cycle_time_s"],
        picks_per_minute=row["picks_per_minute"], problem=cycle_problem(row),
        faster_scale=quicker, faster_cycle_time_s=faster["cycle_time_s"],
        faster_problem=cycle_problem(faster),
    )  # fmt: skip


def fastest_cycle(
    scenario: Scenario, name: str, controller: Controller, scale: float = 1.0
) -> CycleAnswer:
    """The shortest cycle your own controller holds on a pick_place scenario (the study's
    constraints: delta_sim.study.objectives.cycle_problem), by the suite's ladder: from
    trajectory.scale = scale, 5 % longer cycles until one holds (at most MAX_STEPS), then
    5 % shorter while the next holds; the answer is feasible and, unless MAX_STEPS ran out,
    tight. Runs only controller, under the scenario's conditions (delta_sim.run).

    Raises ValueError for a scenario whose trajectory is not a pick_place."""
    if scenario.cycle_spec() is None:
        raise ValueError(
            f"{scenario.name}: trajectory is {scenario.trajectory.kind!r}, not pick_place"
        )
    trajectory = scenario.trajectory.model_dump()
    cache: dict[float, Row] = {}

    def attempt(k: float) -> Row:
        if k not in cache:
            variant = scenario.replace(trajectory={**trajectory, "scale": k})
            results = run(variant, {name: controller}, scenario_controllers=False)
            cache[k] = results.metrics[0].to_dict()
        return cache[k]

    def slower(k: float) -> float:  # the scale of a cycle 1 / FASTER times as long
        return faster_scale({**trajectory, "scale": k}, k, 1.0 / FASTER)

    start, steps = scale, 0
    while cycle_problem(attempt(scale)) is not None and steps < MAX_STEPS:
        scale, steps = slower(scale), steps + 1
    row = attempt(scale)
    if cycle_problem(row) is not None:
        return CycleAnswer(scenario.name, name, controller.kind, scenario.plant.payload,
                           len(cache), start, steps, None, None, None,
                           "no feasible cycle", None, None, None)  # fmt: skip
    climb = 0
    while True:
        quicker = faster_scale({**trajectory, "scale": scale}, scale)
        faster = attempt(quicker)
        if cycle_problem(faster) is not None or climb == MAX_STEPS:
            break
        scale, row, climb = quicker, faster, climb + 1
    return CycleAnswer(
        study=scenario.name, controller=name, kind=controller.kind,
        payload_kg=scenario.plant.payload, trials=len(cache), tuned_scale=start, steps=climb,
        scale=scale, cycle_time_s=row["cycle_time_s"], picks_per_minute=row["picks_per_minute"],
        problem=None, faster_scale=quicker, faster_cycle_time_s=faster["cycle_time_s"],
        faster_problem=cycle_problem(faster),
    )  # fmt: skip


def answers(study: Study, tuning: Mapping[str, Any]) -> list[CycleAnswer]:
    """Every tuning group's answer of one study, checked. tuning: the study summary's
    "tuning" entry (per group: best_params, best_value, trials); a group whose best value is
    the objective's penalty (no feasible trial) has no answer."""
    penalty = study.spec.tune.objective.diverged_penalty if study.spec.tune else 0.0
    kinds = {c["name"]: c["kind"] for c in study.base_data["controllers"]}
    out = []
    for name, group in tuning["groups"].items():
        best = group.get("best_value")
        params = group.get("best_params") or {}
        feasible = best is not None and best < penalty and SCALE in params
        scale = float(params[SCALE]) if feasible else None
        (controller,) = group.get("controllers", [name])
        out.append(check_answer(study, controller, kinds[controller], int(group["trials"]), scale))
    return out


def format_answers(rows: Sequence[Mapping[str, Any]]) -> str:
    """The datasheet table: picks per minute per controller (rows) and payload (columns), then
    one line per answer with its checks."""
    from delta_sim.study.report import _table

    payloads = sorted({float(r["payload_kg"]) for r in rows})
    controllers = list(dict.fromkeys(str(r["controller"]) for r in rows))
    by = {(str(r["controller"]), float(r["payload_kg"])): r for r in rows}
    header = ["controller", *(f"{p:g} kg" for p in payloads)]
    body = []
    for c in controllers:
        cells = [c]
        for p in payloads:
            r = by.get((c, p))
            if r is None or not r["feasible"]:
                cells.append("-")
            else:
                cells.append(f"{r['picks_per_minute']:.1f} ({r['cycle_time_s']:.3f} s)")
        body.append(cells)
    lines = [_table(header, body), "picks/min (cycle time) of the fastest cycle that holds; "
             "'-': none in the searched range", ""]  # fmt: skip
    for r in rows:
        if r["scale"] is None:
            lines.append(f"{r['controller']} at {r['payload_kg']:g} kg: no feasible trial in "
                         f"{r['trials']}")  # fmt: skip
            continue
        feasible = "feasible" if r["feasible"] else f"NOT feasible when rerun ({r['problem']})"
        tight = (
            f"5 % faster ({r['faster_cycle_time_s']:.3f} s) fails: {r['faster_problem']}"
            if r["faster_problem"]
            else f"5 % faster ({r['faster_cycle_time_s']:.3f} s) also holds: NOT tight"
        )
        steps = f" ({r['steps']} steps of 5 % below the best trial's)" if r["steps"] else ""
        lines.append(f"{r['controller']} at {r['payload_kg']:g} kg: scale {r['scale']:.4f}"
                     f"{steps}, {feasible}; {tight}")  # fmt: skip
    return "\n".join(lines)


def cycle_figure(rows: Sequence[Mapping[str, Any]]) -> Figure:
    """Cycle time (s) of the fastest cycle that holds against payload (kg), one line per
    controller in its colours; picks per minute on the right axis."""
    from delta_sim.recording.style import run_styles

    controllers = list(dict.fromkeys(str(r["controller"]) for r in rows))
    kinds = {str(r["controller"]): {"kind": r["kind"]} for r in rows}
    scenario = {"controllers": [{"name": n, **kinds[n]} for n in controllers]}
    styles = run_styles(controllers, scenario)
    fig = Figure(figsize=(6.4, 4.0))
    ax = fig.add_subplot()
    for name in controllers:
        mine = sorted((r for r in rows if r["controller"] == name and r["feasible"]),
                      key=lambda r: r["payload_kg"])  # fmt: skip
        if not mine:
            continue
        style = styles[name]
        ax.plot([r["payload_kg"] for r in mine], [r["cycle_time_s"] for r in mine], marker="o",
                color=style.color, label=style.label)  # fmt: skip
    ax.set_xlabel("payload (kg)")
    ax.set_ylabel("shortest cycle that holds (s)")
    ax.set_title("Pick and place: settled within tolerance, no torque limit, no divergence")
    ax.grid(True, alpha=0.3)
    ax.legend()
    right = ax.secondary_yaxis("right", functions=(_per_minute, _per_minute))
    right.set_ylabel("picks per minute")
    fig.tight_layout()
    return fig


def _per_minute(x: Any) -> Any:
    import numpy as np

    with np.errstate(divide="ignore"):
        return 60.0 / np.asarray(x, dtype=float)


def write_cycle_figure(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """cycle_figure written to path (staged, then renamed; png at 150 dpi)."""
    from delta_sim.recording.figures import STYLE_RC, stage_figure
    from delta_sim.runtime import atomic

    with rc_context(STYLE_RC):
        staged = stage_figure(cycle_figure(rows), path, None)
    atomic.commit([staged])
    return path
