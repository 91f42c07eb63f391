"""A pick_place scenario as a user runs it: the recorded reference obeys its Cartesian limits
and blend (measured from the recorded q_d through the forward kinematics, not from the
trajectory code), and bad cycles are rejected before the run with the first bad point or the
field named."""

from __future__ import annotations

import json
import re
from typing import Any

import numpy as np
import pytest
import yaml

import delta_sim
from delta_sim.experiment.scenario import ScenarioError, cycle_spec_of, parse_scenario
from delta_sim.model import kinematics

SHIPPED = "scenarios/pick_place.yaml"


def _document(**trajectory: Any) -> dict[str, Any]:
    with open(SHIPPED) as fh:
        data: dict[str, Any] = yaml.safe_load(fh)
    data["trajectory"].update(trajectory)
    return data


@pytest.fixture(scope="module")
def recorded() -> tuple[delta_sim.Scenario, np.ndarray, np.ndarray]:
    """One cycle of the shipped scenario on the ideal plant, PD only: (scenario, t, q_d)."""
    data = _document(cycles=1)
    data.update(duration=1.5, sensing={}, actuation={})
    data["plant"] = {"fidelity": "ideal", "payload": 0.1}
    data["controllers"] = data["controllers"][:1]
    scenario = parse_scenario(data, "pick_place one cycle")
    run = delta_sim.run(scenario)["pd"]
    return scenario, run.t, run.q_d


def test_recorded_reference_obeys_the_cartesian_limits(recorded) -> None:
    """Finite differences of FK(q_d) at the control period: |v|, |a|, |j| never above the
    stated limits by more than 1 %; and used: the blended cycle plans each piece at limit /
    sqrt(2) per axis, which the 305 mm traverse reaches, and its blends sum the jerks."""
    scenario, t, q_d = recorded
    p = kinematics.forward_kinematics(q_d, scenario.plant_spec().params.geometry)
    dt = float(np.diff(t).mean())
    v = np.diff(p, axis=0) / dt
    a = np.diff(p, 2, axis=0) / dt**2
    j = np.diff(p, 3, axis=0) / dt**3
    section = scenario.trajectory
    for values, limit in ((v, section.max_speed), (a, section.max_acceleration),
                          (j, section.max_jerk)):  # fmt: skip
        peak = np.linalg.norm(values, axis=-1).max()
        assert peak <= 1.01 * limit, (peak, limit)
    share = 1 / np.sqrt(2)
    assert np.linalg.norm(v, axis=-1).max() > 0.99 * share * section.max_speed
    assert np.linalg.norm(a, axis=-1).max() > 0.97 * share * section.max_acceleration
    assert np.linalg.norm(j, axis=-1).max() > 0.9 * section.max_jerk


def test_recorded_reference_passes_within_the_blend_of_every_corner(recorded) -> None:
    """The four corners of one cycle (above pick and above place, out and back), each from
    the recorded q_d of its own half cycle."""
    scenario, _, q_d = recorded
    section = scenario.trajectory
    p = kinematics.forward_kinematics(q_d, scenario.plant_spec().params.geometry)
    along = np.array([section.span / 2, 0.0, 0.0])
    pick, place = np.array(section.centre) - along, np.array(section.centre) + along
    up = np.array([0.0, 0.0, section.height])
    half = np.argmin(np.linalg.norm(p - place, axis=-1))  # the place dwell splits the cycle
    for part in (p[: half + 1], p[half:]):
        for corner in (pick + up, place + up):
            assert np.linalg.norm(part - corner, axis=-1).min() <= section.blend
    # the blend rounds them: the unblended corner itself is not on the path
    assert np.linalg.norm(p - (place + up), axis=-1).min() > 1e-4


def test_shipped_scenario_runs_the_standard_span() -> None:
    scenario = delta_sim.load_scenario(SHIPPED)
    section = scenario.trajectory
    assert (section.span, section.height) == (0.305, 0.025)
    reference = scenario.reference()
    assert scenario.duration >= reference.end  # every cycle, the last dwell included
    assert scenario.cycle_spec() is not None


