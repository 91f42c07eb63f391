"""Study files: field paths in the scenario's vocabulary, errors that name the closest valid
path, grid and Monte Carlo expansion, and seeded sampling checked against the distributions."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from delta_sim.experiment.scenario import load_scenario
from delta_sim.study.paths import apply_values, get_path, parse_path, valid_paths
from delta_sim.study.schema import Choice, LogUniform, Normal, RandomSection, StudyError, Uniform
from delta_sim.study.spec import (
    is_suite,
    load_study,
    load_suite,
    parse_study,
    read_yaml,
    sample_values,
    variant_seed,
)

ROOT = Path(__file__).parent.parent
BASE = str(ROOT / "scenarios" / "disturbance.yaml")


def study(**kind) -> dict:
    return {"name": "s", "scenario": BASE, "set": {"duration": 0.2}, **kind}


def test_paths_parse_keys_indices_names_and_wildcards() -> None:
    assert parse_path("controllers[pd].gains.kp") == ("controllers", "=pd", "gains", "kp")
    assert parse_path("controllers.0.gains.kp") == ("controllers", 0, "gains", "kp")
    assert parse_path("disturbances[0].magnitude[*]") == ("disturbances", 0, "magnitude", "*")
    with pytest.raises(KeyError, match="malformed"):
        parse_path("plant..payload")


def test_a_varied_value_reaches_only_the_named_field() -> None:
    s = parse_study(study(grid={"controllers[pid].gains.kp": [50.0]}))
    (variant,) = s.variants()
    base = load_scenario(BASE)
    by_name = {c["name"]: c for c in variant.data["controllers"]}
    assert by_name["pid"]["gains"]["kp"] == 50.0
    for spec in base.controllers:
        if spec.name != "pid":
            assert by_name[spec.name]["gains"]["kp"] == spec.gains.kp
    assert variant.data["duration"] == 0.2


def test_index_and_name_address_the_same_controller() -> None:
    by_index = parse_study(study(grid={"controllers.1.gains.kd": [7.0]}))
    by_name = parse_study(study(grid={"controllers[pid].gains.kd": [7.0]}))
    assert next(by_index.variants()).data == next(by_name.variants()).data


def test_one_element_of_a_per_joint_gain_broadcasts_the_others() -> None:
    s = parse_study(study(grid={"controllers[pd].gains.kp[1]": [100.0]}))
    pd = next(c for c in next(s.variants()).data["controllers"] if c["name"] == "pd")
    assert pd["gains"]["kp"] == [85.0, 100.0, 85.0]


def test_wildcard_sets_every_element() -> None:
    s = parse_study(study(grid={"disturbances[0].magnitude[*]": [0.5]}))
    assert next(s.variants()).data["disturbances"][0]["magnitude"] == [0.5, 0.5, 0.5]


@pytest.mark.parametrize(
    ("path", "closest"),
    [
        ("plant.paylod", "plant.payload"),
        ("controllers[pd].gains.kq", "controllers[pd].gains.kp"),
        ("disturbances[0].magnitud", "disturbances[0].magnitude"),
        ("control_rat", "control_rate"),
        ("controllers[pdd].gains.kp", "controllers[pd].gains.kp"),
    ],
)
def test_an_unknown_path_names_the_closest_valid_one(path: str, closest: str) -> None:
    with pytest.raises(StudyError) as info:
        parse_study(study(grid={path: [1.0]}))
    message = str(info.value)
    assert repr(path) in message and repr(closest) in message


def test_a_bad_value_is_a_scenario_error_naming_field_and_value() -> None:
    with pytest.raises(StudyError) as info:
        parse_study(study(grid={"plant.payload": [0.1, -1.0]}))
    assert "plant.payload" in str(info.value) and "-1.0" in str(info.value)


def test_exactly_one_of_grid_random_tune() -> None:
    with pytest.raises(StudyError, match="exactly one of grid, random, tune"):
        parse_study(study())
    with pytest.raises(StudyError, match="unknown key"):
        parse_study(study(grid={"plant.payload": [0.1]}, sweep={}))


def test_grid_is_the_product_of_the_lists_in_order() -> None:
    s = parse_study(
        study(grid={"plant.payload": [0.0, 0.1], "control_rate": [500.0, 1000.0, 250.0]})
    )
    variants = list(s.variants())
    assert s.count() == 6 == len(variants)
    got = [(v.data["plant"]["payload"], v.data["control_rate"]) for v in variants]
    assert got == [(p, r) for p in (0.0, 0.1) for r in (500.0, 1000.0, 250.0)]
    assert {v.data["seed"] for v in variants} == {0}


def test_monte_carlo_is_reproducible_and_sample_i_ignores_the_count() -> None:
    params = {"plant.payload": {"dist": "uniform", "low": 0.0, "high": 0.2}}
    a = parse_study(study(random={"samples": 5, "seed": 3, "parameters": params}))
    b = parse_study(study(random={"samples": 8, "seed": 3, "parameters": params}))
    c = parse_study(study(random={"samples": 5, "seed": 4, "parameters": params}))
    va, vb, vc = (list(s.variants()) for s in (a, b, c))
    assert [v.data for v in va] == [v.data for v in vb[:5]]
    assert [v.values for v in va] != [v.values for v in vc]
    seeds = [v.data["seed"] for v in vb]
    assert len(set(seeds)) == len(seeds)
    assert seeds[2] == variant_seed(3, 2)


def _draws(dist, n: int = 4000) -> np.ndarray:
    section = RandomSection(samples=n, seed=11, parameters={"x": dist})
    return np.array([sample_values(section, i)["x"] for i in range(n)], dtype=float)


def test_uniform_and_log_uniform_draws_have_their_moments() -> None:
    x = _draws(Uniform(dist="uniform", low=2.0, high=6.0))
    assert x.min() >= 2.0 and x.max() <= 6.0
    assert abs(x.mean() - 4.0) < 4 * (4 / math.sqrt(12)) / math.sqrt(x.size)
    y = np.log(_draws(LogUniform(dist="log_uniform", low=1.0, high=100.0)))
    half = math.log(100.0) / 2
    assert abs(y.mean() - half) < 4 * (2 * half / math.sqrt(12)) / math.sqrt(y.size)


def test_truncated_normal_stays_in_bounds_and_matches_its_mean() -> None:
    x = _draws(Normal(dist="normal", mean=1.0, std=0.5, low=0.5, high=1.5))
    assert x.min() >= 0.5 and x.max() <= 1.5
    assert abs(x.mean() - 1.0) < 4 * 0.5 / math.sqrt(x.size)  # symmetric truncation
    # Var of N(0, 1) truncated to [-1, 1]: 1 - 2 phi(1) / (2 Phi(1) - 1)
    phi = math.exp(-0.5) / math.sqrt(2 * math.pi)
    big_phi = 0.5 * (1 + math.erf(1 / math.sqrt(2)))
    var = 0.25 * (1 - 2 * phi / (2 * big_phi - 1))
    assert abs(x.var() - var) < 0.1 * var


def test_weighted_choice_frequencies() -> None:
    section = RandomSection(
        samples=1,
        seed=5,
        parameters={"x": Choice(dist="choice", values=["a", "b"], weights=[1.0, 3.0])},
    )
    picks = [sample_values(section, i)["x"] for i in range(4000)]
    share = picks.count("b") / len(picks)
    assert abs(share - 0.75) < 4 * math.sqrt(0.75 * 0.25 / len(picks))


def test_shipped_studies_load() -> None:
    for path in sorted((ROOT / "studies").glob("*.yaml")):
        s = load_suite(path) if is_suite(read_yaml(path)) else load_study(path)
        assert s.name == path.stem
    for path in sorted((ROOT / "studies" / "table4").glob("*.yaml")):
        assert load_study(path).name == f"fit_table4_{path.stem}"


def test_the_table4_suite_lists_every_reading_once_with_at_most_three_parameters() -> None:
    suite = load_suite(ROOT / "studies" / "fit_table4.yaml")
    readings = sorted(p.stem for p in (ROOT / "scenarios" / "table4").glob("*.yaml"))
    assert sorted(s.base.name for s in suite.studies) == readings
    for s in suite.studies:
        assert s.spec.tune is not None and len(s.spec.tune.parameters) <= 3


def _suite(tmp_path: Path, studies: list[str], report: str | None = "table4") -> Path:
    path = tmp_path / "suite.yaml"
    path.write_text(yaml.safe_dump({"name": "suite", "studies": studies, "report": report}))
    return path


def test_a_suite_names_what_is_wrong(tmp_path: Path) -> None:
    grid = tmp_path / "g.yaml"
    grid.write_text(yaml.safe_dump(study(grid={"duration": [0.1, 0.2]})))
    with pytest.raises(StudyError, match=r"g\.yaml is a grid study"):
        load_suite(_suite(tmp_path, ["g.yaml"]))
    assert len(load_suite(_suite(tmp_path, ["g.yaml"], None)).studies) == 1
    each = tmp_path / "e.yaml"
    tune = {"trials": 1, "parameters": {"controllers[*].gains.kp": {"low": 10, "high": 90}}}
    each.write_text(yaml.safe_dump(study(tune=tune)))
    with pytest.raises(StudyError, match="tuned in mode each"):
        load_suite(_suite(tmp_path, ["e.yaml"]))
    with pytest.raises(StudyError, match=r"missing\.yaml: no such file"):
        load_suite(_suite(tmp_path, ["missing.yaml"]))
    copy = tmp_path / "h.yaml"
    copy.write_text(grid.read_text())
    with pytest.raises(StudyError, match="share a name"):
        load_suite(_suite(tmp_path, ["g.yaml", "h.yaml"], None))
    with pytest.raises(StudyError, match="listed once"):
        load_suite(_suite(tmp_path, ["g.yaml", "g.yaml"], None))
    assert is_suite({"studies": ["a"]}) and not is_suite({"studies": ["a"], "scenario": "x"})
    typo = tmp_path / "typo.yaml"
    typo.write_text(yaml.safe_dump({"name": "t", "studies": ["g.yaml"], "reprot": "table4"}))
    with pytest.raises(StudyError, match="invalid suite"):
        load_suite(typo)


BASE_DATA = load_scenario(BASE).resolved()
NUMERIC_PATHS = sorted(
    p
    for p in valid_paths(BASE_DATA)
    if isinstance(get_path(BASE_DATA, p), float) and not isinstance(get_path(BASE_DATA, p), bool)
)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(NUMERIC_PATHS), st.floats(-1e3, 1e3, allow_nan=False))
def test_set_then_get_returns_the_value_and_touches_nothing_else(path: str, value: float) -> None:
    data = apply_values(BASE_DATA, {path: value})
    assert get_path(data, path) == value
    for other in NUMERIC_PATHS:
        if other != path and not other.startswith(path) and not path.startswith(other):
            assert get_path(data, other) == get_path(BASE_DATA, other)


@pytest.mark.parametrize(
    ("kind", "runs"),
    [
        ({"grid": {"plant.payload": [0.001 * i for i in range(100_000)]}}, 400_000),
        ({"grid": {"plant.payload": [0.0, 0.1] * 50, "seed": list(range(1000))}}, 400_000),
        ({"random": {"samples": 1_000_000, "seed": 1,
                     "parameters": {"plant.payload": {"dist": "uniform", "low": 0.0,
                                                      "high": 0.1}}}}, 4_000_000),
        ({"tune": {"trials": 100_000, "controllers": ["pd", "pid"], "parameters": {
            "controllers[*].gains.kp": {"low": 20.0, "high": 400.0}}}}, 200_004),
    ],
    ids=["grid", "grid product", "monte carlo", "tune"],
)  # fmt: skip
def test_a_study_too_large_to_summarise_is_refused_before_anything_runs(kind, runs) -> None:
    import time

    start = time.monotonic()
    with pytest.raises(StudyError) as exc:
        parse_study(study(**kind))
    message = str(exc.value)
    assert f"{runs} runs" in message and "GB" in message and "at most" in message, message
    assert time.monotonic() - start < 20  # refused before each value is checked


def test_a_disturbance_swept_past_the_end_of_the_runs_is_warned_about() -> None:
    """Grid points whose disturbance starts at or after the end of the 0.2 s runs give the
    same results as no disturbance: the study says so, naming the field, value and duration."""
    late = parse_study(study(grid={"disturbances[0].profile.start": [0.05, 0.2, 0.5]}))
    (message,) = late.warnings
    assert "grid.disturbances[0].profile.start = 0.2, 0.5" in message
    assert "disturbances[0] starts at 0.2 s" in message and "duration 0.2 s" in message
    assert "0.05" not in message
    # A swept magnitude of a disturbance that starts after the end: every point is the same.
    magnitude = study(grid={"disturbances[0].magnitude[*]": [0.5, 1.0]})
    magnitude["set"] = {"duration": 0.2, "disturbances[0].profile.start": 1.0}
    (message,) = parse_study(magnitude).warnings
    assert "grid.disturbances[0].magnitude[*] = 0.5, 1.0" in message
    assert "starts at 1 s" in message and "duration 0.2 s" in message
    # A Monte Carlo start whose upper end is past the end of the runs.
    start = {"dist": "uniform", "low": 0.05, "high": 0.3}
    mc = study(
        random={"samples": 2, "seed": 1, "parameters": {"disturbances[0].profile.start": start}}
    )
    (message,) = parse_study(mc).warnings
    assert "random.disturbances[0].profile.start = 0.3" in message and "samples" in message
    # Within the runs, or a field that does not move the disturbance: no warning.
    assert parse_study(study(grid={"disturbances[0].profile.start": [0.05, 0.1]})).warnings == ()
    assert parse_study(study(grid={"plant.payload": [0.0, 0.1]})).warnings == ()


def test_a_preset_set_by_a_study_fills_the_fields_the_base_left_at_their_defaults() -> None:
    """The base scenario is a dump with every default filled in; a preset set on it by `set:`
    or a grid must still give its values (a dump's defaults are not "given beside the preset"),
    while a field the study sets beside it wins. Compared with the preset written in a file."""
    from delta_sim.experiment.scenario import parse_scenario

    base = load_scenario(BASE).replace(duration=0.2)
    by_file = parse_scenario(
        {**base.resolved(), "sensing": {"preset": "industrial"},
         "actuation": {"preset": "industrial"}}
    )  # fmt: skip
    s = parse_study(
        {
            **study(grid={"seed": [1]}),
            "set": {
                "duration": 0.2,
                "sensing.preset": "industrial",
                "actuation.preset": "industrial",
            },
        }
    )
    assert s.base.sensing == by_file.sensing
    assert s.base.plant_spec().actuation == by_file.plant_spec().actuation
    kept = parse_study(
        {
            **study(grid={"seed": [1]}),
            "set": {
                "duration": 0.2,
                "sensing.preset": "industrial",
                "sensing.encoder_counts": 4096,
            },
        }
    )
    assert kept.base.sensing.encoder_counts == 4096
    assert kept.base.sensing.velocity.estimator == "filtered"
    swept = parse_study(study(grid={"actuation.preset": ["ideal", "industrial"]}))
    ideal, industrial = (v.data["actuation"] for v in swept.variants())
    assert ideal["delay"] == 0.0 and industrial["delay"] == 0.001
    assert industrial["torque_noise"] == 0.1


def test_a_variant_whose_payload_change_leaves_no_platform_mass_fails_on_its_own() -> None:
    """The plant check's verdict depends on the payload changes too: a variant that changes
    only the payload change's size is checked on its own, not given the verdict of one with
    the same plant (the study's memo)."""
    light = {"plant.robot.masses.m_p": 0.2,
             "faults.payload_changes": [{"time": 0.1, "extra_kg": -0.1}]}  # fmt: skip
    with pytest.raises(StudyError, match=r"extra_kg = -0\.2 kg would leave .* at 0 kg"):
        parse_study(study(set=light, grid={"faults.payload_changes[0].extra_kg": [-0.1, -0.2]}))
    s = parse_study(study(set=light, grid={"faults.payload_changes[0].extra_kg": [-0.1, -0.15]}))
    list(s.variants())
    assert sum(key[0] == "plant" for key in s.checked) == 2


def test_each_distinct_reference_and_plant_is_checked_once_and_none_is_skipped() -> None:
    """Variants that share a reference and a plant (a gain sweep) are checked once (the
    study's memo); a variant whose reference differs is checked on its own, so an
    unreachable one still fails, naming it, after reachable ones were checked."""
    gains = parse_study(study(grid={"controllers[pd].gains.kp": [40.0, 50.0, 60.0, 70.0]}))
    list(gains.variants())
    kinds = [key[0] for key in gains.checked]
    assert kinds.count("reference") == 1 and kinds.count("plant") == 1
    hold = {"kind": "hold", "point": [0.0, 0.0, -0.29]}
    with pytest.raises(StudyError, match=r"trajectory.point\[2\].*-0\.9") as info:
        s = parse_study(study(
            set={"duration": 0.2, "trajectory": hold},
            grid={"trajectory.point[2]": [-0.29, -0.3, -0.9]},
        ))  # fmt: skip
        list(s.variants())
    assert "reference" in str(info.value) or "reach" in str(info.value)
