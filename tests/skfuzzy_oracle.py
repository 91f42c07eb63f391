"""scikit-fuzzy 0.5.0's own evaluation of a delta_sim FuzzySystem: the test and benchmark oracle.

The runtime (delta_sim.control.fuzzy.FuzzyEngine) never imports scikit-fuzzy: it replicates what
skfuzzy computes on the discretised universe, and the tests prove it against this oracle.
``ControlSystemSimulation.compute()`` costs tens of milliseconds, far too slow for the control
loop. scikit-fuzzy, and the scipy, packaging and networkx it needs without declaring them, are
in the ``test`` extra only. Used by tests/test_fuzzy.py, tests/test_control.py and
benchmarks/closed_loop.py.
"""

from __future__ import annotations

import skfuzzy
from skfuzzy import control

from delta_sim.control.fuzzy import TERM_ABC, TERMS, FuzzySystem

__all__ = ["SkfuzzyOracle", "skfuzzy_evaluate", "to_skfuzzy"]


def to_skfuzzy(system: FuzzySystem) -> control.ControlSystem:
    """The same system built with scikit-fuzzy: the reference the engine is tested against.

    Antecedents ``e`` and ``edot``, consequent ``u`` (centroid defuzzification), all on
    ``np.linspace(-1, 1, n_points)`` with ``skfuzzy.trimf`` terms, and the 49 rules
    ``IF e is TERMS[i] AND edot is TERMS[j] THEN u is rules[i][j]``.
    """
    universe = system.universe
    e = control.Antecedent(universe, "e")
    edot = control.Antecedent(universe, "edot")
    u = control.Consequent(universe, "u", defuzzify_method="centroid")
    for var in (e, edot, u):
        for name, abc in zip(TERMS, TERM_ABC, strict=True):
            var[name] = skfuzzy.trimf(universe, list(abc))
    rules = [
        control.Rule(e[te] & edot[td], u[system.rules[i][j]], label=f"e_{te}__edot_{td}")
        for i, te in enumerate(TERMS)
        for j, td in enumerate(TERMS)
    ]
    return control.ControlSystem(rules)


class SkfuzzyOracle:
    """scikit-fuzzy's own evaluation of a :class:`FuzzySystem`.

    Builds the ``ControlSystem`` and one ``ControlSystemSimulation`` once and reuses them (the
    build alone costs more than a compute). Each call costs tens of milliseconds.
    """

    __slots__ = ("_simulation", "_system")

    def __init__(self, system: FuzzySystem | None = None) -> None:
        self._system = FuzzySystem() if system is None else system
        self._simulation = control.ControlSystemSimulation(to_skfuzzy(self._system))

    @property
    def system(self) -> FuzzySystem:
        """The system this oracle evaluates."""
        return self._system

    def __call__(self, e: float, edot: float) -> float:
        """Crisp output for one (e, edot) pair, computed by ``ControlSystemSimulation``."""
        sim = self._simulation
        sim.input["e"] = float(e)
        sim.input["edot"] = float(edot)
        sim.compute()
        try:
            return float(sim.output["u"])
        except KeyError:  # lenient skfuzzy drops an output whose aggregated membership is empty
            raise ValueError(
                f"skfuzzy returned no output for e={e!r}, edot={edot!r}: no rule fired"
            ) from None


def skfuzzy_evaluate(system: FuzzySystem, e: float, edot: float) -> float:
    """One-off skfuzzy evaluation of ``system`` at (e, edot).

    Builds a fresh :class:`SkfuzzyOracle` each call (no module-level cache); for many
    evaluations create one ``SkfuzzyOracle(system)`` and call it repeatedly.
    """
    return SkfuzzyOracle(system)(e, edot)