def _first_bad(message: str) -> tuple[float, np.ndarray]:
    found = re.search(r"at t = ([0-9.]+) s, p = \(([^)]*)\) m", message)
    assert found, message
    return float(found.group(1)), np.array(found.group(2).split(", "), float)


def test_cycle_outside_the_workspace_is_rejected_with_the_first_bad_point() -> None:
    data = _document(centre=[0.12, 0.0, -0.27], cycles=1)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "bad.yaml")
    message = str(info.value)
    assert message.startswith("bad.yaml: the reference leaves the workspace")
    t_bad, p_bad = _first_bad(message)
    # Independent of the check: the reference there is the point named, and it has no IK,
    # while half a period earlier (the instant checked before it) it still has one.
    spec = parse_scenario(_document(cycles=1), "ok.yaml")  # same robot
    geometry = spec.plant_spec().params.geometry
    reference = delta_sim.experiment.schema.PickPlaceTrajectory.model_validate(
        data["trajectory"]
    ).motion()
    np.testing.assert_allclose(reference(t_bad).p, p_bad, atol=6e-5)
    with pytest.raises(kinematics.UnreachableError):
        kinematics.actuated_angles(reference(t_bad).p, geometry)
    kinematics.actuated_angles(reference(t_bad - 0.0005).p, geometry)


def test_cycle_through_a_singularity_is_rejected_with_the_first_bad_point() -> None:
    data = _document(centre=[0.0, -0.08, -0.27], heading=-np.pi / 2, span=0.2, cycles=1)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "bad.yaml")
    message = str(info.value)
    assert "near a direct (A) singularity" in message, message
    t_bad, _ = _first_bad(message)
    reference = delta_sim.experiment.schema.PickPlaceTrajectory.model_validate(
        data["trajectory"]
    ).motion()
    geometry = parse_scenario(_document(), "ok.yaml").plant_spec().params.geometry
    for t, below in ((t_bad, True), (t_bad - 0.0005, False)):
        p = reference(t).p
        s = kinematics.singularity(kinematics.actuated_angles(p, geometry), p, geometry)
        assert (min(s.direct, s.inverse) < 0.1) == below


@pytest.mark.parametrize(
    "changes, fragment",
    [
        ({"max_jerk": 0}, "trajectory.pick_place.max_jerk: must be > 0"),
        ({"max_acceleration": 0.0}, "trajectory.pick_place.max_acceleration: must be > 0"),
        ({"max_speed": -1}, "trajectory.pick_place.max_speed: must be > 0"),
        ({"blend": 0.05}, "blend 0.05 m must be at most the approach height 0.025 m"),
        ({"cycles": 0}, "trajectory.pick_place.cycles"),
        ({"settle_tolerance": 0}, "trajectory.pick_place.settle_tolerance: must be > 0"),
        ({"span": None}, "trajectory.pick_place.span"),
    ],
)
def test_impossible_cycle_settings_name_the_field(changes: dict[str, Any], fragment: str) -> None:
    data = _document(**changes)
    data["trajectory"] = {k: v for k, v in data["trajectory"].items() if v is not None}
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "bad.yaml")
    assert fragment in str(info.value), str(info.value)


def test_cycle_metrics_are_written_and_recomputed_from_the_recording(recorded, tmp_path) -> None:
    """What `run` writes is what `inspect` recomputes from the recording alone."""
    scenario, _, _ = recorded
    results = delta_sim.run(scenario)
    rrd, metrics_path = delta_sim.write_results(results, tmp_path)
    contents = delta_sim.read_recording(rrd)
    cycle = cycle_spec_of(contents.scenario)
    assert cycle is not None
    again = [delta_sim.metrics_of(run, cycle).to_dict() for run in contents.runs.values()]
    written = json.loads(metrics_path.read_text())["runs"]
    assert again == written == [m.to_dict() for m in results.metrics]
    m = written[0]
    # the ideal plant under computed torque with the exact model: it settles within 0.2 mm
    assert m["settled"] and m["cycles_completed"] == 1
    assert m["cycle_time_s"] == pytest.approx(scenario.reference().schedule.cycle_time)
    assert m["path_error_max_m"] < 1e-3 and m["energy_per_cycle_j"] > 0
