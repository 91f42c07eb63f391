"""The paper's own results, analysed: what Table IV's error dynamics (Eqs. 34-35) allow, the
four claims about it that are numbers, not prose, and how close a set of runs comes to its 24
readings. `python -m delta_sim.paper` prints them (docs/table4.md explains them).

Modules: `readings` (Table IV's figures as data), `error_dynamics` (Eqs. 34-35 and their exact
IAE, Eq. 36), `claims` (claims (a)-(d), computed), `reference` (runs against the table's
figures: the objective of the fit studies), `report` (the text of both and the command line;
`__main__` runs it).

May import: numpy, scipy, `delta_sim._types` and `delta_sim.model`.
"""

__all__ = ["claims", "error_dynamics", "readings", "reference", "report"]
