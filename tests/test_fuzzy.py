"""The vectorised Mamdani engine against scikit-fuzzy 0.5.0, its own reference implementation.

Every numerical expectation comes from scikit-fuzzy (``ControlSystemSimulation``,
``skfuzzy.trimf``, ``skfuzzy.defuzz``) or from the paper's printed Table III, never from
numbers produced by ``delta_sim.control.fuzzy`` itself.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest
import skfuzzy
from hypothesis import given, settings
from hypothesis import strategies as st

from delta_sim.control.fuzzy import (
    PAPER_RULES,
    TERM_ABC,
    TERMS,
    FuzzyEngine,
    FuzzySystem,
    engine_for,
)
from tests.skfuzzy_oracle import SkfuzzyOracle, skfuzzy_evaluate, to_skfuzzy

pytestmark = [
    # Every test runs with the compiled kernels and on the pure numpy path (tests/conftest.py).
    pytest.mark.usefixtures("kernel_path"),
    # skfuzzy 0.5.0 calls np.maximum(a, b, out) with `out` positional, deprecated in numpy 2.4.
    pytest.mark.filterwarnings(
        "ignore:Passing more than 2 positional arguments:DeprecationWarning"
    ),
]

TOL = 1e-9

# Table III as printed in the paper: rows e from PB down to NB, columns edot from NB to PB.
PRINTED_TABLE_III = """
e \\ edot  NB  NM  NS  ZO  PS  PM  PB
PB        ZO  PS  PM  PB  PB  PB  PB
PM        NS  ZO  PS  PM  PB  PB  PB
PS        NM  NS  ZO  PS  PM  PB  PB
ZO        NB  NM  NS  ZO  PS  PM  PB
NS        NB  NB  NM  NS  ZO  PS  PM
NM        NB  NB  NB  NM  NS  ZO  PS
NB        NB  NB  NB  NB  NM  NS  ZO
"""

PEAKS = (-1.0, -2.0 / 3.0, -1.0 / 3.0, 0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0)


def _printed_rules() -> dict[tuple[str, str], str]:
    lines = [line.split() for line in PRINTED_TABLE_III.strip().splitlines()]
    columns = lines[0][3:]
    return {
        (row[0], col): out for row in lines[1:] for col, out in zip(columns, row[1:], strict=True)
    }


@pytest.fixture(scope="module")
def engine() -> FuzzyEngine:
    return FuzzyEngine()


@pytest.fixture(scope="module")
def oracle() -> SkfuzzyOracle:
    return SkfuzzyOracle(FuzzySystem())


def _compare(engine: FuzzyEngine, oracle: SkfuzzyOracle, e: np.ndarray, edot: np.ndarray) -> float:
    """Max |engine - skfuzzy| over the pairs; the engine evaluates them all in one call."""
    ours = engine.evaluate(e, edot)
    theirs = np.array([oracle(a, b) for a, b in zip(e, edot, strict=True)])
    assert ours.shape == theirs.shape
    return float(np.max(np.abs(ours - theirs)))


# --- the rule table -------------------------------------------------------------------------


def test_paper_rules_are_the_printed_table() -> None:
    printed = _printed_rules()
    assert len(printed) == 49
    for i, te in enumerate(TERMS):
        for j, td in enumerate(TERMS):
            assert PAPER_RULES[i][j] == printed[(te, td)], (te, td)


def test_rule_table_is_antisymmetric() -> None:
    idx = {name: k for k, name in enumerate(TERMS)}
    for i in range(7):
        for j in range(7):
            assert idx[PAPER_RULES[6 - i][6 - j]] == 6 - idx[PAPER_RULES[i][j]], (i, j)


def test_rule_table_is_monotone_along_rows_and_columns() -> None:
    table = np.array([[TERMS.index(name) for name in row] for row in PAPER_RULES])
    assert np.all(np.diff(table, axis=0) >= 0)  # increasing e
    assert np.all(np.diff(table, axis=1) >= 0)  # increasing edot


# --- the system definition given to skfuzzy -------------------------------------------------


def test_skfuzzy_system_has_the_paper_terms_and_rules() -> None:
    ctrl = to_skfuzzy(FuzzySystem())
    variables = {v.label: v for v in ctrl.fuzzy_variables}
    assert set(variables) == {"e", "edot", "u"}
    for var in variables.values():
        np.testing.assert_array_equal(var.universe, np.linspace(-1, 1, 241))
        assert list(var.terms) == list(TERMS)
        # Triangles of the brief, evaluated by skfuzzy: 1 at its own peak, 0 at the others,
        # 1/2 half-way to a neighbour (half-triangles at the ends).
        for k, name in enumerate(TERMS):
            mf = var.terms[name].mf
            at_peaks = skfuzzy.interp_membership(var.universe, mf, np.array(PEAKS))
            np.testing.assert_allclose(at_peaks, np.eye(7)[k], atol=1e-12)
            halfway = [(PEAKS[k] + PEAKS[m]) / 2 for m in (k - 1, k + 1) if 0 <= m < 7]
            got = skfuzzy.interp_membership(var.universe, mf, np.array(halfway))
            np.testing.assert_allclose(got, 0.5, atol=1e-12)
    assert variables["u"].defuzzify_method == "centroid"

    printed = _printed_rules()
    seen = {}
    for rule in ctrl.rules:
        terms = {t.parent.label: t.label for t in rule.antecedent_terms}
        (consequent,) = rule.consequent
        assert consequent.term.parent.label == "u" and consequent.weight == 1.0
        seen[(terms["e"], terms["edot"])] = consequent.term.label
    assert seen == printed


def test_memberships_are_bit_identical_to_skfuzzy_trimf() -> None:
    for n in (241, 201, 13):
        system = FuzzySystem(n_points=n)
        ctrl = to_skfuzzy(system)
        u = next(v for v in ctrl.fuzzy_variables if v.label == "u")
        expected = np.stack([u.terms[name].mf for name in TERMS])
        np.testing.assert_array_equal(system.memberships(), expected)


def test_the_seven_terms_are_the_standard_triangular_partition_of_the_universe() -> None:
    # Written out, not taken from TERM_ABC (the skfuzzy oracle is built from TERM_ABC, so it
    # cannot see a wrong term): seven triangles with peaks every 1/3 on [-1, 1], each reaching
    # zero at its neighbours' peaks, the end terms halved at the universe's edges.
    peaks = [-1.0, -2 / 3, -1 / 3, 0.0, 1 / 3, 2 / 3, 1.0]
    expected = [(peaks[max(k - 1, 0)], peaks[k], peaks[min(k + 1, 6)]) for k in range(7)]
    assert expected[0] == (-1.0, -1.0, -2 / 3) and expected[6] == (2 / 3, 1.0, 1.0)
    np.testing.assert_allclose(np.array(TERM_ABC), np.array(expected), rtol=0, atol=1e-15)
    # A partition of unity: at every point of the universe the memberships add up to one.
    for n in (241, 61, 13):
        np.testing.assert_allclose(FuzzySystem(n_points=n).memberships().sum(axis=0), 1.0)


# --- engine == skfuzzy ----------------------------------------------------------------------


def test_engine_equals_skfuzzy_on_many_inputs(engine: FuzzyEngine, oracle: SkfuzzyOracle) -> None:
    rng = np.random.default_rng(20261213)
    peaks = np.array(PEAKS)
    grid = np.linspace(-1, 1, 241)
    mids = (peaks[:-1] + peaks[1:]) / 2
    side = np.linspace(-1, 1, 13)
    pairs = [
        # every combination of term peaks (= every triangle breakpoint on the universe)
        *[(a, b) for a in peaks for b in peaks],
        # the universe edges against a sweep of the other input
        *[(s, b) for s in (-1.0, 1.0) for b in side],
        *[(a, s) for s in (-1.0, 1.0) for a in side],
        # half-way between peaks: equal cuts of two neighbouring terms
        *[(a, b) for a in mids for b in mids],
        # exactly on grid points, and a hair off the breakpoints
        *rng.choice(grid, size=(40, 2)),
        *(rng.choice(peaks, size=(20, 2)) + rng.choice([-1e-12, 1e-12], size=(20, 2))),
        # random interior points
        *rng.uniform(-1, 1, size=(300, 2)),
        # outside the universe: clipped to its bounds by skfuzzy
        *[(v, b) for v in (-10.0, -1.5, 1.5, 10.0) for b in rng.uniform(-1, 1, 8)],
        *[(a, v) for v in (-10.0, -1.5, 1.5, 10.0) for a in rng.uniform(-1, 1, 7)],
    ]
    e, edot = np.array(pairs, dtype=float).T
    assert len(e) >= 500
    diff = _compare(engine, oracle, e, edot)
    assert diff <= TOL, f"max |engine - skfuzzy| = {diff:.3e}"


def test_engine_equals_skfuzzy_with_201_points() -> None:
    # 200 is not divisible by 6: most breakpoints fall between grid points.
    system = FuzzySystem(n_points=201)
    rng = np.random.default_rng(201)
    peaks = np.array(PEAKS)
    pairs = [*rng.choice(peaks, size=(15, 2)), *rng.uniform(-1.2, 1.2, size=(35, 2))]
    e, edot = np.array(pairs).T
    diff = _compare(FuzzyEngine(system), SkfuzzyOracle(system), e, edot)
    assert diff <= TOL, f"max |engine - skfuzzy| = {diff:.3e}"


def test_engine_equals_skfuzzy_for_other_rule_tables() -> None:
    # A table concluding only ZO (six output terms never fire: skfuzzy skips them) and a
    # random table: the engine is not specialised to Table III.
    rng = np.random.default_rng(7)
    tables = [
        tuple(("ZO",) * 7 for _ in range(7)),
        tuple(tuple(rng.choice(TERMS, size=7)) for _ in range(7)),
    ]
    for rules in tables:
        system = FuzzySystem(n_points=61, rules=rules)
        e, edot = rng.uniform(-1.1, 1.1, size=(2, 12))
        diff = _compare(FuzzyEngine(system), SkfuzzyOracle(system), e, edot)
        assert diff <= TOL, f"max |engine - skfuzzy| = {diff:.3e} for {rules}"


def test_engine_equals_skfuzzy_for_a_lopsided_table_that_leaves_five_terms_unused() -> None:
    # ZO everywhere but the e = PS row (PS): five output terms never fire, and they sit on one
    # side only, so a wrong (non-zero) cut for an unused term shifts the centroid; a table
    # symmetric about ZO would hide it. A grid through every pair of term peaks reaches each
    # pair of e and edot terms at full degree.
    rules = tuple(("PS",) * 7 if name == "PS" else ("ZO",) * 7 for name in TERMS)
    system = FuzzySystem(n_points=61, rules=rules)
    e, edot = (g.ravel() for g in np.meshgrid(PEAKS, np.array(PEAKS) + 0.05))
    diff = _compare(FuzzyEngine(system), SkfuzzyOracle(system), e, edot)
    assert diff <= TOL, f"max |engine - skfuzzy| = {diff:.3e}"


def test_shared_engines_are_one_per_system_and_follow_its_rules() -> None:
    # engine_for shares an engine between equal systems; another table is another engine, and
    # each still matches skfuzzy on its own system (a cache keyed on too little would not).
    zo = FuzzySystem(n_points=61, rules=tuple(("ZO",) * 7 for _ in range(7)))
    paper = FuzzySystem(n_points=61)
    assert engine_for(FuzzySystem(n_points=61)) is engine_for(paper)
    assert engine_for(zo) is not engine_for(paper)
    e, edot = np.random.default_rng(8).uniform(-1.1, 1.1, size=(2, 12))
    for system in (paper, zo):
        diff = _compare(engine_for(system), SkfuzzyOracle(system), e, edot)
        assert diff <= TOL, f"max |engine - skfuzzy| = {diff:.3e} for {system.rules}"


def test_one_shot_skfuzzy_evaluate_equals_the_oracle(oracle: SkfuzzyOracle) -> None:
    assert skfuzzy_evaluate(FuzzySystem(), 0.3, -0.45) == oracle(0.3, -0.45)


# --- array semantics, range, limits ---------------------------------------------------------


def test_array_call_equals_elementwise_calls(engine: FuzzyEngine) -> None:
    rng = np.random.default_rng(3)
    e, edot = rng.uniform(-1.2, 1.2, size=(2, 3, 3))
    out = engine.evaluate(e, edot)
    assert out.shape == (3, 3) and out.dtype == np.float64
    elementwise = np.array(
        [[float(engine.evaluate(e[i, j], edot[i, j])) for j in range(3)] for i in range(3)]
    )
    np.testing.assert_allclose(out, elementwise, rtol=0, atol=1e-14)

    # broadcasting: (3, 1) against (3,) -> (3, 3); scalars -> 0-d
    grid = engine.evaluate(e[:, :1], edot[0])
    expected = np.array(
        [[float(engine.evaluate(e[i, 0], edot[0, j])) for j in range(3)] for i in range(3)]
    )
    np.testing.assert_allclose(grid, expected, rtol=0, atol=1e-14)
    assert engine.evaluate(0.1, 0.2).shape == ()
    assert engine.evaluate([], []).shape == (0,)


def test_out_of_range_inputs_act_like_the_universe_edge(
    engine: FuzzyEngine, oracle: SkfuzzyOracle
) -> None:
    assert engine.evaluate(1.7, 0.2) == engine.evaluate(1.0, 0.2)
    assert engine.evaluate(-0.4, -3.0) == engine.evaluate(-0.4, -1.0)
    assert engine.evaluate(np.inf, -np.inf) == engine.evaluate(1.0, -1.0)
    assert oracle(1.7, 0.2) == pytest.approx(oracle(1.0, 0.2), abs=1e-15)
    assert float(engine.evaluate(1.7, 0.2)) == pytest.approx(oracle(1.7, 0.2), abs=TOL)
    assert float(engine.evaluate(-0.4, -3.0)) == pytest.approx(oracle(-0.4, -3.0), abs=TOL)


def test_nan_input_gives_nan_output(engine: FuzzyEngine) -> None:
    out = engine.evaluate([np.nan, 0.2, 0.3], [0.1, np.nan, 0.3])
    assert np.isnan(out[0]) and np.isnan(out[1])
    assert out[2] == pytest.approx(float(engine.evaluate(0.3, 0.3)), abs=1e-15)


def test_output_limit_is_the_centroid_of_pb(engine: FuzzyEngine, oracle: SkfuzzyOracle) -> None:
    universe = np.linspace(-1, 1, 241)
    pb = skfuzzy.trimf(universe, [2 / 3, 1, 1])
    expected = skfuzzy.defuzz(universe, pb, "centroid")
    assert engine.output_limit == pytest.approx(expected, abs=1e-12)
    assert float(engine.evaluate(1.0, 1.0)) == pytest.approx(engine.output_limit, abs=1e-12)
    assert oracle(1.0, 1.0) == pytest.approx(engine.output_limit, abs=1e-12)
    assert float(engine.evaluate(-1.0, -1.0)) == pytest.approx(-engine.output_limit, abs=1e-12)

    # ... and nothing exceeds it.
    e, edot = np.random.default_rng(11).uniform(-1, 1, size=(2, 20000))
    assert np.max(np.abs(engine.evaluate(e, edot))) <= engine.output_limit + 1e-12


@settings(max_examples=300, deadline=None)
@given(
    e=st.floats(min_value=-3.0, max_value=3.0, allow_nan=False),
    edot=st.floats(min_value=-3.0, max_value=3.0, allow_nan=False),
)
def test_output_is_odd(engine: FuzzyEngine, e: float, edot: float) -> None:
    assert float(engine.evaluate(-e, -edot)) == pytest.approx(
        -float(engine.evaluate(e, edot)), abs=1e-12
    )


# --- validation and hygiene -----------------------------------------------------------------


@pytest.mark.parametrize("n_points", [12, 0, -5, 2.5, True, "241"])
def test_bad_n_points_is_rejected(n_points: object) -> None:
    with pytest.raises(ValueError, match="n_points"):
        FuzzySystem(n_points=n_points)  # type: ignore[arg-type]


def test_a_numpy_integer_n_points_is_stored_as_an_int() -> None:
    system = FuzzySystem(n_points=np.int64(61))  # type: ignore[arg-type]
    assert type(system.n_points) is int and system == FuzzySystem(n_points=61)


def test_output_limit_is_the_largest_output_skfuzzy_gives(oracle: SkfuzzyOracle) -> None:
    # Table III concludes PB only at e = edot = PB: there the output is PB's centroid, the
    # largest any input gives (the supervisors divide by it to get a level in [0, 1]). The
    # engine is built here, not in a fixture: mutmut links a test to what its body calls.
    engine = FuzzyEngine()
    assert engine.output_limit == pytest.approx(oracle(1.0, 1.0), abs=1e-12)
    grid = np.linspace(-1.0, 1.0, 41)
    e, edot = (g.ravel() for g in np.meshgrid(grid, grid))
    assert np.max(np.abs(engine.evaluate(e, edot))) <= engine.output_limit + 1e-12


@pytest.mark.parametrize(
    ("rules", "message"),
    [
        (PAPER_RULES[:6], r"7x7 table"),
        ("NB" * 7, r"7x7 table"),
        ("NBNBNBN", r"7x7 table"),  # seven characters: a string is refused as a whole
        (5, r"7x7 table"),  # no rows at all
        ((*PAPER_RULES[:3], PAPER_RULES[3][:6], *PAPER_RULES[4:]), r"row 3 \(e = ZO\)"),
        ((*PAPER_RULES[:2], ("NB",) * 6 + ("XX",), *PAPER_RULES[3:]), r"\[2\]\[6\].*'XX'"),
        ((*PAPER_RULES[:6], "NBNBNBN"), r"row 6"),
    ],
)
def test_bad_rule_table_is_rejected(rules: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        FuzzySystem(rules=rules)  # type: ignore[arg-type]


def test_systems_and_engines_are_immutable_values() -> None:
    engine = FuzzyEngine()  # built here (see test_output_limit_is_the_largest_output_*)
    listed = FuzzySystem(rules=[list(row) for row in PAPER_RULES])  # type: ignore[arg-type]
    assert listed == FuzzySystem() and hash(listed) == hash(FuzzySystem())
    with pytest.raises(dataclasses.FrozenInstanceError):
        engine.output_limit = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="system"):
        FuzzyEngine(system="paper")  # type: ignore[arg-type]
    # Engines are shared between controllers (engine_for): no table of one can be written.
    tables = [v for v in vars(engine).values() if isinstance(v, np.ndarray)]
    tables += [t for t in engine.kernel_tables if isinstance(t, np.ndarray)]
    tables += [t for t in vars(engine)["_edges"] if isinstance(t, np.ndarray)]
    assert len(tables) >= 10
    for table in tables:
        with pytest.raises(ValueError, match="read-only"):
            table.flat[0] = 0.0


def test_runtime_imports_none_of_the_test_only_packages() -> None:
    # pyproject.toml lists scikit-fuzzy and networkx (the oracle's) in the test extra only; the
    # runtime works without them. Rather than scanning sys.modules (numba imports whatever
    # optional packages happen to be installed), the check hides both (an import of either
    # fails) and runs the runtime: every module imports, the engine evaluates and a short
    # closed-loop run completes.
    code = (
        "import sys, importlib.abc\n"
        "HIDDEN = {'skfuzzy', 'networkx'}\n"
        "class Hide(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in HIDDEN:\n"
        "            raise ModuleNotFoundError(f'hidden test-only package {name}')\n"
        "sys.meta_path.insert(0, Hide())\n"
        "import delta_sim.cli.main, delta_sim.experiment.scenario, delta_sim.experiment.runner\n"
        "import delta_sim.recording, delta_sim.experiment.report\n"
        "import delta_sim.control.computed_torque, delta_sim.sim.closed_loop\n"
        "from delta_sim.control.fuzzy import FuzzyEngine\n"
        "FuzzyEngine().evaluate([0.1], [0.2])\n"
        "from delta_sim.experiment.scenario import load_scenario\n"
        "from delta_sim.sim.closed_loop import simulate_batch\n"
        "s = load_scenario(sys.argv[1])\n"
        "r = simulate_batch([j for j in s.jobs() if j.name == 'fuzzy_pid'])\n"
        "assert r and r[0].complete, r\n"
    )
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    scenario = os.path.join(root, "scenarios", "nominal.yaml")
    subprocess.run([sys.executable, "-c", code, scenario], check=True, env=env, timeout=300)
