"""Compiled kernels of the closed loop (numba), with the selection of compiled or pure numpy.

The loop's per-step cost is dominated by per-call overhead of small numpy operations, not by
arithmetic. The two hot paths (the analytic model M-hat, H-hat of every run, and the nine
fuzzy evaluations of every supervised run) are compiled here, ONE module so that numba's
on-disk cache stays consistent (editing a module does not invalidate cached callers in other
modules). Each kernel is the same arithmetic, operation for operation, as its pure-Python /
numpy original (fastmodel._evaluate, FuzzyEngine.evaluate_numpy), and the tests check they
agree (tests/test_kernels.py).

Selection: the environment variable DELTA_SIM_KERNELS=numpy forces the pure numpy path;
otherwise the kernels are used when numba imports. ENABLED says which is in force. The cache
goes to the package's __pycache__; when that is not writable and NUMBA_CACHE_DIR is unset, to
a per-user cache folder (numba would otherwise fail with "cannot cache function").
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from delta_sim._types import Array, BoolArray, IndexArray

__all__ = [
    "COMPILING",
    "ENABLED",
    "apply_disturbances",
    "check_runs",
    "computed_torque",
    "fused_step",
    "fuzzy_evaluate",
    "measure",
    "model_terms",
]


def _cache_dir() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    here = Path(__file__).resolve().parent
    target = here / "__pycache__"
    try:
        target.mkdir(exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=target):
            pass
    except OSError:
        base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
        os.environ["NUMBA_CACHE_DIR"] = str(base / "delta_sim" / "numba")


def _cached() -> bool:
    """Whether numba's cache holds this module's kernels (their index files, *.nbi)."""
    if folder := os.environ.get("NUMBA_CACHE_DIR"):
        return any(Path(folder).rglob(f"{Path(__file__).stem}.*.nbi"))
    return any(
        (Path(__file__).resolve().parent / "__pycache__").glob(f"{Path(__file__).stem}.*.nbi")
    )


def _load() -> Any:
    if os.environ.get("DELTA_SIM_KERNELS", "numba").lower() in ("numpy", "0", "off", "none"):
        return None
    _cache_dir()
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency; keep the numpy path working
        return None
    if sys.stderr is not None and sys.stderr.isatty() and not _cached():
        # The first command after an install compiles for ~15-20 s in silence otherwise.
        print(COMPILING, file=sys.stderr, flush=True)
    return numba


COMPILING = (
    "delta_sim: compiling the closed loop's kernels with numba "
    "(once after an install, about 15-20 s; cached afterwards)"
)


_numba = _load()
ENABLED: bool = _numba is not None
"""True when the compiled kernels are in use (numba importable, not disabled)."""


def _jit(fn: Any) -> Any:
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True)(fn)


@_jit
def _model_terms(k: Array, q: Array, qdot: Array, M: Array, H: Array, ok: Array) -> None:
    for i in range(q.shape[0]):
        ok[i] = False
        c0, s0, c1, s1, c2, s2 = k[i, 0], k[i, 1], k[i, 2], k[i, 3], k[i, 4], k[i, 5]
        rh, a, b2, a2, ia, mp, mpg, gl = (
            k[i, 6], k[i, 7], k[i, 8], k[i, 9], k[i, 10], k[i, 11], k[i, 12], k[i, 13],
        )  # fmt: skip
        q0, q1, q2 = q[i, 0], q[i, 1], q[i, 2]
        v0, v1, v2 = qdot[i, 0], qdot[i, 1], qdot[i, 2]
        if not (math.isfinite(q0) and math.isfinite(q1) and math.isfinite(q2)):
            continue
        cq0, cq1, cq2 = math.cos(q0), math.cos(q1), math.cos(q2)
        sq0, sq1, sq2 = math.sin(q0), math.sin(q1), math.sin(q2)
        rho0, rho1, rho2 = rh + a * cq0, rh + a * cq1, rh + a * cq2
        zt0, zt1, zt2 = a * sq0, a * sq1, a * sq2
        sx0, sy0 = rho0 * c0, rho0 * s0
        sx1, sy1 = rho1 * c1, rho1 * s1
        sx2, sy2 = rho2 * c2, rho2 * s2
        e1x, e1y, e1z = sx1 - sx0, sy1 - sy0, zt1 - zt0
        e2x, e2y, e2z = sx2 - sx0, sy2 - sy0, zt2 - zt0
        nx = e1y * e2z - e1z * e2y
        ny = e1z * e2x - e1x * e2z
        nz = e1x * e2y - e1y * e2x
        n2 = nx * nx + ny * ny + nz * nz
        if not n2 > 0.0:
            continue
        l1 = e1x * e1x + e1y * e1y + e1z * e1z
        l2 = e2x * e2x + e2y * e2y + e2z * e2z
        wx, wy, wz = l1 * e2x - l2 * e1x, l1 * e2y - l2 * e1y, l1 * e2z - l2 * e1z
        f = 0.5 / n2
        ox = (wy * nz - wz * ny) * f
        oy = (wz * nx - wx * nz) * f
        oz = (wx * ny - wy * nx) * f
        depth2 = b2 - (ox * ox + oy * oy + oz * oz)
        if not depth2 >= 0.0:
            continue
        d = math.sqrt(depth2) / math.sqrt(n2)
        if nz > 0.0:
            d = -d
        px, py, pz = sx0 + ox + d * nx, sy0 + oy + d * ny, zt0 + oz + d * nz
        bx0, by0, bz0 = px - sx0, py - sy0, pz - zt0
        bx1, by1, bz1 = px - sx1, py - sy1, pz - zt1
        bx2, by2, bz2 = px - sx2, py - sy2, pz - zt2
        tx0, ty0 = -zt0 * c0, -zt0 * s0
        tx1, ty1 = -zt1 * c1, -zt1 * s1
        tx2, ty2 = -zt2 * c2, -zt2 * s2
        tz0, tz1, tz2 = a * cq0, a * cq1, a * cq2
        B0 = tx0 * bx0 + ty0 * by0 + tz0 * bz0
        B1 = tx1 * bx1 + ty1 * by1 + tz1 * bz1
        B2 = tx2 * bx2 + ty2 * by2 + tz2 * bz2
        ax0, ay0, az0 = by1 * bz2 - bz1 * by2, bz1 * bx2 - bx1 * bz2, bx1 * by2 - by1 * bx2
        ax1, ay1, az1 = by2 * bz0 - bz2 * by0, bz2 * bx0 - bx2 * bz0, bx2 * by0 - by2 * bx0
        ax2, ay2, az2 = by0 * bz1 - bz0 * by1, bz0 * bx1 - bx0 * bz1, bx0 * by1 - by0 * bx1
        det = bx0 * ax0 + by0 * ay0 + bz0 * az0
        if det == 0.0 or B0 == 0.0 or B1 == 0.0 or B2 == 0.0:
            continue
        f0, f1, f2 = B0 / det, B1 / det, B2 / det
        wx0, wy0, wz0 = ax0 * f0, ay0 * f0, az0 * f0
        wx1, wy1, wz1 = ax1 * f1, ay1 * f1, az1 * f1
        wx2, wy2, wz2 = ax2 * f2, ay2 * f2, az2 * f2
        ux = wx0 * v0 + wx1 * v1 + wx2 * v2
        uy = wy0 * v0 + wy1 * v1 + wy2 * v2
        uz = wz0 * v0 + wz1 * v1 + wz2 * v2
        r0, r1, r2 = 1.0 / B0, 1.0 / B1, 1.0 / B2
        ab0 = a * (cq0 * (c0 * bx0 + s0 * by0) + sq0 * bz0)
        ab1 = a * (cq1 * (c1 * bx1 + s1 * by1) + sq1 * bz1)
        ab2 = a * (cq2 * (c2 * bx2 + s2 * by2) + sq2 * bz2)
        g0 = (tx0 * ux + ty0 * uy + tz0 * uz - v0 * (a2 + ab0)) * r0 * r0
        g1 = (tx1 * ux + ty1 * uy + tz1 * uz - v1 * (a2 + ab1)) * r1 * r1
        g2 = (tx2 * ux + ty2 * uy + tz2 * uz - v2 * (a2 + ab2)) * r2 * r2
        jx0 = (ux - v0 * tx0) * r0 - g0 * bx0
        jy0 = (uy - v0 * ty0) * r0 - g0 * by0
        jz0 = (uz - v0 * tz0) * r0 - g0 * bz0
        jx1 = (ux - v1 * tx1) * r1 - g1 * bx1
        jy1 = (uy - v1 * ty1) * r1 - g1 * by1
        jz1 = (uz - v1 * tz1) * r1 - g1 * bz1
        jx2 = (ux - v2 * tx2) * r2 - g2 * bx2
        jy2 = (uy - v2 * ty2) * r2 - g2 * by2
        jz2 = (uz - v2 * tz2) * r2 - g2 * bz2
        x00 = jx0 * wx0 + jy0 * wy0 + jz0 * wz0
        x01 = jx0 * wx1 + jy0 * wy1 + jz0 * wz1
        x02 = jx0 * wx2 + jy0 * wy2 + jz0 * wz2
        x10 = jx1 * wx0 + jy1 * wy0 + jz1 * wz0
        x11 = jx1 * wx1 + jy1 * wy1 + jz1 * wz1
        x12 = jx1 * wx2 + jy1 * wy2 + jz1 * wz2
        x20 = jx2 * wx0 + jy2 * wy0 + jz2 * wz0
        x21 = jx2 * wx1 + jy2 * wy1 + jz2 * wz1
        x22 = jx2 * wx2 + jy2 * wy2 + jz2 * wz2
        k00 = mp * (wx0 * wx0 + wy0 * wy0 + wz0 * wz0)
        k11 = mp * (wx1 * wx1 + wy1 * wy1 + wz1 * wz1)
        k22 = mp * (wx2 * wx2 + wy2 * wy2 + wz2 * wz2)
        k01 = mp * (wx0 * wx1 + wy0 * wy1 + wz0 * wz1)
        k02 = mp * (wx0 * wx2 + wy0 * wy2 + wz0 * wz2)
        k12 = mp * (wx1 * wx2 + wy1 * wy2 + wz1 * wz2)
        c00 = -(k00 * x00 + k01 * x10 + k02 * x20)
        c01 = -(k00 * x01 + k01 * x11 + k02 * x21)
        c02 = -(k00 * x02 + k01 * x12 + k02 * x22)
        c10 = -(k01 * x00 + k11 * x10 + k12 * x20)
        c11 = -(k01 * x01 + k11 * x11 + k12 * x21)
        c12 = -(k01 * x02 + k11 * x12 + k12 * x22)
        c20 = -(k02 * x00 + k12 * x10 + k22 * x20)
        c21 = -(k02 * x01 + k12 * x11 + k22 * x21)
        c22 = -(k02 * x02 + k12 * x12 + k22 * x22)
        G0, G1, G2 = gl * cq0 + mpg * wz0, gl * cq1 + mpg * wz1, gl * cq2 + mpg * wz2
        M[i, 0, 0], M[i, 0, 1], M[i, 0, 2] = ia + k00, k01, k02
        M[i, 1, 0], M[i, 1, 1], M[i, 1, 2] = k01, ia + k11, k12
        M[i, 2, 0], M[i, 2, 1], M[i, 2, 2] = k02, k12, ia + k22
        H[i, 0] = c00 * v0 + c01 * v1 + c02 * v2 + G0
        H[i, 1] = c10 * v0 + c11 * v1 + c12 * v2 + G1
        H[i, 2] = c20 * v0 + c21 * v1 + c22 * v2 + G2
        ok[i] = True


def model_terms(constants: Array, q: Array, qdot: Array, M: Array, H: Array) -> BoolArray:
    """Fill M (N, 3, 3) and H (N, 3) of N robots (fastmodel constants (N, 14)) at joint states
    q, qdot (N, 3); returns ok (N,) bool, False where the state is degenerate (not finite,
    unreachable, singular): those rows are left for the single-state path to decide."""
    ok = np.zeros(len(q), dtype=np.bool_)
    _model_terms(
        np.ascontiguousarray(constants, dtype=np.float64),
        np.ascontiguousarray(q, dtype=np.float64),
        np.ascontiguousarray(qdot, dtype=np.float64),
        M,
        H,
        ok,
    )
    return ok


@_jit
def _searchsorted_right(xs: Array, x: float) -> int:
    lo, hi = 0, xs.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if xs[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@_jit
def _interp(x: float, xp: Array, fp: Array) -> float:
    """numpy.interp for one x on a strictly increasing xp (numpy's cases in its order: the
    ends, a knot returned as it is, else its formula and its NaN retry)."""
    n = xp.shape[0]
    if x < xp[0]:
        return fp[0]
    if x > xp[n - 1]:
        return fp[n - 1]
    if x == xp[n - 1]:
        return fp[n - 1]
    j = _searchsorted_right(xp, x) - 1
    if x == xp[j]:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    out = slope * (x - xp[j]) + fp[j]
    if math.isnan(out):
        out = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(out) and fp[j] == fp[j + 1]:
            out = fp[j]
    return out


@_jit
def _fuzzy(
    e: Array, edot: Array, grid: Array, mf: Array, slope: Array, rule_e: Array,
    rule_d: Array, rule_k: Array, sel: Array, grid_mf: Array, levels: Array,
    positions: Array, lo: Array, hi: Array, offsets: Array, weights: Array, out: Array,
) -> None:  # fmt: skip
    n = grid.shape[0]
    n_terms = mf.shape[0]  # 7 terms + the zero term
    width = sel.shape[0]
    deg_e = np.empty(n_terms)
    deg_d = np.empty(n_terms)
    cut = np.empty(n_terms)
    p = np.empty(2 * (n_terms - 1))
    y_p = np.empty_like(p)
    a = np.empty_like(p)
    b = np.empty_like(p)
    y_a = np.empty_like(p)
    y_b = np.empty_like(p)
    mu = np.empty(n)
    eps = np.finfo(np.float64).eps
    support = np.empty((n_terms, 2), dtype=np.intp)  # grid indices where each term is > 0
    for k in range(n_terms):
        support[k, 0], support[k, 1] = n, -1
        for i in range(n):
            if mf[k, i] > 0.0:
                support[k, 0] = min(support[k, 0], i)
                support[k, 1] = max(support[k, 1], i)
    last_e, last_d = math.nan, math.nan  # the previous row's clipped inputs
    for r in range(e.shape[0]):
        xe, xd = e[r], edot[r]
        if math.isnan(xe) or math.isnan(xd):
            out[r] = math.nan
            continue
        xe = min(max(xe, -1.0), 1.0)
        xd = min(max(xd, -1.0), 1.0)
        if (
            xe == last_e
            and xd == last_d
            and math.copysign(1.0, xe) == math.copysign(1.0, last_e)
            and math.copysign(1.0, xd) == math.copysign(1.0, last_d)
        ):
            # Same inputs (sign of zero included) as the row before, as when the three gains
            # of a joint share their scalings: the same arithmetic would follow, so its
            # result is reused, bit for bit.
            out[r] = out[r - 1]
            continue
        last_e, last_d = xe, xd
        je = _searchsorted_right(grid, xe) - 1
        jd = _searchsorted_right(grid, xd) - 1
        for k in range(n_terms):
            deg_e[k] = slope[k, je] * (xe - grid[je]) + mf[k, je]
            deg_d[k] = slope[k, jd] * (xd - grid[jd]) + mf[k, jd]
            cut[k] = -math.inf
        for m in range(rule_k.shape[0]):
            k = rule_k[m]
            f = min(deg_e[rule_e[m]], deg_d[rule_d[m]])
            if f > cut[k]:
                cut[k] = f
        for k in range(n_terms):
            if cut[k] == -math.inf:
                cut[k] = 0.0
        cut[n_terms - 1] = 0.0
        # Cut crossings on the rising (m < 7) and falling edges, sorted. A cut at or beyond
        # an edge's ends (0, or the peak) crosses it at a grid point, the left end of its
        # cell or the universe's last point, whose hat correction below is exactly 0 and
        # which leaves the crossings after it in its cell unchanged: only the crossings
        # strictly inside an edge are kept (at most 2 per term with 0 < cut < peak).
        n_edges = 0
        for m in range(p.shape[0]):
            level = cut[m % (n_terms - 1)]
            if lo[m] < level < hi[m]:
                p[n_edges] = _interp(level + offsets[m], levels, positions)
                n_edges += 1
        for m in range(1, n_edges):
            v = p[m]
            j = m - 1
            while j >= 0 and p[j] > v:
                p[j + 1] = p[j]
                j -= 1
            p[j + 1] = v
        # Aggregated membership on the grid and at the crossings. Outside the supports of
        # the terms with a non-zero cut it is exactly 0, so only [i_lo, i_hi] is computed.
        i_lo, i_hi = n, -1
        for k in range(n_terms - 1):
            if cut[k] != 0.0:
                i_lo = min(i_lo, support[k, 0])
                i_hi = max(i_hi, support[k, 1])
        mu[:] = 0.0
        for i in range(i_lo, i_hi + 1):
            best = min(cut[sel[0, i]], grid_mf[0, i])
            for t in range(1, width):
                v = min(cut[sel[t, i]], grid_mf[t, i])
                if v > best:
                    best = v
            mu[i] = best
        for m in range(n_edges):
            x = p[m]
            j = _searchsorted_right(grid, x) - 1
            best = -math.inf
            for k in range(n_terms):
                v = min(slope[k, j] * (x - grid[j]) + mf[k, j], cut[k])
                if v > best:
                    best = v
            y_p[m] = best
            c = min(j, n - 2)
            a[m], b[m] = grid[c], grid[c + 1]
            y_a[m], y_b[m] = mu[c], mu[c + 1]
        for m in range(n_edges - 1, 0, -1):
            if a[m] == a[m - 1]:
                a[m] = p[m - 1]
                y_a[m] = y_p[m - 1]
        area = 0.0
        moment = 0.0
        for i in range(i_lo, i_hi + 1):
            area += mu[i] * weights[i, 0]
            moment += mu[i] * weights[i, 1]
        hat_area = 0.0
        hat_moment = 0.0
        for m in range(n_edges):
            hat2 = (b[m] - a[m]) * (y_p[m] - y_a[m]) - (y_b[m] - y_a[m]) * (p[m] - a[m])
            hat_area += hat2
            hat_moment += (b[m] + a[m] + p[m]) * hat2
        area = area + 0.5 * hat_area
        moment = moment + hat_moment / 6.0
        out[r] = moment / max(area, eps)


def fuzzy_evaluate(tables: tuple[Array, ...], e: Array, edot: Array) -> Array:
    """FuzzyEngine.evaluate of flat inputs e, edot (B,) with the engine's kernel tables
    (FuzzyEngine.kernel_tables); one compiled pass, each evaluation independent of the rest."""
    out = np.empty(len(e))
    _fuzzy(
        np.ascontiguousarray(e, dtype=np.float64),
        np.ascontiguousarray(edot, dtype=np.float64),
        *tables,
        out,
    )
    return out


@_jit
def _computed_torque(
    rows: IndexArray, q: Array, qdot: Array, q_d: Array, qdot_d: Array, qddot_d: Array,
    hold: Array, dt: float, consts: Array, base: Array, low: Array, span: Array,
    e_scale: Array, edot_scale: Array, fuzzy: Array, integral: Array, anti_windup: Array,
    limit: Array, int_e: Array, saturated: Array, grid: Array, mf: Array, slope: Array,
    rule_e: Array, rule_d: Array, rule_k: Array, sel: Array, grid_mf: Array, levels: Array,
    positions: Array, lo: Array, hi: Array, offsets: Array, weights: Array,
    output_limit: float, tau: Array, command: Array, gains: Array, u_out: Array, ok: Array,
) -> None:  # fmt: skip
    R = rows.shape[0]
    e = q_d - q
    edot = qdot_d - qdot
    e_n = np.empty(9 * R)
    d_n = np.empty(9 * R)
    n_f = 0
    for r in range(R):
        i = rows[r]
        if fuzzy[i]:
            for j in range(3):
                for g in range(3):
                    e_n[n_f] = e[r, j] / e_scale[i, g]
                    d_n[n_f] = edot[r, j] / edot_scale[i, g]
                    n_f += 1
    u_f = np.empty(n_f)
    if n_f:
        _fuzzy(
            e_n[:n_f], d_n[:n_f], grid, mf, slope, rule_e, rule_d, rule_k, sel, grid_mf,
            levels, positions, lo, hi, offsets, weights, u_f,
        )  # fmt: skip
    at = 0
    for r in range(R):
        i = rows[r]
        for j in range(3):
            for g in range(3):
                if fuzzy[i]:
                    level = min(abs(u_f[at]) / output_limit, 1.0)
                    gains[r, j, g] = low[i, j, g] + span[i, j, g] * level
                    at += 1
                else:
                    gains[r, j, g] = base[i, j, g]
    M = np.empty((R, 3, 3))
    H = np.empty((R, 3))
    _model_terms(consts[rows], q, qdot, M, H, ok)
    for r in range(R):
        i = rows[r]
        for j in range(3):
            kp, ki, kd = gains[r, j, 0], gains[r, j, 1], gains[r, j, 2]
            u = qddot_d[r, j] + kd * edot[r, j] + kp * e[r, j]
            if integral[i]:
                winding = saturated[i, j] * e[r, j] > 0 and anti_windup[i]
                int_e[i, j] += (0.0 if winding else e[r, j]) * dt
                u = u + ki * int_e[i, j]
            u_out[r, j] = u
        if not ok[r]:
            continue
        lim = limit[i]
        for j in range(3):
            c = M[r, j, 0] * u_out[r, 0] + M[r, j, 1] * u_out[r, 1] + M[r, j, 2] * u_out[r, 2]
            c += H[r, j]
            c = c + hold[r, j]
            command[r, j] = c
            tau[r, j] = min(max(c, -lim), lim)
            saturated[i, j] = (1.0 if c > 0 else (-1.0 if c < 0 else 0.0)) * (abs(c) > lim)


def computed_torque(
    rows: IndexArray, q: Array, qdot: Array, q_d: Array, qdot_d: Array, qddot_d: Array,
    hold: Array, dt: float, state: tuple[Array, ...], tables: tuple[Array, ...],
    output_limit: float,
) -> tuple[Array, Array, Array, Array, BoolArray]:  # fmt: skip
    """The computed-torque law of ComputedTorqueBatch.step for the given rows in one compiled
    call: (tau, command, gains, u, ok). state holds the batch's per-row arrays (constants,
    base, low, span, e_scale, edot_scale, fuzzy, integral, anti_windup, limit, int_e,
    saturated); int_e and saturated are updated. Rows with ok False (degenerate model states)
    have gains, u and the integrator updated but no command: the caller finishes them."""
    R = len(rows)
    tau, command = np.empty((R, 3)), np.empty((R, 3))
    gains, u, ok = np.empty((R, 3, 3)), np.empty((R, 3)), np.zeros(R, dtype=np.bool_)
    _computed_torque(
        rows, q, qdot, q_d, qdot_d, qddot_d, hold, dt, *state, *tables, output_limit,
        tau, command, gains, u, ok,
    )  # fmt: skip
    return tau, command, gains, u, ok


@_jit
def _check(
    rows: Array, qpos: Array, qvel: Array, site_xpos: Array, warning: Array, loop_sites: Array,
    q: Array, q_d: Array, closure_limit: Array, joint_limit: Array, closure: Array,
    error: Array, code: Array,
) -> None:  # fmt: skip
    for r in range(rows.shape[0]):
        i = rows[r]
        finite = True
        for j in range(qpos.shape[1]):
            if not math.isfinite(qpos[i, j]):
                finite = False
        for j in range(qvel.shape[1]):
            if not math.isfinite(qvel[i, j]):
                finite = False
        warned = False
        for w in range(warning.shape[1]):
            if warning[i, w, 1] != 0:
                warned = True
        worst = -math.inf
        for s in range(loop_sites.shape[0]):
            a, b = loop_sites[s, 0], loop_sites[s, 1]
            g0 = site_xpos[i, a, 0] - site_xpos[i, b, 0]
            g1 = site_xpos[i, a, 1] - site_xpos[i, b, 1]
            g2 = site_xpos[i, a, 2] - site_xpos[i, b, 2]
            d2 = g0 * g0 + g1 * g1 + g2 * g2
            if d2 > worst or math.isnan(d2):
                worst = d2
        closure[r] = math.sqrt(worst)
        e = -math.inf
        for j in range(3):
            v = abs(q_d[r, j] - q[r, j])
            if v > e or math.isnan(v):
                e = v
        error[r] = e
        if not finite:
            code[r] = 1
        elif warned:
            code[r] = 2
        elif closure[r] > closure_limit[i]:
            code[r] = 3
        elif error[r] > joint_limit[i]:
            code[r] = 4
        else:
            code[r] = 0


def check_runs(
    rows: IndexArray, qpos: Array, qvel: Array, site_xpos: Array, warning: IndexArray,
    loop_sites: IndexArray, q: Array, q_d: Array, closure_limit: Array, joint_limit: Array,
) -> tuple[Array, Array, IndexArray]:  # fmt: skip
    """After a step, per row: loop closure (m), largest joint error (rad) and why it must stop
    (0 fine, 1 state not finite, 2 MuJoCo warning, 3 loop closure, 4 joint error), checked in
    that order, as simulation's divergence rule says."""
    n = len(rows)
    closure, error, code = np.empty(n), np.empty(n), np.empty(n, dtype=np.intp)
    _check(
        rows, qpos, qvel, site_xpos, warning, loop_sites, q, q_d, closure_limit, joint_limit,
        closure, error, code,
    )  # fmt: skip
    return closure, error, code


