"""Single-state fast path of the analytic model: M, C, G, H of Eq. 26 for ONE joint state.

:func:`delta_sim.model.dynamics.dynamics_terms` is the reference: batched numpy, well tested, but on
a single state its ~30 numpy calls on 3x3 arrays cost a few hundred microseconds, most of it
per-call overhead. The controller needs exactly one state per control step, so this module evaluates
the same math with plain Python floats and hand-written 3x3 algebra, and builds the four result
arrays at the end (one ``np.array`` call). It agrees with the reference to rounding
(tests/test_fastmodel.py checks 1e-12 relative on random reachable states).

The math, per limb i with x_i = (c_i, s_i, 0), z = (0, 0, 1), u_i = -y_i = (s_i, -c_i, 0):

* sphere centres S_i = B_i - h x_i = (r - h + a cos q_i) x_i + a sin q_i z; the platform P is
  the intersection of the three spheres |P - S_i| = b below the plane of the centres (the same
  construction as :func:`delta_sim.model.kinematics.forward_kinematics`);
* link vectors a_i = a (cos q_i x_i + sin q_i z), b_i = C_i - B_i = P - S_i, and the tangent
  t_i = da_i/dq_i = u_i x a_i = a (-sin q_i x_i + cos q_i z);
* Eq. 13: A has rows b_i^T, B_ii = u_i . (a_i x b_i) = t_i . b_i; J^-1 = A^-1 diag(B) with
  A^-1 from the adjugate (columns b_1 x b_2, b_2 x b_0, b_0 x b_1 over det A);
* pdot = J^-1 qdot; adot_i = qdot_i t_i, bdot_i = pdot - adot_i and
  Bdot_ii = u_i . (adot_i x b_i + a_i x bdot_i) = t_i . pdot - qdot_i (a^2 + a_i . b_i)
  (u_i x t_i = -a_i, |t_i| = a); Jdot = B^-1 (Adot - Bdot J), row i
  (bdot_i - Bdot_ii b_i / B_ii) / B_ii;
* K = m J^-T J^-1 (m = m_p + 3 m_b), M = I_a 1 + K, C = J^-T m d(J^-1)/dt = -K Jdot J^-1
  (d(J^-1)/dt = -J^-1 Jdot J^-1), G = (m_a/2 + m_b) g a cos q + m g (J^-1)_{3,:},
  H = C qdot + G.

Degenerate states are handed to the reference so that they behave exactly like it: spheres
that do not meet (``kinematics.UnreachableError``, same message), collinear sphere centres,
det A = 0 (``numpy.linalg.LinAlgError``), a zero B_ii (inverse singularity: the reference
returns non-finite C and H), and non-finite angles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from delta_sim._types import Array
from delta_sim.compiled import kernels
from delta_sim.model import dynamics, kinematics
from delta_sim.model.dynamics import DynamicsTerms
from delta_sim.model.params import RobotParams

__all__ = ["FastModel", "evaluate_many", "fast_dynamics_terms"]

_Constants = tuple[float, float, float, float, float, float, float, float, float, float, float,
                   float, float, float]  # fmt: skip

_cos, _sin, _sqrt = math.cos, math.sin, math.sqrt
_asarray, _array, _float64 = np.asarray, np.array, np.float64


def _constants(params: RobotParams) -> _Constants:
    """The per-robot numbers of the fast path, from the robot parameters.

    (c_0, s_0, c_1, s_1, c_2, s_2) = cos / sin of phi_i; r - h (m); a (m); b^2 (m^2);
    a^2 (m^2); I_a = (m_a/3 + m_b) a^2 (kg m^2); m = m_p + 3 m_b (kg); m g (N);
    (m_a/2 + m_b) g a (N.m).
    """
    g, m = params.geometry, params.masses
    phi0, phi1, phi2 = g.phi
    a = float(g.a)
    return (
        _cos(phi0), _sin(phi0), _cos(phi1), _sin(phi1), _cos(phi2), _sin(phi2),
        float(g.r) - float(g.h),
        a,
        float(g.b) ** 2,
        a * a,
        (m.m_a / 3.0 + m.m_b) * a**2,
        m.platform_mass,
        m.platform_mass * m.g,
        (0.5 * m.m_a + m.m_b) * m.g * a,
    )  # fmt: skip


def _state(x: ArrayLike, name: str) -> list[float]:
    """One joint vector of 3 values as Python floats (rad or rad/s)."""
    arr = _asarray(x, dtype=_float64)
    if arr.shape != (3,):
        raise ValueError(f"the fast model takes one state: {name} of shape (3,), got {arr.shape}")
    return arr.tolist()


def _evaluate(k: _Constants, params: RobotParams, q: ArrayLike, qdot: ArrayLike) -> DynamicsTerms:
    """M, C, G, H at (q rad, qdot rad/s) for the robot whose constants are k (see module doc)."""
    q0, q1, q2 = _state(q, "q")
    v0, v1, v2 = _state(qdot, "qdot")
    c0, s0, c1, s1, c2, s2, rh, a, b2, a2, ia, mp, mpg, gl = k
    try:
        cq0, cq1, cq2 = _cos(q0), _cos(q1), _cos(q2)
        sq0, sq1, sq2 = _sin(q0), _sin(q1), _sin(q2)
    except ValueError:  # +-inf: the reference reports what it makes of it
        return dynamics.dynamics_terms(q, qdot, params)

    # Sphere centres S_i = rho_i x_i + zeta_i z, with rho_i = r - h + a cos q_i.
    rho0, rho1, rho2 = rh + a * cq0, rh + a * cq1, rh + a * cq2
    zt0, zt1, zt2 = a * sq0, a * sq1, a * sq2
    sx0, sy0 = rho0 * c0, rho0 * s0
    sx1, sy1 = rho1 * c1, rho1 * s1
    sx2, sy2 = rho2 * c2, rho2 * s2

    # Forward kinematics: intersection of the three spheres of radius b.
    e1x, e1y, e1z = sx1 - sx0, sy1 - sy0, zt1 - zt0
    e2x, e2y, e2z = sx2 - sx0, sy2 - sy0, zt2 - zt0
    nx = e1y * e2z - e1z * e2y
    ny = e1z * e2x - e1x * e2z
    nz = e1x * e2y - e1y * e2x
    n2 = nx * nx + ny * ny + nz * nz
    if not n2 > 0.0:  # collinear centres (or NaN): no unique circle, the reference decides
        return dynamics.dynamics_terms(q, qdot, params)
    l1 = e1x * e1x + e1y * e1y + e1z * e1z
    l2 = e2x * e2x + e2y * e2y + e2z * e2z
    wx, wy, wz = l1 * e2x - l2 * e1x, l1 * e2y - l2 * e1y, l1 * e2z - l2 * e1z
    f = 0.5 / n2
    ox = (wy * nz - wz * ny) * f
    oy = (wz * nx - wx * nz) * f
    oz = (wx * ny - wy * nx) * f
    depth2 = b2 - (ox * ox + oy * oy + oz * oz)
    if not depth2 >= 0.0:  # the rods cannot meet: the reference raises UnreachableError
        return dynamics.dynamics_terms(q, qdot, params)
    d = _sqrt(depth2) / _sqrt(n2)
    if nz > 0.0:  # the assembly below the plane of the centres
        d = -d
    px, py, pz = sx0 + ox + d * nx, sy0 + oy + d * ny, zt0 + oz + d * nz

    # Rods b_i = P - S_i, tangents t_i = a (-sin q_i x_i + cos q_i z), B_ii = t_i . b_i.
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

    # J^-1 = A^-1 diag(B): column j is B_jj times column j of adj(A) / det A.
    ax0, ay0, az0 = by1 * bz2 - bz1 * by2, bz1 * bx2 - bx1 * bz2, bx1 * by2 - by1 * bx2
    ax1, ay1, az1 = by2 * bz0 - bz2 * by0, bz2 * bx0 - bx2 * bz0, bx2 * by0 - by2 * bx0
    ax2, ay2, az2 = by0 * bz1 - bz0 * by1, bz0 * bx1 - bx0 * bz1, bx0 * by1 - by0 * bx1
    det = bx0 * ax0 + by0 * ay0 + bz0 * az0
    if det == 0.0 or B0 == 0.0 or B1 == 0.0 or B2 == 0.0:  # singular: as the reference does
        return dynamics.dynamics_terms(q, qdot, params)
    f0, f1, f2 = B0 / det, B1 / det, B2 / det
    wx0, wy0, wz0 = ax0 * f0, ay0 * f0, az0 * f0
    wx1, wy1, wz1 = ax1 * f1, ay1 * f1, az1 * f1
    wx2, wy2, wz2 = ax2 * f2, ay2 * f2, az2 * f2

    # Platform velocity pdot = J^-1 qdot (m/s).
    ux = wx0 * v0 + wx1 * v1 + wx2 * v2
    uy = wy0 * v0 + wy1 * v1 + wy2 * v2
    uz = wz0 * v0 + wz1 * v1 + wz2 * v2

    # Jdot = B^-1 (Adot - Bdot J), row i = (bdot_i - Bdot_ii b_i / B_ii) / B_ii.
    r0, r1, r2 = 1.0 / B0, 1.0 / B1, 1.0 / B2
    ab0 = a * (cq0 * (c0 * bx0 + s0 * by0) + sq0 * bz0)  # a_i . b_i
    ab1 = a * (cq1 * (c1 * bx1 + s1 * by1) + sq1 * bz1)
    ab2 = a * (cq2 * (c2 * bx2 + s2 * by2) + sq2 * bz2)
    g0 = (tx0 * ux + ty0 * uy + tz0 * uz - v0 * (a2 + ab0)) * r0 * r0  # Bdot_ii / B_ii^2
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

    # X = Jdot J^-1 (1/s), X_ij = (row i of Jdot) . (column j of J^-1).
    x00 = jx0 * wx0 + jy0 * wy0 + jz0 * wz0
    x01 = jx0 * wx1 + jy0 * wy1 + jz0 * wz1
    x02 = jx0 * wx2 + jy0 * wy2 + jz0 * wz2
    x10 = jx1 * wx0 + jy1 * wy0 + jz1 * wz0
    x11 = jx1 * wx1 + jy1 * wy1 + jz1 * wz1
    x12 = jx1 * wx2 + jy1 * wy2 + jz1 * wz2
    x20 = jx2 * wx0 + jy2 * wy0 + jz2 * wz0
    x21 = jx2 * wx1 + jy2 * wy1 + jz2 * wz1
    x22 = jx2 * wx2 + jy2 * wy2 + jz2 * wz2

    # K = m J^-T J^-1 (kg m^2, symmetric); M = I_a 1 + K; C = -K X.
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

    # G = (m_a/2 + m_b) g a cos q + m g (J^-1)_{z,:} (N.m); H = C qdot + G.
    G0, G1, G2 = gl * cq0 + mpg * wz0, gl * cq1 + mpg * wz1, gl * cq2 + mpg * wz2
    H0 = c00 * v0 + c01 * v1 + c02 * v2 + G0
    H1 = c10 * v0 + c11 * v1 + c12 * v2 + G1
    H2 = c20 * v0 + c21 * v1 + c22 * v2 + G2

    out = _array(
        (
            ia + k00, k01, k02, k01, ia + k11, k12, k02, k12, ia + k22,
            c00, c01, c02, c10, c11, c12, c20, c21, c22,
            G0, G1, G2,
            H0, H1, H2,
        )
    )  # fmt: skip
    # Four non-overlapping views of one buffer; each is an ordinary writable float64 array.
    return DynamicsTerms(
        M=out[0:9].reshape(3, 3), C=out[9:18].reshape(3, 3), G=out[18:21], H=out[21:24]
    )


@dataclass(frozen=True)
class FastModel:
    """The analytic model of one robot, evaluated fast on one state at a time.

    ``FastModel(params)(q, qdot)`` equals ``dynamics.dynamics_terms(q, qdot, params)`` (to
    rounding) for q (rad) and qdot (rad/s) of shape (3,); no batch dimensions. The per-robot
    constants are computed once at construction; the object is immutable and keeps no state
    between calls, so it is safe to share between threads.
    """

    params: RobotParams
    _k: _Constants = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_k", _constants(self.params))

    def __call__(self, q: ArrayLike, qdot: ArrayLike) -> DynamicsTerms:
        """M, C (kg m^2), G and H = C qdot + G (N.m) at joint state (q rad, qdot rad/s).

        Raises kinematics.UnreachableError when the spheres do not meet (no assembly for q),
        exactly like the reference.
        """
        return _evaluate(self._k, self.params, q, qdot)


def fast_dynamics_terms(q: ArrayLike, qdot: ArrayLike, params: RobotParams) -> DynamicsTerms:
    """Drop-in single-state replacement of :func:`delta_sim.model.dynamics.dynamics_terms`.

    M, C (kg m^2), G and H = C qdot + G (N.m) at q (rad) and qdot (rad/s), each of shape (3,).
    Derives the few per-robot constants on every call (about a microsecond); hold a
    :class:`FastModel` to skip that. Raises kinematics.UnreachableError like the reference.
    """
    return _evaluate(_constants(params), params, q, qdot)


def evaluate_many(
    models: Sequence[FastModel], q: Array, qdot: Array
) -> tuple[Array, Array, dict[int, Exception]]:
    """M (N, 3, 3, kg m^2) and H (N, 3, N.m) of N robots, row i at (q[i] rad, qdot[i] rad/s).

    The closed loop's model call for a whole batch. Row i equals ``models[i](q[i], qdot[i])``; a row
    whose state cannot be assembled gets NaN and its exception (what the single-state call raises:
    kinematics.UnreachableError or numpy.linalg.LinAlgError) in the returned dict. With compiled
    kernels (delta_sim.compiled.kernels) all rows go through one compiled call and only degenerate
    rows through the single-state path.
    """
    n = len(models)
    M, H = np.empty((n, 3, 3)), np.empty((n, 3))
    failures: dict[int, Exception] = {}
    todo: Sequence[int] = range(n)
    if n and kernels.ENABLED:
        constants = np.array([m._k for m in models]).reshape(n, -1)
        ok = kernels.model_terms(constants, q, qdot, M, H)
        todo = np.flatnonzero(~ok).tolist()
    for i in todo:
        try:
            terms = models[i](q[i], qdot[i])
        except (kinematics.UnreachableError, np.linalg.LinAlgError) as exc:
            M[i], H[i] = np.nan, np.nan
            failures[i] = exc
        else:
            M[i], H[i] = terms.M, terms.H
    return M, H, failures
