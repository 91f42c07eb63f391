"""Scenario files: the shipped ones load, bad ones give the project's own error naming the
file, field, value and what is allowed; random and mutated YAML never raise anything else."""

from __future__ import annotations

import copy
import functools
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from delta_sim.control.computed_torque import SupervisorScaling
from delta_sim.experiment.scenario import Scenario, ScenarioError, load_scenario, parse_scenario
from delta_sim.model import kinematics
from delta_sim.model.params import PAPER_PARAMS
from delta_sim.paper.readings import PAPER_TABLE4
from delta_sim.plant.mjcf import PlantSpec
from delta_sim.sim import limits
from delta_sim.sim.closed_loop import simulate
from delta_sim.sim.config import DivergenceLimits, SensorNoise

SCENARIOS = sorted((Path(__file__).parent.parent / "scenarios").rglob("*.yaml"))
BASE = yaml.safe_load((Path(__file__).parent.parent / "scenarios" / "disturbance.yaml").read_text())


def test_the_required_scenarios_ship() -> None:
    names = {p.stem for p in SCENARIOS}
    assert {"nominal", "disturbance", "paper_table4", "model_mismatch"} <= names


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_shipped_scenarios_load_and_state_their_disturbance_reading(path) -> None:
    scenario = load_scenario(path)
    assert scenario.name == path.stem
    assert "reading" in path.read_text().lower()
    paper_like = any(
        d.profile.kind == "step" and d.profile.start == 1.15 for d in scenario.disturbances
    )
    assert (scenario.paper_disturbance_reading != "none") == paper_like


@pytest.mark.parametrize(
    "path", [p for p in SCENARIOS if p.parent.name == "table4"], ids=lambda p: p.stem
)
def test_table4_readings_carry_the_papers_figures_and_say_what_they_assume(path) -> None:
    scenario = load_scenario(path)
    assert {c.name: c.reference_iae_rad for c in scenario.controllers} == {
        name: run.iae_rad for name, run in PAPER_TABLE4.items()
    }
    assert path.read_text().startswith("# Table IV reading")
    assert "Assumes:" in path.read_text()


def test_five_table4_readings_ship() -> None:
    assert len([p for p in SCENARIOS if p.parent.name == "table4"]) >= 5


def test_paper_table4_has_the_eight_runs_with_the_papers_figures() -> None:
    scenario = load_scenario(Path(__file__).parent.parent / "scenarios" / "paper_table4.yaml")
    assert len(scenario.controllers) == 8
    assert [c.disturbed for c in scenario.controllers] == [False] * 4 + [True] * 4
    assert all(c.reference_iae_rad is not None for c in scenario.controllers)
    # Table IV, PD without disturbance and Fuzzy-PID with it, as printed in the paper.
    assert scenario.controllers[0].reference_iae_rad == (0.0487, 0.0484, 0.0501)
    assert scenario.controllers[7].reference_iae_rad == (0.4525, 0.4161, 0.5604)


def mutated(**changes) -> dict:
    data = copy.deepcopy(BASE)
    for path, value in changes.items():
        node = data
        keys = path.split("__")
        for key in keys[:-1]:
            node = node[int(key)] if key.isdigit() else node[key]
        last = keys[-1]
        if value is _DELETE:
            del node[last]
        else:
            node[int(last) if last.isdigit() else last] = value
    return data


_DELETE = object()

