"""The public API of the package (delta_sim/__init__.py): every name in __all__ is the object
of the module it comes from, the type checker sees the same names, `import delta_sim` loads
no heavy dependency, the user-controller arguments of run() fail with clear messages, and the
numpydoc Examples of the entry points run (doctest)."""

from __future__ import annotations

import ast
import doctest
import importlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import delta_sim

ROOT = Path(__file__).parent.parent
HEAVY = ("mujoco", "numba", "rerun", "matplotlib", "pydantic", "scipy")


def test_every_public_name_is_its_modules_object() -> None:
    lazy = delta_sim._LAZY
    assert set(lazy) <= set(delta_sim.__all__)
    for name in delta_sim.__all__:
        value = getattr(delta_sim, name)
        if name in lazy:
            assert value is getattr(importlib.import_module(lazy[name]), name), name
    assert set(delta_sim.__all__) <= set(dir(delta_sim))
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        _ = delta_sim.no_such_name  # type: ignore[attr-defined]


def test_type_checker_sees_the_lazy_names() -> None:
    """The TYPE_CHECKING imports of __init__.py name exactly the lazy names, from the same
    modules (so mypy and an editor resolve what run time resolves)."""
    tree = ast.parse((ROOT / "delta_sim" / "__init__.py").read_text())
    block = next(
        n
        for n in tree.body
        if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING"
    )
    seen = {
        alias.name: node.module
        for node in block.body
        if isinstance(node, ast.ImportFrom)
        for alias in node.names
    }
    assert seen == delta_sim._LAZY


