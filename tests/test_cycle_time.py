"""The minimum-cycle study: its objective and constraints on rows with known answers, the 5 %
faster scale against the closed form, the checks of an answer, the suite's validation, and
the datasheet table."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from delta_sim.study import cycle_time
from delta_sim.study.cycle_time import CycleAnswer, faster_scale, format_answers
from delta_sim.study.objectives import OBJECTIVES, check_objective, cycle_problem
from delta_sim.study.schema import ObjectiveSection
from delta_sim.study.spec import StudyError, load_study, load_suite

ROOT = Path(__file__).parent.parent
SECTION = {
    "kind": "pick_place", "centre": [0.0, 0.0, -0.27], "span": 0.305, "height": 0.025,
    "blend": 0.01, "dwell": 0.2, "max_speed": 2.0, "max_acceleration": 20.0, "max_jerk": 400.0,
}  # fmt: skip


def _row(**changes: Any) -> dict[str, Any]:
    row = {"status": "complete", "cycle_time_s": 1.2, "picks_per_minute": 50.0,
           "cycles_completed": 1, "settled": True, "torque_limit_time_s": 0.0}  # fmt: skip
    row.update(changes)
    return row


@pytest.mark.parametrize(
    "changes, problem",
    [
        ({}, None),
        ({"status": "diverged"}, "diverged"),
        ({"cycle_time_s": None}, "not a pick_place run"),
        ({"cycles_completed": 0}, "no cycle completed within the run"),
        ({"settled": False}, "not settled within the dwell"),
        ({"torque_limit_time_s": 0.001}, "torque limit reached"),
    ],
)
def test_each_constraint_is_named(changes: dict[str, Any], problem: str | None) -> None:
    assert cycle_problem(_row(**changes)) == problem


def test_min_cycle_time_is_the_cycle_when_feasible_else_above_the_penalty() -> None:
    spec = ObjectiveSection(name="min_cycle_time", diverged_penalty=100.0)
    check_objective(spec)
    objective = OBJECTIVES["min_cycle_time"]
    assert objective([_row(), _row(cycle_time_s=1.5)], spec) == 1.5
    slow_bad = objective([_row(settled=False, picks_per_minute=30.0)], spec)
    fast_bad = objective([_row(settled=False, picks_per_minute=90.0)], spec)
    assert 100.0 < slow_bad < fast_bad  # infeasible: worse than any feasible, faster worse
    assert slow_bad == pytest.approx(100.5)


def test_faster_scale_against_the_closed_form() -> None:
    """cycle(k) = M / k + 2 dwell (the moving part scales with 1/k): the scale of a cycle
    0.95 times as long is M / (0.95 (M / k + 2 d) - 2 d), M from the cycle at k = 1."""
    from delta_sim.experiment.schema import PickPlaceTrajectory

    def cycle(k: float) -> float:
        motion = PickPlaceTrajectory.model_validate({**SECTION, "scale": k}).motion()
        return motion.schedule.cycle_time

    moving = cycle(1.0) - 2 * 0.2
    k = 0.7
    expected = moving / (0.95 * (moving / k + 0.4) - 0.4)
    assert faster_scale({**SECTION, "scale": k}, k) == pytest.approx(expected, rel=1e-6)
    assert cycle(faster_scale(SECTION, k)) == pytest.approx(0.95 * cycle(k), rel=1e-6)


def test_check_answer_reruns_the_answer_and_the_faster_cycle(monkeypatch) -> None:
    study = load_study(ROOT / "studies" / "cycle_time" / "payload_1.yaml")
    calls: list[tuple[str, float]] = []

    edge = 1.0  # every scale above it breaks the settling constraint

    def rerun(study: Any, controller: str, scale: float, which: str) -> dict[str, Any]:
        calls.append((which, scale))
        return _row(cycle_time_s=1.0 / scale, picks_per_minute=60 * scale,
                    settled=scale <= edge)  # fmt: skip

    monkeypatch.setattr(cycle_time, "_rerun", rerun)
    answer = cycle_time.check_answer(study, "pid", "pid", 16, 0.8)
    assert answer.feasible and answer.tight
    assert answer.payload_kg == 1.0 and answer.problem is None and answer.tuned_scale == 0.8
    assert answer.faster_problem == "not settled within the dwell"
    # stepped up while the next 5 % held: the answer is the last scale <= edge on that ladder
    assert answer.scale <= edge < answer.faster_scale
    assert answer.steps == len(calls) - 2 >= 1
    assert [w for w, _ in calls] == ["answer", *(f"faster{k}" for k in range(answer.steps + 1))]
    calls.clear()
    stuck = cycle_time.check_answer(study, "pid", "pid", 16, 1.2)  # the best trial fails again
    assert not stuck.feasible and stuck.problem == "not settled within the dwell"
    assert stuck.steps == 0 and len(calls) == 2
    none = cycle_time.check_answer(study, "pd", "pd", 16, None)
    assert not none.feasible and none.problem == "no feasible trial" and len(calls) == 2


def test_shipped_suite_loads_and_a_wrong_study_is_refused(tmp_path) -> None:
    suite = load_suite(ROOT / "studies" / "cycle_time.yaml")
    assert [cycle_time.payload_of(s) for s in suite.studies] == [0.0, 0.5, 1.0]
    gains = tmp_path / "gains.yaml"
    gains.write_text(
        (ROOT / "studies" / "cycle_time" / "payload_1.yaml")
        .read_text()
        .replace("../../scenarios", str(ROOT / "scenarios"))
        .replace("trajectory.scale: {low: 0.3, high: 2.0, log: true}",
                 "controllers[*].gains.kd: {low: 10.0, high: 200.0, log: true}")
    )  # fmt: skip
    suite_file = tmp_path / "suite.yaml"
    suite_file.write_text("name: s\nreport: cycle_time\nstudies: [gains.yaml]\n")
    with pytest.raises(StudyError, match=r"must tune trajectory\.scale alone"):
        load_suite(suite_file)


def test_datasheet_table() -> None:
    def answer(controller: str, payload: float, scale: float | None, faster: str | None) -> dict:
        none = scale is None
        a = CycleAnswer("s", controller, controller, payload, 16, scale, 0, scale,
                        None if none else 1.0 / scale, None if none else 60.0 * scale,
                        "no feasible trial" if none else None, None if none else scale * 1.05,
                        None if none else 0.95 / scale, faster)  # fmt: skip
        return a.to_dict()

    rows = [answer("pd", 0.0, None, None), answer("pd", 1.0, 0.5, "torque limit reached"),
            answer("pid", 0.0, 1.0, None)]  # fmt: skip
    text = format_answers(rows)
    header, _, pd, pid = text.splitlines()[:4]
    assert header.split() == ["controller", "0", "kg", "1", "kg"]
    assert pd.split() == ["pd", "-", "30.0", "(2.000", "s)"]
    assert pid.split()[:3] == ["pid", "60.0", "(1.000"]
    assert "pd at 1 kg: scale 0.5000, feasible; 5 % faster (1.900 s) fails: torque limit" in text
    assert "pid at 0 kg: scale 1.0000, feasible; 5 % faster (0.950 s) also holds: NOT tight" in text
    assert rows[2]["feasible"] and not rows[2]["tight"] and rows[1]["tight"]


def test_a_user_controller_gets_the_same_answer_as_the_study_check() -> None:
    """fastest_cycle with the scenario's own PD passed in as a user controller, from the
    shipped 1 kg answer's scale, ends where the suite's check of `pd` ends: the same cycle,
    feasible, and 5 % shorter failing the same constraint (two code paths, one answer)."""
    from delta_sim.experiment.scenario import parse_scenario

    study = load_study(ROOT / "studies" / "cycle_time" / "payload_1.yaml")
    data = study.variant("user", 0, {}, controllers=["pd"]).data
    scenario = parse_scenario(data, "payload_1 as a scenario")
    mine = scenario.controller(scenario.controllers[0])
    scale = 1.2107
    answer = cycle_time.fastest_cycle(scenario, "mine", mine, scale)
    checked = cycle_time.check_answer(study, "pd", "pd", 16, scale)
    assert answer.feasible and checked.feasible
    assert answer.scale == pytest.approx(checked.scale, rel=1e-12)
    assert answer.cycle_time_s == pytest.approx(checked.cycle_time_s, rel=1e-12)
    assert answer.faster_problem == checked.faster_problem is not None
    with pytest.raises(ValueError, match="not pick_place"):
        cycle_time.fastest_cycle(
            parse_scenario({**data, "trajectory": {"kind": "eq37"}, "duration": 0.1}, "eq37"),
            "mine",
            mine,
        )