BAD = [
    ({"controllers__0__kind": "lqr"}, ["controllers[0].kind", "'lqr'", "'pd', 'pid', 'fuzzy_pd'"]),
    (
        {"controllers__0__gains__kp": -5},
        ["controllers[0].gains.kp: must be >= 0 (one finite number, or three", "got -5"],
    ),
    ({"controllers__0__gainz": {}}, ["controllers[0].gainz", "unknown key"]),
    ({"durration": 3}, ["durration: unknown key"]),
    ({"duration": _DELETE}, ["duration: required field is missing"]),
    ({"duration": "long"}, ["duration: must be a number, got 'long'"]),
    ({"plant__fidelity": "perfect"}, ["plant.fidelity", "'perfect'", "'ideal' or 'realistic'"]),
    ({"plant__damping": 0.1}, ["plant", "need fidelity 'realistic'"]),
    ({"controllers__2__fuzzy__high__kp": 50.0}, ["fuzzy.high.kp", "must be at least gains.kp"]),
    ({"controllers__2__fuzzy": _DELETE}, ["controllers[2]", "needs a 'fuzzy' section"]),
    ({"controllers__1__name": "pd"}, ["controllers", "unique", "pd"]),
    ({"control_rate": 300}, ["control_rate 300", "divide the physics rate", "allowed: 1000 Hz"]),
    ({"trajectory": {"kind": "circle"}}, ["trajectory", "'circle'", "eq37"]),
    ({"trajectory": {"kind": "hold"}}, ["trajectory.point: required field is missing"]),
    ({"disturbances__0__target": "elbow"}, ["disturbances[0].target", "'elbow'"]),
    ({"disturbances__0__profile__end": 1.0}, ["profile", "end (1.0 s) must come after start"]),
    ({"paper_disturbance_reading": "platform_torque"}, ["no disturbance has that target"]),
    ({"noise": {"q_std": -1}}, ["noise.q_std", "-1", "must be >= 0"]),
    ({"noise": {"q_sdt": 0.1}}, ["noise.q_sdt: unknown key"]),
    ({"plant__dampin": 0.1}, ["plant.dampin: unknown key"]),
    ({"limits": {"loop_closure": 0}}, ["limits.loop_closure", "got 0", "must be > 0"]),
    ({"plant__integrator": "Verlet"}, ["plant.integrator", "'Verlet'", "'RK4', 'implicitfast'"]),
    ({"timestep": 0.02}, ["timestep", "0.02", "must be <= 0.01"]),
    (
        {"controllers__2__fuzzy__scaling__e": [0.1, -1.0, 0.1]},
        ["controllers[2].fuzzy.scaling.e[1]", "-1.0", "must be > 0"],
    ),
    (
        {"faults": {"payload_changes": [{"time": 1.0, "extra_kg": 20.0}]}},
        ["faults.payload_changes[0].extra_kg", "20.0", "must be <= 10"],
    ),
    (
        {"faults": {"actuator_losses": [{"time": 1.0, "joint": 4}]}},
        ["faults.actuator_losses[0].joint", "4", "must be <= 3"],
    ),
    ({"disturbances__0__profile__kind": "ramp"}, ["profile.kind", "'ramp'", "'step', 'pulse'"]),
    (
        {"trajectory": {"kind": "hold", "point": [0.0, 0.0, -0.6]}},
        ["leaves the workspace at t = 0.000 s", "p = (0.0000, 0.0000, -0.6000) m"],
    ),
    (
        {
            "trajectory": {
                "kind": "quintic",
                "start": [0.0, 0.0, -0.3],
                "goal": [0.0, 0.0, -0.45],
                "duration": 2.0,
            }
        },
        ["the reference", "at t = ", "p = ("],
    ),
]


def test_unset_sections_are_the_runtime_defaults() -> None:
    # One source of truth: a scenario that sets nothing gets exactly the runtime classes'
    # defaults, and what it sets is checked by the runtime classes themselves.
    data = {k: v for k, v in BASE.items() if k not in ("plant", "timestep", "noise", "limits")}
    scenario = parse_scenario(data, "minimal.yaml")
    assert scenario.plant_spec() == PlantSpec()
    config = scenario.run_config(scenario.controllers[0])
    assert config.noise == SensorNoise()
    assert config.limits == DivergenceLimits()
    fuzzy = scenario.controllers[2].fuzzy
    assert fuzzy is not None and fuzzy.scaling == SupervisorScaling(e=(0.1,) * 3, edot=(1.0,) * 3)
    with pytest.raises(ValueError, match="q_std"):
        SensorNoise(q_std=-1.0)
    with pytest.raises(ValueError, match="loop_closure"):
        DivergenceLimits(loop_closure=0.0)
    with pytest.raises(ValueError, match="need fidelity 'realistic'"):
        PlantSpec(armature=1e-4)


@pytest.mark.parametrize("changes, expected", BAD, ids=[str(c) for c, _ in BAD])
def test_bad_scenarios_name_the_file_field_value_and_what_is_allowed(changes, expected) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(mutated(**changes), "scenarios/bad.yaml")
    message = str(info.value)
    assert message.startswith("scenarios/bad.yaml:")
    for fragment in expected:
        assert fragment in message, message