def test_import_is_cheap() -> None:
    """A fresh interpreter: `import delta_sim` loads none of the heavy packages; the first
    use of a name loads what it needs."""
    code = (
        "import sys, delta_sim; "
        f"print([m for m in {HEAVY!r} if m in sys.modules]); "
        "delta_sim.load_scenario; "
        "print('pydantic' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split("\n")
    assert out[0] == "[]" and out[1] == "True"


class _Hold:
    kind = "hold_still"

    def reset(self) -> None:
        pass

    def __call__(self, q, qdot, ref, dt):  # type: ignore[no-untyped-def]
        return np.zeros(3)


@pytest.fixture(scope="module")
def short() -> delta_sim.Scenario:
    return delta_sim.load_scenario(ROOT / "scenarios" / "nominal.yaml").replace(duration=0.02)


def test_run_rejects_bad_user_controllers(short) -> None:
    with pytest.raises(ValueError, match="run name 'pd' is already a controller of scenario"):
        delta_sim.run(short, {"pd": _Hold()})
    with pytest.raises(ValueError, match=r"run name 'my run': 1 to 40 letters"):
        delta_sim.run(short, {"my run": _Hold()})
    with pytest.raises(TypeError, match=r"controller 'x' \(object\) is not a delta_sim Controller"):
        delta_sim.run(short, {"x": object()})  # type: ignore[dict-item]
    with pytest.raises(ValueError, match="no run left"):
        delta_sim.run(short, scenario_controllers=False)


def test_user_controller_replaces_scenario_runs_and_one_object_runs_twice(short) -> None:
    """scenario_controllers=False: only the user's runs; the same object under two names
    gets its own copy per run (equal results, both recorded in the resolved scenario)."""
    hold = _Hold()
    results = delta_sim.run(short, {"a": hold, "b": hold}, scenario_controllers=False)
    assert [r.controller for r in results.results] == ["a", "b"]
    np.testing.assert_array_equal(results["a"].q, results["b"].q)
    resolved = results.resolved()
    assert [(c["name"], c["kind"]) for c in resolved["controllers"]] == [
        ("a", "hold_still"),
        ("b", "hold_still"),
    ]
    # zero torque: the robot falls under gravity, the applied torque recorded is zero
    assert not results["a"].tau.any()


def test_user_torque_is_recorded_as_the_actuators_apply_it(short) -> None:
    """A user controller need not saturate: the plant does, and the recording says what the
    actuators gave (the torque limit), the command beside it."""

    class Shove(_Hold):
        kind = "shove"

        def __call__(self, q, qdot, ref, dt):  # type: ignore[no-untyped-def]
            return delta_sim.ControlOutput(tau=np.array([50.0, -50.0, 0.0]))

    run = delta_sim.run(short, {"shove": Shove()}, scenario_controllers=False)["shove"]
    limit = short.plant.torque_limit
    np.testing.assert_array_equal(run.tau[0], [limit, -limit, 0.0])
    np.testing.assert_array_equal(run.tau_command[0], [50.0, -50.0, 0.0])


class _Returns(_Hold):
    """A controller that returns the same value at every step."""

    kind = "fixed_output"

    def __init__(self, value: object) -> None:
        self.value = value

    def __call__(self, q, qdot, ref, dt):  # type: ignore[no-untyped-def]
        return self.value


BAD_OUTPUTS = {
    "5-vector": (np.zeros(5), ["shape (5,)", "shape (3,)"]),
    "scalar": (0.5, ["shape ()", "shape (3,)"]),
    "1-vector": (np.zeros(1), ["shape (1,)", "shape (3,)"]),
    "column": (np.zeros((3, 1)), ["shape (3, 1)", "shape (3,)"]),
    "batch of two": (np.zeros((2, 3)), ["shape (2, 3)", "shape (3,)"]),
    "list of 4": ([1.0, 2.0, 3.0, 4.0], ["a list of shape (4,)"]),
    "complex": (np.array([1, 2, 3], dtype=complex), ["complex128", "real numbers"]),
    "booleans": (np.array([True, False, True]), ["bool", "real numbers"]),
    "text": ("abc", ["a str 'abc'"]),
    "nothing": (None, ["None"]),
    "ragged": ([1.0, [2.0, 3.0], 4.0], ["a list that is not an array"]),
    "command of 5": (delta_sim.ControlOutput(tau=np.zeros(3), tau_command=np.zeros(5)),
                     ["tau_command", "shape (5,)", "shape (3,)"]),
    "gains of 5": (delta_sim.ControlOutput(tau=np.zeros(3), gains=np.zeros(5)),
                   ["gains", "shape (3, 3)"]),
    "tau of 5": (delta_sim.ControlOutput(tau=np.zeros(5)), ["tau in its output", "shape (3,)"]),
    "text signal": (delta_sim.ControlOutput(tau=np.zeros(3), signals={"x": "high"}),
                    ["signal 'x'", "a str 'high'"]),
}  # fmt: skip


@pytest.mark.parametrize("name", list(BAD_OUTPUTS))
def test_a_user_controller_output_of_the_wrong_shape_or_type_stops_its_run_saying_so(
    name, short
) -> None:
    value, fragments = BAD_OUTPUTS[name]
    results = delta_sim.run(short, {"bad": _Returns(value), "good": _Hold()})
    by_name = {m.controller: m for m in results.metrics}
    bad = by_name["bad"]
    assert bad.status == "diverged" and not results.complete
    assert "_Returns" in bad.message and "'fixed_output'" in bad.message, bad.message
    assert "returned" in bad.message and "expected" in bad.message, bad.message
    for fragment in fragments:
        assert fragment in bad.message, bad.message
    assert "the controller raised" not in bad.message, bad.message  # the loop's check, not it
    # every other run goes on to its end
    assert all(m.status == "complete" for n, m in by_name.items() if n != "bad"), by_name
    assert results["good"].n == results["pd"].n


def test_a_user_controller_with_integer_torques_or_a_list_is_accepted(short) -> None:
    alone = {"scenario_controllers": False}
    ints = delta_sim.run(short, {"ints": _Returns(np.array([1, -1, 0]))}, **alone)
    listed = delta_sim.run(short, {"list": _Returns([1.0, -1.0, 0.0])}, **alone)
    assert ints.complete and listed.complete
    np.testing.assert_array_equal(ints["ints"].tau, listed["list"].tau)


def test_check_output_takes_a_batch_of_torques_when_asked() -> None:
    from delta_sim.control.output import check_output

    out = check_output(np.ones((2, 3), dtype=np.int64), runs=2)
    assert out.tau.dtype == np.float64 and out.tau.shape == (2, 3)
    with pytest.raises(ValueError, match=r"shape \(3,\).*expected .*shape \(2, 3\)"):
        check_output(np.ones(3), runs=2)
    gains = np.zeros((2, 3, 3))
    assert check_output(delta_sim.ControlOutput(tau=np.ones((2, 3)), gains=gains), 2).gains.shape


def test_a_user_controller_whose_reset_raises_stops_only_its_run(short) -> None:
    class NoReset(_Hold):
        def reset(self) -> None:
            raise RuntimeError("cannot reset")

    results = delta_sim.run(short, {"stuck": NoReset()})
    by_name = {m.controller: m for m in results.metrics}
    assert by_name["stuck"].status == "diverged", by_name["stuck"]
    assert "reset() raised RuntimeError: cannot reset" in by_name["stuck"].message
    assert all(m.status == "complete" for n, m in by_name.items() if n != "stuck")


def test_a_non_finite_user_torque_marks_only_its_run_diverged(short) -> None:
    results = delta_sim.run(short, {"nan": _Returns(np.array([np.nan, 0.0, 0.0]))})
    by_name = {m.controller: m for m in results.metrics}
    assert by_name["nan"].status == "diverged" and "non-finite torque" in by_name["nan"].message
    assert all(m.status == "complete" for n, m in by_name.items() if n != "nan")


DOCTESTED = (
    "delta_sim",
    "delta_sim.experiment.runner",
    "delta_sim.experiment.scenario",
    "delta_sim.sim.metrics",
    "delta_sim.control.computed_torque",
    "delta_sim.recording.reader",
)


@pytest.mark.parametrize("name", DOCTESTED)
def test_docstring_examples_run(name, monkeypatch) -> None:
    monkeypatch.chdir(ROOT)  # the examples name scenario files relative to the repository
    module = importlib.import_module(name)
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    result = doctest.testmod(module, optionflags=flags, report=True)
    assert result.attempted > 0 and result.failed == 0, result


def test_entry_points_have_examples() -> None:
    from delta_sim.control import computed_torque as control
    from delta_sim.experiment import runner as experiment
    from delta_sim.experiment import scenario
    from delta_sim.recording import reader
    from delta_sim.sim import metrics

    for f in (
        experiment.run,
        experiment.write_results,
        scenario.load_scenario,
        reader.read_recording,
        metrics.metrics_of,
        control.Controller,
    ):
        assert "Examples\n    --------\n    >>>" in (f.__doc__ or ""), f.__qualname__


def test_run_of_a_file_remembers_it_for_the_metrics_file(tmp_path) -> None:
    text = (
        (ROOT / "scenarios" / "nominal.yaml").read_text().replace("duration: 4.0", "duration: 0.02")
    )
    path = tmp_path / "short.yaml"
    path.write_text(text)
    results = delta_sim.run(path, {"hold": _Hold()})
    _, metrics_file = delta_sim.write_results(results, tmp_path / "out")
    document = json.loads(metrics_file.read_text())
    assert document["scenario_file"] == str(path) and document["scenario"]["duration"] == 0.02
    assert [r["controller"] for r in document["runs"]] == [
        "pd",
        "pid",
        "fuzzy_pd",
        "fuzzy_pid",
        "hold",
    ]
