"""Scenario files: the shipped ones load, bad ones give the project's own error naming the
file, field, value and what is allowed; random and mutated YAML never raise anything else."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from delta_sim.control import SupervisorScaling
from delta_sim.mjcf import PlantSpec
from delta_sim.scenario import ScenarioError, load_scenario, parse_scenario
from delta_sim.simulation import DivergenceLimits, SensorNoise
from delta_sim.table4 import PAPER_TABLE4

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
    ({"controllers__0__gains__kp": -5}, ["controllers[0].gains.kp", "-5", "greater than"]),
    ({"controllers__0__gainz": {}}, ["controllers[0].gainz", "unknown key"]),
    ({"durration": 3}, ["durration: unknown key"]),
    ({"duration": _DELETE}, ["duration: required field is missing"]),
    ({"duration": "long"}, ["duration", "'long'", "valid number"]),
    ({"plant__fidelity": "perfect"}, ["plant.fidelity", "'perfect'", "'ideal' or 'realistic'"]),
    ({"plant__damping": 0.1}, ["plant", "need fidelity 'realistic'"]),
    ({"controllers__2__fuzzy__high__kp": 50.0}, ["fuzzy.high.kp", "must be at least gains.kp"]),
    ({"controllers__2__fuzzy": _DELETE}, ["controllers[2]", "needs a 'fuzzy' section"]),
    ({"controllers__1__name": "pd"}, ["controllers", "unique", "pd"]),
    ({"control_rate": 300}, ["control_rate 300", "divide the physics rate"]),
    ({"trajectory": {"kind": "circle"}}, ["trajectory", "'circle'", "eq37"]),
    ({"trajectory": {"kind": "hold"}}, ["trajectory.point: required field is missing"]),
    ({"disturbances__0__target": "elbow"}, ["disturbances[0].target", "'elbow'"]),
    ({"disturbances__0__profile__end": 1.0}, ["profile", "end (1.0 s) must come after start"]),
    ({"paper_disturbance_reading": "platform_torque"}, ["no disturbance has that target"]),
    ({"noise": {"q_std": -1}}, ["noise.q_std", "-1", "greater than or equal to 0"]),
    ({"noise": {"q_sdt": 0.1}}, ["noise.q_sdt: unknown key"]),
    ({"plant__dampin": 0.1}, ["plant.dampin: unknown key"]),
    ({"limits": {"loop_closure": 0}}, ["limits.loop_closure", "got 0", "greater than 0"]),
    ({"plant__integrator": "Verlet"}, ["plant.integrator", "'Verlet'", "'RK4', 'implicitfast'"]),
    ({"timestep": 0.02}, ["timestep", "0.02", "less than or equal to 0.01"]),
    (
        {"controllers__2__fuzzy__scaling__e": [0.1, -1.0, 0.1]},
        ["controllers[2].fuzzy.scaling.e[1]", "-1.0", "greater than 0"],
    ),
    (
        {"faults": {"payload_changes": [{"time": 1.0, "extra_kg": 20.0}]}},
        ["faults.payload_changes[0].extra_kg", "20.0", "less than or equal to 10"],
    ),
    (
        {"faults": {"actuator_losses": [{"time": 1.0, "joint": 4}]}},
        ["faults.actuator_losses[0].joint", "4", "less than or equal to 3"],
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