def test_reference_near_a_singularity_is_rejected_with_time_and_point() -> None:
    # Straight down towards the stretched limbs: inverse singularity before the workspace ends.
    data = mutated(
        trajectory={"kind": "quintic", "start": [0.0, 0.0, -0.3], "goal": [0.0, 0.0, -0.3977],
                    "duration": 2.0, "t_start": 0.5},
    )  # fmt: skip
    with pytest.raises(
        ScenarioError, match=r"near an inverse \(B\) singularity at t = \d+\.\d{3} s"
    ):
        parse_scenario(data, "x.yaml")


def test_reference_near_a_direct_singularity_is_rejected_with_its_measure() -> None:
    """Straight up from (0, 0, -0.3) m towards the base: the direct measure (A's smallest
    singular value over b) falls below the scenario's margin (0.1) near z = -0.135 m while the
    inverse one stays above twice the margin, so only the direct check can reject it."""
    goal = (0.0, 0.0, -0.12)
    data = mutated(
        trajectory={"kind": "quintic", "start": [0.0, 0.0, -0.3], "goal": list(goal),
                    "duration": 2.0, "t_start": 0.5},
    )  # fmt: skip
    margin = parse_scenario(mutated(), "base.yaml").singularity_margin
    # The premise, from the kinematics alone: along the path the inverse measure stays well
    # clear, and the direct one drops below the margin before the goal.
    z = np.linspace(-0.3, goal[2], 200)
    path = np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=1)
    geometry = PAPER_PARAMS.geometry
    measure = kinematics.singularity(kinematics.actuated_angles(path, geometry), path, geometry)
    assert np.all(measure.inverse > 2 * margin)
    assert measure.direct.min() < margin
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "x.yaml")
    message = str(info.value)
    assert re.search(r"near a direct \(A\) singularity at t = \d+\.\d+ s", message), message
    point = np.array(re.search(r"p = \(([^)]*)\) m", message).group(1).split(", "), float)
    found = kinematics.singularity(kinematics.actuated_angles(point, geometry), point, geometry)
    # The point named is where the direct measure first falls below the margin (4 decimals).
    assert float(found.direct) < margin + 1e-3 and float(found.inverse) > 2 * margin
    reported = float(re.search(r"measure ([0-9.e-]+) <", message).group(1))
    assert reported == pytest.approx(float(found.direct), abs=2e-3)


def test_a_payload_change_that_leaves_the_platform_without_mass_is_rejected_naming_it() -> None:
    """Each payload change is added to the platform as built (here 0.2 kg), not to the one
    before: -0.19 kg leaves 0.01 kg and runs; -0.2 kg (exactly 0 kg) is rejected before any
    run, naming the change, where it was an internal error part way through the run."""
    data = {**BASE, "duration": 0.3, "plant": {**BASE["plant"], "robot": {"masses": {"m_p": 0.2}}}}
    light = {"time": 0.1, "extra_kg": -0.19}
    ok = parse_scenario({**data, "faults": {"payload_changes": [light, light]}}, "ok.yaml")
    assert ok.plant_spec().params.masses.m_p == 0.2
    bad = {"payload_changes": [light, {"time": 0.2, "extra_kg": -0.2}]}
    with pytest.raises(ScenarioError) as info:
        parse_scenario({**data, "faults": bad}, "x.yaml")
    assert str(info.value) == (
        "x.yaml: faults.payload_changes[1]: extra_kg = -0.2 kg would leave the plant's 0.2 kg "
        "platform at 0 kg; it must stay above 0 kg"
    )


def test_file_level_errors(tmp_path) -> None:
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nduration: [1, 2\n")
    with pytest.raises(ScenarioError, match=r"bad.yaml: not valid YAML at line \d+, column \d+"):
        load_scenario(bad)
    bad.write_text("- just\n- a list\n")
    with pytest.raises(ScenarioError, match="must be a mapping"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="is a directory"):
        load_scenario(tmp_path)


# --- property-based: random and mutated YAML ----------------------------------------------

SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
)  # fmt: skip
VALUES = st.recursive(
    SCALARS,
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=12,
)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


ALL_PATHS = [p for p in _paths(BASE) if p]


