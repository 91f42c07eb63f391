"""Mamdani fuzzy inference for the supervisory gain tuner, array-evaluated.

The paper's fuzzy systems map a normalised error ``e`` and error derivative ``edot`` to a
normalised output ``u``. Each variable lives on the universe [-1, 1] with seven evenly spaced
triangular terms NB NM NS ZO PS PM PB (peaks at -1, -2/3, ..., 1; the end terms are
half-triangles). Inference is Mamdani: ``min`` for AND and implication, ``max`` aggregation and
centre-of-gravity (centroid) defuzzification, with the 49-rule base of Table III.

Two implementations live here:

* :class:`FuzzyEngine` -- the per-step engine. The controller needs 9 evaluations (3 joints x 3
  gains) every 1 ms control step, so it evaluates any broadcastable array of inputs in a single
  vectorised pass (numpy only, no Python loop over elements).
* the same system built with scikit-fuzzy 0.5.0 (``tests/skfuzzy_oracle.py``: ``to_skfuzzy``,
  ``SkfuzzyOracle``). ``ControlSystemSimulation.compute()`` costs tens of milliseconds, far too
  slow for the control loop, so it serves as the test oracle; the runtime never imports
  scikit-fuzzy.

The engine does not approximate skfuzzy's *continuous* idea of the system; it replicates what
skfuzzy 0.5.0 actually computes on the discretised universe, step by step:

1. inputs are clipped to the universe bounds (``clip_to_bounds=True``, skfuzzy's default);
2. input degrees are ``np.interp`` of the sampled term memberships (``interp_membership``);
3. rule firing is ``min`` of the two degrees, each output term's cut is the ``max`` of the
   firings of the rules that conclude it;
4. the output universe is *upsampled*: every point where a sampled output term crosses its own
   cut level (``_interp_universe_fast``) is merged into the grid, and the aggregated membership
   ``max_k min(cut_k, mf_k)`` is interpolated onto that merged grid;
5. the centroid is the exact centre of area of the piecewise-linear membership through those
   points (``skfuzzy.defuzzify.centroid`` sums trapezoid moments/areas, it is *not*
   ``sum(x * mu) / sum(mu)``), divided by ``max(area, eps)``.

Because step 4 only inserts the cut crossings, skfuzzy's result is not the continuous centroid:
where two clipped terms cross inside a grid cell the kink is linearised away. With ``n_points``
such that ``n_points - 1`` is divisible by 6 (default 241) all term breakpoints lie on grid
points, which keeps that discretisation error small.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from delta_sim.compiled import kernels

__all__ = [
    "PAPER_RULES",
    "TERMS",
    "TERM_ABC",
    "FuzzyEngine",
    "FuzzySystem",
    "engine_for",
]

TERMS: tuple[str, ...] = ("NB", "NM", "NS", "ZO", "PS", "PM", "PB")
"""Linguistic terms, from negative big to positive big, in universe order."""

_N_TERMS = len(TERMS)
_TERM_INDEX = {name: k for k, name in enumerate(TERMS)}

PAPER_RULES: tuple[tuple[str, ...], ...] = (
    # edot: NB    NM    NS    ZO    PS    PM    PB
    ("NB", "NB", "NB", "NB", "NM", "NS", "ZO"),  # e = NB
    ("NB", "NB", "NB", "NM", "NS", "ZO", "PS"),  # e = NM
    ("NB", "NB", "NM", "NS", "ZO", "PS", "PM"),  # e = NS
    ("NB", "NM", "NS", "ZO", "PS", "PM", "PB"),  # e = ZO
    ("NM", "NS", "ZO", "PS", "PM", "PB", "PB"),  # e = PS
    ("NS", "ZO", "PS", "PM", "PB", "PB", "PB"),  # e = PM
    ("ZO", "PS", "PM", "PB", "PB", "PB", "PB"),  # e = PB
)
"""Table III of the paper: ``PAPER_RULES[e_term][edot_term]`` is the output term, both indices
in :data:`TERMS` order (the paper prints the rows from PB down to NB)."""


def _term_abc() -> tuple[tuple[float, float, float], ...]:
    """Triangle feet/peak ``(a, b, c)`` of each term, as passed to ``skfuzzy.trimf``."""
    peaks = [float(p) for p in np.linspace(-1.0, 1.0, _N_TERMS)]
    return tuple(
        (peaks[max(k - 1, 0)], peaks[k], peaks[min(k + 1, _N_TERMS - 1)]) for k in range(_N_TERMS)
    )


TERM_ABC: tuple[tuple[float, float, float], ...] = _term_abc()
"""``(a, b, c)`` of each term in :data:`TERMS` order. The end terms repeat a bound
(NB = (-1, -1, -2/3), PB = (2/3, 1, 1)), which makes them half-triangles on [-1, 1]."""


def _trimf(x: NDArray[np.float64], abc: tuple[float, float, float]) -> NDArray[np.float64]:
    """Sampled triangular membership, operation for operation the same as ``skfuzzy.trimf``.

    Reimplemented so the engine does not need scikit-fuzzy at all; the tests check it is
    bit-identical to ``skfuzzy.trimf``.
    """
    a, b, c = abc
    y = np.zeros(len(x))
    if a != b:
        idx = np.nonzero((a < x) & (x < b))[0]
        y[idx] = (x[idx] - a) / float(b - a)
    if b != c:
        idx = np.nonzero((b < x) & (x < c))[0]
        y[idx] = (c - x[idx]) / float(c - b)
    y[np.nonzero(x == b)] = 1.0
    return y


@dataclass(frozen=True)
class FuzzySystem:
    """Definition of one two-input, one-output Mamdani system on normalised universes.

    n_points: number of samples of each universe ``np.linspace(-1, 1, n_points)``. skfuzzy works
        on this discretisation, so it changes the result slightly; with ``n_points - 1``
        divisible by 6 every term breakpoint is a grid point (default 241).
    rules: 7x7 table of output term names, ``rules[e_term][edot_term]`` in :data:`TERMS` order.
    """

    n_points: int = 241
    rules: tuple[tuple[str, ...], ...] = PAPER_RULES

    def __post_init__(self) -> None:
        n = self.n_points
        if isinstance(n, bool) or not isinstance(n, int | np.integer):
            raise ValueError(f"FuzzySystem.n_points must be an int, got {n!r}")
        if n < 13:
            raise ValueError(
                f"FuzzySystem.n_points must be >= 13 (2 grid cells between term peaks), got {n}"
            )
        object.__setattr__(self, "n_points", int(n))

        rules = self.rules
        if isinstance(rules, str) or not hasattr(rules, "__len__") or len(rules) != _N_TERMS:
            raise ValueError(
                f"FuzzySystem.rules must be a 7x7 table (7 rows, one per e term), got {rules!r}"
            )
        table: list[tuple[str, ...]] = []
        for i, row in enumerate(rules):
            if isinstance(row, str) or not hasattr(row, "__len__") or len(row) != _N_TERMS:
                raise ValueError(
                    f"FuzzySystem.rules row {i} (e = {TERMS[i]}) must hold 7 output terms, "
                    f"got {row!r}"
                )
            for j, name in enumerate(row):
                if not isinstance(name, str) or name not in _TERM_INDEX:
                    raise ValueError(
                        f"FuzzySystem.rules[{i}][{j}] (e = {TERMS[i]}, edot = {TERMS[j]}) is "
                        f"{name!r}, not one of {TERMS}"
                    )
            table.append(tuple(row))
        object.__setattr__(self, "rules", tuple(table))

    @property
    def universe(self) -> NDArray[np.float64]:
        """A fresh copy of the sampled universe ``np.linspace(-1, 1, n_points)``."""
        return np.linspace(-1.0, 1.0, self.n_points)

    def memberships(self) -> NDArray[np.float64]:
        """Sampled memberships of the seven terms, shape ``(7, n_points)``, TERMS order."""
        x = self.universe
        return np.stack([_trimf(x, abc) for abc in TERM_ABC])


def _readonly(a: NDArray[Any]) -> NDArray[Any]:
    """A C-contiguous, read-only copy-or-view, so engine tables cannot be mutated."""
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _edge_tables(
    grid: NDArray[np.float64], mf: NDArray[np.float64]
) -> tuple[NDArray[np.float64], ...]:
    """Inverse-interpolation table of the rising and falling edge of every term, stacked.

    Edge m < 7 is the rising edge of term m (from its last zero before the peak up to the
    peak), edge 7 + m its falling edge (from the peak down to its first zero after it). Each
    edge of the sampled membership is strictly monotone, so its inverse -- the position where
    the membership reaches a level -- is a piecewise-linear function of the level. This is what
    skfuzzy's ``_interp_universe_fast`` computes cell by cell. The 14 edges are concatenated
    with level offsets ``2 m`` so ONE ``np.interp`` call inverts all of them, provided each
    query is first clipped to its own edge's ``[lo[m], hi[m]]``. A clipped query lands on the
    peak or the universe edge: a grid point, which changes nothing when merged into the grid.

    Returns ``(levels, positions, lo, hi, offsets)``.
    """
    levels: list[NDArray[np.float64]] = []
    positions: list[NDArray[np.float64]] = []
    n_edges = 2 * len(mf)
    lo, hi = np.empty(n_edges), np.empty(n_edges)
    for m in range(n_edges):
        k, rising = m % len(mf), m < len(mf)
        values_k = mf[k]
        peaks = np.flatnonzero(values_k == values_k.max())
        if rising:
            zeros = np.flatnonzero(values_k[: peaks[0] + 1] == 0.0)
            seg = np.arange(zeros[-1] if zeros.size else 0, peaks[0] + 1)
        else:
            zeros = np.flatnonzero(values_k[peaks[-1] :] == 0.0)
            last = peaks[-1] + zeros[0] if zeros.size else len(grid) - 1
            seg = np.arange(last, peaks[-1] - 1, -1)  # reversed: increasing membership
        values = values_k[seg]
        if np.any(np.diff(values) <= 0.0):  # pragma: no cover - invariant of triangular terms
            raise RuntimeError(f"edge {m} of term {TERMS[k]} is not strictly monotone")
        levels.append(values + 2.0 * m)
        positions.append(grid[seg])
        lo[m], hi[m] = values[0], values[-1]
    offsets = 2.0 * np.arange(n_edges, dtype=np.float64)
    return np.concatenate(levels), np.concatenate(positions), lo, hi, offsets


def _trapezoid_weights(grid: NDArray[np.float64]) -> NDArray[np.float64]:
    """Weights W (n, 2) with ``mu @ W = (area, moment)`` of the piecewise-linear mu on grid.

    skfuzzy's centroid (``skfuzzy.defuzzify.centroid``) sums, segment by segment, the exact
    area ``dx (y1 + y2) / 2`` and first moment ``dx**2 (y2 + y1/2) / 3 + x1 area`` of the
    trapezoid under the straight line between samples (its rectangle / triangle / trapezoid
    cases are all this formula). Both are linear in the samples, hence a matrix product.
    """
    x1, dx = grid[:-1], np.diff(grid)
    w = np.zeros((len(grid), 2))
    w[:-1, 0] += 0.5 * dx
    w[1:, 0] += 0.5 * dx
    w[:-1, 1] += dx * dx / 6.0 + 0.5 * x1 * dx
    w[1:, 1] += dx * dx / 3.0 + 0.5 * x1 * dx
    return w


@dataclass(frozen=True)
class FuzzyEngine:
    """Vectorised evaluator of a :class:`FuzzySystem`, numerically equal to scikit-fuzzy.

    Construction precomputes the sampled term memberships and their interpolation slopes, the
    rule -> consequent grouping, which terms are non-zero at each grid point, the inverse
    tables of the term edges (to locate the cut crossings) and the trapezoid weights of the
    grid; :meth:`evaluate` then only does array operations, with no Python loop over inputs,
    rules or terms.

    How the centroid over skfuzzy's upsampled universe (grid + 14 cut crossings) is obtained
    without merging and sorting 255 points per evaluation: the trapezoid integral of the
    polyline through the grid is a matrix product, and inserting a point p with membership y_p
    into a polyline segment [a, b] adds the "hat" ``y_p - line(p)`` on [a, b] -- a triangle of
    area ``((b - a)(y_p - y_a) - (y_b - y_a)(p - a)) / 2`` and centroid ``(a + p + b) / 3``.
    Inserting the crossings of each cell from left to right, each one lands in the segment
    from the previous crossing of its cell (or the cell's left grid point) to the cell's right
    grid point, so 14 such corrections reproduce the merged-universe sums exactly.
    """

    system: FuzzySystem = field(default_factory=FuzzySystem)
    output_limit: float = field(init=False)
    """Largest |output| the engine can return: the centroid of the PB term alone (its value at
    e = edot = 1). Divide by it to rescale the output to [-1, 1]."""

    _grid: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _mf: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _slope: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _rules: NDArray[np.intp] = field(init=False, repr=False, compare=False)
    _segments: NDArray[np.intp] = field(init=False, repr=False, compare=False)
    _grid_select: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _grid_mf: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _edges: tuple[NDArray[np.float64], ...] = field(init=False, repr=False, compare=False)
    _weights: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    kernel_tables: tuple[NDArray[Any], ...] = field(init=False, repr=False, compare=False)
    """The same tables in the layout of the compiled kernel (compiled.kernels.fuzzy_evaluate)."""

    def __post_init__(self) -> None:
        if not isinstance(self.system, FuzzySystem):
            raise ValueError(f"FuzzyEngine.system must be a FuzzySystem, got {self.system!r}")
        set_ = object.__setattr__
        grid = self.system.universe
        n = len(grid)
        mf = self.system.memberships()

        # Membership and np.interp slope tables, (8, N): the 7 terms + an all-zero "term" used
        # for padding. The slopes get a zero last column so a query exactly at the last grid
        # point returns the last sample, as np.interp does.
        mf8 = np.vstack((mf, np.zeros(n)))
        slope8 = np.zeros_like(mf8)
        slope8[:, :-1] = np.diff(mf8, axis=1) / np.diff(grid)
        set_(self, "_grid", _readonly(grid))
        set_(self, "_mf", _readonly(mf8))
        set_(self, "_slope", _readonly(slope8))

        # Rules grouped by consequent, then one padding rule (zero term AND zero term) whose
        # firing is 0. np.maximum.reduceat over [start_k, end_k) gives the cut of output term k;
        # a term no rule concludes reduces the padding rule alone (cut 0, which is equivalent
        # to skfuzzy's "no membership"). Segment order: the 7 terms (one cut per rising edge),
        # the 7 terms again (falling edges), the padding rule: rows 7..14 of the result are
        # then the 7 cuts plus a zero cut for the zero term, matching the (8, N) tables.
        pairs = sorted(
            (_TERM_INDEX[name], i, j)
            for i, row in enumerate(self.system.rules)
            for j, name in enumerate(row)
        )
        pad = len(pairs)
        segments: list[int] = []
        for k in range(_N_TERMS):
            members = [r for r, p in enumerate(pairs) if p[0] == k]
            segments += [members[0], members[-1] + 1] if members else [pad, pad]
        # Index into the (8 x 8) outer minimum of the e and edot degrees (row-major).
        rule_index = [i * (_N_TERMS + 1) + j for _, i, j in pairs] + [(_N_TERMS + 1) ** 2 - 1]
        set_(self, "_rules", _readonly(np.array(rule_index, dtype=np.intp)))
        set_(self, "_segments", _readonly(np.array(2 * segments + [pad, pad], dtype=np.intp)))

        # At each grid point only the terms non-zero there (at most 2 for a triangular
        # partition) can contribute to max_k min(cut_k, mf_k). Layer t of the one-hot selector
        # picks the cut of the t-th such term (cut @ select is exact: a single 1, zeros else).
        nonzero = mf > 0.0
        width = max(1, int(nonzero.sum(axis=0).max()))
        select = np.zeros((_N_TERMS + 1, width, n))
        grid_mf = np.zeros((width, n))
        term_at = np.full((width, n), _N_TERMS, dtype=np.intp)  # the zero term where none
        for i in range(n):
            for t, k in enumerate(np.flatnonzero(nonzero[:, i]).tolist()):
                select[k, t, i] = 1.0
                grid_mf[t, i] = mf[k, i]
                term_at[t, i] = k
        set_(self, "_grid_select", _readonly(select.reshape(_N_TERMS + 1, width * n)))
        set_(self, "_grid_mf", _readonly(grid_mf.reshape(width * n)))

        levels, positions, lo, hi, offsets = _edge_tables(grid, mf)
        edges = (levels, positions, lo[:, None], hi[:, None], offsets[:, None])
        set_(self, "_edges", tuple(map(_readonly, edges)))
        weights = _trapezoid_weights(grid)
        set_(self, "_weights", _readonly(weights))
        area, moment = mf[_TERM_INDEX["PB"]] @ weights
        set_(self, "output_limit", float(moment / max(area, np.finfo(float).eps)))
        rules = np.array([(i, j, k) for k, i, j in pairs], dtype=np.intp).reshape(-1, 3)
        kernel = (
            grid, mf8, slope8, rules[:, 0].copy(), rules[:, 1].copy(), rules[:, 2].copy(),
            term_at, grid_mf, levels, positions, lo, hi, offsets, weights,
        )  # fmt: skip
        set_(self, "kernel_tables", tuple(map(_readonly, kernel)))

    def _interp(self, x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        """All sampled memberships at x inside the universe, and the cell index of each x.

        Returns ``(values, j)``: values has shape ``(8, *x.shape)`` (7 terms + the zero term)
        and is bit-identical to ``np.interp(x, grid, mf_k)`` per term: same cell search
        (``grid[j] <= x < grid[j + 1]``), same slopes, same ``slope * (x - grid[j]) + mf[j]``,
        exact sample at the last grid point.
        """
        j = np.searchsorted(self._grid, x, side="right")
        j -= 1
        values = np.take(self._slope, j, axis=1)
        values *= x - self._grid[j]
        values += np.take(self._mf, j, axis=1)
        return values, j

    def evaluate(self, e: ArrayLike, edot: ArrayLike) -> NDArray[np.float64]:
        """Crisp normalised outputs for normalised inputs of any broadcastable shapes.

        With compiled kernels (delta_sim.compiled.kernels) one compiled pass, equal to
        evaluate_numpy to rounding (each evaluation then does not depend on the other inputs of
        the call); otherwise evaluate_numpy.
        """
        if kernels.ENABLED:
            e_arr, d_arr = np.broadcast_arrays(
                np.asarray(e, dtype=np.float64), np.asarray(edot, dtype=np.float64)
            )
            out = kernels.fuzzy_evaluate(self.kernel_tables, e_arr.ravel(), d_arr.ravel())
            return out.reshape(e_arr.shape)
        return self.evaluate_numpy(e, edot)

    def evaluate_numpy(self, e: ArrayLike, edot: ArrayLike) -> NDArray[np.float64]:
        """Crisp normalised outputs for normalised inputs of any broadcastable shapes (numpy).

        Returns an array of the broadcast shape (0-d for scalar inputs), e.g. (3, 3) for
        3 joints x 3 gains, computed in one vectorised pass.

        Inputs are clipped to the universe [-1, 1] first, exactly like skfuzzy's default
        ``clip_to_bounds=True``: a value outside the universe acts like the nearest edge
        (evaluate(1.7, 0.2) == evaluate(1.0, 0.2); +-inf are clipped too). NaN inputs give NaN
        outputs (skfuzzy instead lets ``np.fmin`` drop the NaN degrees and returns a finite,
        meaningless number). The result lies in [-output_limit, output_limit].
        """
        e_arr = np.asarray(e, dtype=np.float64)
        d_arr = np.asarray(edot, dtype=np.float64)
        shape = e_arr.shape
        if d_arr.shape != shape:
            shape = np.broadcast_shapes(shape, d_arr.shape)
        x = np.empty((2, *shape))
        x[0] = e_arr
        x[1] = d_arr
        x = x.reshape(2, -1)
        n_eval = x.shape[1]
        if n_eval == 0:
            return np.empty(shape)
        np.minimum(np.maximum(x, -1.0, out=x), 1.0, out=x)  # clip; keeps NaN (NaN out)

        # Fuzzification, min-firing of every rule, max-accumulation per output term.
        degree = self._interp(x)[0]  # (8, 2, B)
        outer = np.minimum(degree[:, None, 0], degree[None, :, 1]).reshape(-1, n_eval)
        firing = np.take(outer, self._rules, axis=0)  # (50, B), grouped by consequent
        cuts = np.maximum.reduceat(firing, self._segments, axis=0)[::2]  # (15, B)
        cut = cuts[_N_TERMS:]  # (8, B): the 7 output cuts and 0 for the zero term

        # skfuzzy's find_memberships upsamples the output universe with the points where each
        # sampled term crosses its own cut, on its rising and on its falling edge. Sorted,
        # since the hat corrections below insert them from left to right.
        levels, positions, lo, hi, offsets = self._edges
        query = np.minimum(np.maximum(cuts[: 2 * _N_TERMS], lo), hi)
        query += offsets
        p = np.interp(query, levels, positions)  # (14, B)
        p.sort(axis=0)

        # Aggregated membership max_k min(cut_k, mf_k): at the grid points from the few terms
        # non-zero there, at the crossings from all terms.
        n = len(self._grid)
        mu_grid = np.minimum(cut.T @ self._grid_select, self._grid_mf)
        mu_grid = mu_grid.reshape(n_eval, -1, n).max(axis=1)  # (B, N)
        values, c = self._interp(p)
        np.minimum(values, cut[:, None, :], out=values)
        y_p = values.max(axis=0)  # (14, B)

        # Segment [a, b] each crossing is inserted into: b is the right end of its cell
        # (grid[c] <= p < grid[c + 1], c <= N - 2), a the previous crossing in the same cell,
        # else the cell's left end.
        np.minimum(c, n - 2, out=c)
        a = self._grid[c]
        b = self._grid[c + 1]
        c += n * np.arange(n_eval)
        mu_flat = mu_grid.reshape(-1)
        y_a = mu_flat[c]
        y_b = mu_flat[c + 1]
        same_cell = a[1:] == a[:-1]
        np.copyto(a[1:], p[:-1], where=same_cell)
        np.copyto(y_a[1:], y_p[:-1], where=same_cell)

        # Grid sums plus the hat corrections (hat2 = twice the hat areas) -> centroid.
        hat2 = (b - a) * (y_p - y_a) - (y_b - y_a) * (p - a)
        sums = mu_grid @ self._weights  # (B, 2): area, moment
        area = sums[:, 0] + 0.5 * hat2.sum(axis=0)
        b += a
        b += p
        b *= hat2
        moment = sums[:, 1] + b.sum(axis=0) / 6.0
        out = moment / np.fmax(area, np.finfo(float).eps)
        return out.reshape(shape)


@functools.lru_cache(maxsize=64)
def engine_for(system: FuzzySystem) -> FuzzyEngine:
    """The engine of a system, built once per process and shared. An engine is immutable (its
    tables are read-only arrays), so sharing cannot couple two controllers; building one costs
    about 9 ms, which a study's variants (all on the paper's system) would otherwise pay per
    controller."""
    return FuzzyEngine(system)