@_jit
def _fused_step(
    check: bool, rows: Array, pos: Array, k: int, c: int, qpos: Array, qvel: Array,
    qadr: Array, dadr: Array, padr: int, pdadr: int, half: float, noisy: Array,
    q_bias: Array, qdot_bias: Array,
    q_std: Array, qdot_std: Array, noise: Array, sensed: Array, q_in: Array, qdot_in: Array,
    ref_id: Array, ref_q: Array, ref_qdot: Array, ref_qddot: Array, hold_id: Array,
    hold_stack: Array, dt: float, consts: Array, base: Array, low: Array, span: Array,
    e_scale: Array, edot_scale: Array,
    fuzzy: Array, integral: Array, anti_windup: Array, limit: Array, int_e: Array,
    saturated: Array, grid: Array, mf: Array, slope: Array, rule_e: Array, rule_d: Array,
    rule_k: Array, sel: Array, grid_mf: Array, levels: Array, positions: Array, lo: Array,
    hi: Array, offsets: Array, weights: Array, output_limit: float, alive: Array,
    plant_limit: Array, ctrl_scale: Array, ctrl: Array, closure: Array, q_buf: Array,
    qdot_buf: Array,
    tau_buf: Array, cmd_ring: Array, p_buf: Array, closure_buf: Array, gain_slot: Array,
    gain_buf: Array, count: Array, site_xpos: Array, warning: Array, loop_sites: Array,
    closure_limit: Array, joint_limit: Array, now: Array, error: Array, code: Array,
    ok: Array,
) -> None:  # fmt: skip
    R = rows.shape[0]
    go = np.ones(R, dtype=np.bool_)
    if check:  # step k - 1 of the same rows: as check_runs, with the signals recorded at k - 1
        q_prev, q_d = np.empty((R, 3)), np.empty((R, 3))
        for r in range(R):
            i = rows[r]
            for j in range(3):
                q_prev[r, j] = q_buf[i, k - 1, j]
                q_d[r, j] = ref_q[ref_id[i], k - 1, j]
        _check(
            rows, qpos, qvel, site_xpos, warning, loop_sites, q_prev, q_d, closure_limit,
            joint_limit, now, error, code,
        )  # fmt: skip
        for r in range(R):
            closure[rows[r]] = now[r]
            go[r] = code[r] == 0
    live = np.flatnonzero(go)
    ok_all = ok
    ok = np.zeros(live.shape[0], dtype=np.bool_)
    rows_all, rows, pos = rows, rows[live], pos[live]
    R = rows.shape[0]
    q, qdot = np.empty((R, 3)), np.empty((R, 3))
    q_m, qdot_m = np.empty((R, 3)), np.empty((R, 3))
    q_d, qdot_d, qddot_d = np.empty((R, 3)), np.empty((R, 3)), np.empty((R, 3))
    hold = np.zeros((R, 3))
    for r in range(R):
        i = rows[r]
        u = ref_id[i]
        h = hold_id[i]
        for j in range(3):
            q[r, j] = qpos[i, qadr[j]]
            qdot[r, j] = qvel[i, dadr[j]]
            if half != 0.0:  # the Euler family's positions are half a step ahead
                q[r, j] = q[r, j] - half * qdot[r, j]
            if sensed[i]:
                q_m[r, j] = q_in[i, j]
                qdot_m[r, j] = qdot_in[i, j]
            elif noisy[i]:
                q_m[r, j] = q[r, j] + q_bias[i, j] + q_std[i] * noise[i, c, j]
                qdot_m[r, j] = qdot[r, j] + qdot_bias[i, j] + qdot_std[i] * noise[i, c, 3 + j]
            else:
                q_m[r, j] = q[r, j]
                qdot_m[r, j] = qdot[r, j]
            q_d[r, j] = ref_q[u, k, j]
            qdot_d[r, j] = ref_qdot[u, k, j]
            qddot_d[r, j] = ref_qddot[u, k, j]
            if h >= 0:
                hold[r, j] = hold_stack[h, k, j]
    tau, command = np.empty((R, 3)), np.empty((R, 3))
    gains, u_out = np.empty((R, 3, 3)), np.empty((R, 3))
    _computed_torque(
        pos, q_m, qdot_m, q_d, qdot_d, qddot_d, hold, dt, consts, base, low, span, e_scale,
        edot_scale, fuzzy, integral, anti_windup, limit, int_e, saturated, grid, mf, slope,
        rule_e, rule_d, rule_k, sel, grid_mf, levels, positions, lo, hi, offsets, weights,
        output_limit, tau, command, gains, u_out, ok,
    )  # fmt: skip
    for r in range(R):
        if not ok[r]:
            continue
        i = rows[r]
        lim = plant_limit[i]
        for j in range(3):
            applied = tau[r, j] * alive[i, j]
            ctrl[i, j] = min(max(applied, -lim), lim) * ctrl_scale[i]
            q_buf[i, k, j] = q[r, j]
            qdot_buf[i, k, j] = qdot[r, j]
            tau_buf[i, k, j] = applied
            cmd_ring[i, c, j] = command[r, j]
            p_buf[i, k, j] = qpos[i, padr + j]
            if half != 0.0:
                p_buf[i, k, j] = p_buf[i, k, j] - half * qvel[i, pdadr + j]
        closure_buf[i, k] = closure[i]
        count[i] = k + 1
        s = gain_slot[i]
        if s >= 0:
            for j in range(3):
                for g in range(3):
                    gain_buf[s, k, j, g] = gains[r, j, g]
    for r in range(rows_all.shape[0]):
        ok_all[r] = False
    for a in range(live.shape[0]):
        ok_all[live[a]] = ok[a]