def _set(data, path, value):
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def _accept_or_own_error(data) -> None:
    try:
        parse_scenario(data, "fuzz.yaml")
    except ScenarioError as exc:
        assert str(exc).startswith("fuzz.yaml")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(ALL_PATHS), VALUES), min_size=1, max_size=3))
def test_mutated_scenarios_give_a_scenario_or_our_error(mutations) -> None:
    data = copy.deepcopy(BASE)
    for path, value in mutations:
        try:
            _set(data, path, value)
        except (KeyError, IndexError, TypeError):
            continue
    _accept_or_own_error(data)


@settings(max_examples=150, deadline=None)
@given(VALUES)
def test_random_documents_give_a_scenario_or_our_error(data) -> None:
    _accept_or_own_error(data)


@settings(max_examples=100, deadline=None)
@given(st.text(max_size=200))
def test_random_text_gives_our_error(tmp_path_factory, text) -> None:
    _load_or_own_error(tmp_path_factory.mktemp("fuzz") / "s.yaml", text)


def _load_or_own_error(path: Path, text: str) -> None:
    path.write_text(text, encoding="utf-8")
    try:
        load_scenario(path)
    except ScenarioError as exc:
        assert str(exc).startswith(str(path))


BASE_TEXT = (Path(__file__).parent.parent / "scenarios" / "disturbance.yaml").read_text()


@settings(max_examples=150, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, len(BASE_TEXT) - 1),
            st.integers(0, 3),
            st.sampled_from(list(":-[]{}#&*!|>'\"%@`,?\n\t 0123456789.e-xyzkpid")),
        ),
        min_size=1,
        max_size=6,
    )
)
def test_mutated_yaml_text_gives_a_scenario_or_our_error(tmp_path_factory, edits) -> None:
    """Character-level edits of a shipped file: YAML syntax errors, wrong types, broken
    structure all end as ScenarioError naming the file."""
    text = BASE_TEXT
    for position, span, char in edits:
        position = min(position, len(text))
        text = text[:position] + char + text[position + span :]
    _load_or_own_error(tmp_path_factory.mktemp("fuzz") / "mutated.yaml", text)


# --- the pre-run reference check: exactly the points the run evaluates ----------------------


def _sinusoid_50hz(**changes) -> dict:
    """z = -0.30 + 0.30 sin(2 pi 50 t): at the centre on every 10 ms sample, 0.30 m away
    between them (out of reach above and below)."""
    return mutated(
        trajectory={
            "kind": "sinusoid", "centre": [0.0, 0.0, -0.30], "amplitude": [0.0, 0.0, 0.30],
            "omega": [0.0, 0.0, 2 * math.pi * 50], "phase": [0.0, 0.0, 0.0],
        },
        **changes,
    )  # fmt: skip


def test_a_fast_sinusoid_that_leaves_the_workspace_between_10_ms_samples_is_rejected() -> None:
    data = _sinusoid_50hz()
    # The premise, checked independently: every 10 ms sample is reachable.
    grid = np.arange(0.0, 4.0 + 1e-9, 0.01)
    z = -0.30 + 0.30 * np.sin(2 * math.pi * 50 * grid)
    kinematics.actuated_angles(np.stack([0 * z, 0 * z, z], axis=1), PAPER_PARAMS.geometry)
    with pytest.raises(
        ScenarioError, match=r"the reference leaves the workspace at t = 0\.01\d+ s"
    ):
        parse_scenario(data, "fast.yaml")


def _quintic_at_the_end(**changes) -> dict:
    """A 1 ms move towards an unreachable goal that starts at the last control instant: only
    the half-period point t = duration + T/2 (hold compensation) is off the start point."""
    return mutated(
        duration=1.0,
        trajectory={
            "kind": "quintic", "start": [0.0, 0.0, -0.30], "goal": [0.0, 0.0, -0.90],
            "duration": 0.001, "t_start": 1.0,
        },
        **changes,
    )  # fmt: skip


def test_the_half_period_points_of_hold_compensation_are_checked_past_the_end() -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(_quintic_at_the_end(), "end.yaml")
    message = str(info.value)
    assert "at t = 1.0005 s" in message and "half-period point" in message, message
    # Without hold compensation the run never evaluates that point: the scenario is fine.
    parse_scenario(_quintic_at_the_end(hold_compensation=False), "end.yaml")


