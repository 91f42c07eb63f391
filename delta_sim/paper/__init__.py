"""The paper's own results, analysed: what Table IV's error dynamics (Eqs. 34-35) allow, the
four claims about it that are numbers, not prose, and how close a set of runs comes to its 24
readings. `python -m delta_sim.paper` prints them (docs/table4.md explains them).

May import: numpy, scipy, `delta_sim._types` and `delta_sim.model`.
"""

__all__ = ["error_dynamics", "readings", "reference", "report", "table4"]