def fused_step(*args: Any) -> None:
    """One control step of ComputedTorque rows between two physics steps, in one compiled
    call. When check (first argument) is True it first checks step k - 1 of the same rows as
    check_runs does (closure, error and code, per row, into now, error, code; the loop
    closure also into closure), and a row with a nonzero code goes no further. Then, for the
    others, the step k before the physics: read q, qdot, p from the batch state (q, p minus
    half times their rates: half is dt/2 for the Euler family, whose positions are half a step
    ahead, else 0), add each
    run's noise (or, for a row with sensed True, take q_in, qdot_in: its measurement, see
    measure), the computed-torque law (as computed_torque), apply actuator losses and the
    plant's range to ctrl (times the row's ctrl_scale: MuJoCo ctrl per N.m), write the step's
    signals into the buffers (the command into its ring at c) and count = k + 1. ok (last
    argument) is True for the rows that did all of it; False for a checked-out row (code
    nonzero) or one whose model state is degenerate (nothing of it written: the caller
    finishes it). See sim.control_step."""
    _fused_step(*args)


@_jit
def _apply_disturbances(
    rows: IndexArray, slots: IndexArray, dist: Array, col: int, dadr: IndexArray,
    platform: int, qfrc: Array, xfrc: Array,
) -> None:  # fmt: skip
    for r in range(rows.shape[0]):
        i, s = rows[r], slots[r]
        for j in range(3):
            qfrc[i, dadr[j]] = dist[s, col, j]
            xfrc[i, platform, j] = dist[s, col, 3 + j]
            xfrc[i, platform, 3 + j] = dist[s, col, 6 + j]