def test_building_a_scenario_in_python_runs_the_same_checks_as_a_file() -> None:
    for data in (_sinusoid_50hz(), _quintic_at_the_end(), mutated(timestep=1e-9)):
        with pytest.raises(ValidationError):
            Scenario(**data)
        with pytest.raises(ValidationError):
            Scenario.model_validate(data)


def test_a_plant_mujoco_cannot_build_is_a_scenario_error() -> None:
    data = mutated(plant={"fidelity": "ideal", "robot": {"masses": {"m_a": 0.0, "m_b": 0.0}}})
    with pytest.raises(ScenarioError, match="plant: MuJoCo cannot build"):
        parse_scenario(data, "m.yaml")


# --- limits ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "changes, expected",
    [
        ({"timestep": 1e-9}, ["timestep: must be >= 1e-05, got 1e-09"]),
        ({"timestep": 0.1}, ["timestep: must be <= 0.01, got 0.1"]),
        ({"control_rate": 0.5}, ["2000 physics steps per control step", "at most 1000"]),
        (
            {"duration": 3600.0, "control_rate": 2000.0, "timestep": 0.0005},
            ["7200001 control steps", "at most 3600001"],
        ),
        (
            {"duration": 1000.0, "timestep": 1e-5, "control_rate": 1000.0},
            ["physics steps", "at most 1e+08"],
        ),
        (
            {"duration": 3600.0},
            # 50 float64 per step and run; 11 bodies x 7 float32 + t (float64) per pose at 50 Hz.
            [f"need about {4 * (3600001 * 400 + 180001 * (11 * 28 + 8)) / 1e9:.2f} GB", "1.5 GB"],
        ),
    ],
)
def test_scenarios_beyond_the_documented_limits_are_refused_with_the_numbers(
    changes, expected
) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(mutated(**changes), "big.yaml")
    for fragment in expected:
        assert fragment in str(info.value), str(info.value)


def test_the_memory_estimate_is_what_a_run_really_holds(params) -> None:
    from delta_sim.plant.plant import Plant

    scenario = parse_scenario(mutated(duration=0.3), "small.yaml")
    plant = Plant(scenario.plant_spec())
    spec = scenario.controllers[0]
    result = simulate(
        plant, scenario.controller(spec), scenario.reference(), scenario.run_config(spec)
    )
    held = sum(v.nbytes for v in vars(result).values() if isinstance(v, np.ndarray))
    steps = limits.control_steps(scenario.duration, scenario.control_rate)
    assert len(result.t) == steps
    assert held == limits.signal_bytes(steps, 1, len(result.pose_t), len(result.body_names))
    assert len(result.body_names) == limits.POSE_BODIES


# --- property: hostile values anywhere give ScenarioError with a short message -------------

HOSTILE = st.one_of(
    st.sampled_from([-1, -1e300, 1e300, 10**400, 0, 1e-320, float("nan"), float("inf"),
                     float("-inf"), "", "x" * 5000, [], {}, True, None, [1.0] * 10_000,
                     [float("nan")] * 3, [-1.0] * 3, [[[[[[[[[[[[[[[[1.0]]]]]]]]]]]]]]]]]),
    st.integers(1, 3000).map(lambda n: functools.reduce(lambda x, _: [x], range(n), 1.0)),
    st.integers(1, 3000).map(lambda n: functools.reduce(lambda x, _: {"a": x}, range(n), 1.0)),
    VALUES,
)  # fmt: skip


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(ALL_PATHS), HOSTILE), min_size=1, max_size=3))
def test_hostile_values_give_a_short_scenario_error_and_nothing_else(mutations) -> None:
    data = copy.deepcopy(BASE)
    for path, value in mutations:
        try:
            _set(data, path, value)
        except (KeyError, IndexError, TypeError):
            continue
    try:
        parse_scenario(data, "hostile.yaml")
    except ScenarioError as exc:
        message = str(exc)
        assert message.startswith("hostile.yaml: ")
        assert len(message) <= 600 and message.count("\n") <= 4, message
        # One short paragraph: no dump of a whole section, every line short.
        assert all(len(line) <= 300 for line in message.splitlines()), message
        assert "(top level): got {" not in message, message