def apply_disturbances(
    rows: IndexArray, slots: IndexArray, dist: Array, col: int, dadr: IndexArray,
    platform: int, qfrc: Array, xfrc: Array,
) -> None:  # fmt: skip
    """Write disturbance column col of each row's set (dist (sets, substeps, 9): joint torque
    N.m, platform force N and torque N.m) into the batch's qfrc_applied at the actuated dofs
    dadr and xfrc_applied of the platform body, as Plant.set_disturbance does for one run."""
    _apply_disturbances(rows, slots, dist, col, dadr, platform, qfrc, xfrc)


@_jit
def _measure(
    rows: IndexArray, active: Array, k: int, c: int, qpos: Array, qvel: Array,
    qadr: IndexArray, dadr: IndexArray, half: float, delay: IndexArray, ring_q: Array,
    ring_qd: Array, noisy: Array, q_bias: Array, qdot_bias: Array, q_std: Array, qdot_std: Array,
    noise: Array, res: Array, est: IndexArray, period: float, q_prev: Array, b: Array,
    a: Array, z: Array, slot: IndexArray, q_in: Array, qdot_in: Array, q_buf: Array,
    qdot_buf: Array,
) -> None:  # fmt: skip
    L = ring_q.shape[1]
    at = k % L
    for r in range(rows.shape[0]):
        i = rows[r]
        if not active[i]:
            continue
        src = (k - delay[i]) % L
        s = slot[i]
        for j in range(3):
            ring_q[i, at, j] = qpos[i, qadr[j]]
            ring_qd[i, at, j] = qvel[i, dadr[j]]
            if half != 0.0:
                ring_q[i, at, j] = ring_q[i, at, j] - half * ring_qd[i, at, j]
        for j in range(3):
            qs = ring_q[i, src, j]
            qds = ring_qd[i, src, j]
            if noisy[i]:
                qs = qs + q_bias[i, j] + q_std[i] * noise[i, c, j]
                qds = qds + qdot_bias[i, j] + qdot_std[i] * noise[i, c, 3 + j]
            if res[i] > 0:
                qs = math.floor(qs / res[i] + 0.5) * res[i]
            if est[i] > 0:
                x = (qs - q_prev[i, j]) / period
                if est[i] == 2:
                    y = b[i, 0] * x + z[i, j, 0]
                    z[i, j, 0] = b[i, 1] * x - a[i, 1] * y + z[i, j, 1]
                    z[i, j, 1] = b[i, 2] * x - a[i, 2] * y
                    qds = y
                else:
                    qds = x
            q_prev[i, j] = qs
            q_in[i, j] = qs
            qdot_in[i, j] = qds
            q_buf[s, k, j] = qs
            qdot_buf[s, k, j] = qds


def measure(*args: Any) -> None:
    """The joint sensors of the rows (of rows) whose active flag is set, at step k: the
    arithmetic of sim.measurement.Measurement.measure, operation for operation, reading the
    true state from the batch's qpos, qvel and writing q_in, qdot_in (N, 3) and the recorded
    q_buf, qdot_buf at each row's slot. See sim.measurement."""
    _measure(*args)
