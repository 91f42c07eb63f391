"""Closed-form kinematics of the 3-RRPaR robot (Section II of the paper).

Frames: the base frame O{x, y, z} has z up; the robot hangs below it. Limb i has the frame
(x_i, y_i, z_i) = Rz(phi_i) (x, y, z) at A_i = r x_i (Eq. 3), y_i along the actuated joint axis.

Sign convention (see docs/model.md): q1i is the angle of Eq. 2, measured from x_i towards z_i,
so an upper link pointing down has q1i < 0. That is a rotation about -y_i, hence the joint axis
used in Eqs. 9-13 is u_i = -y_i (the paper prints +y_i in Eq. 10). Every array function accepts
leading batch dimensions: p of shape (..., 3), q of shape (..., 3).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from delta_sim._types import Array
from delta_sim.model.params import Geometry

__all__ = [
    "Branch",
    "JointMotion",
    "LimbAngles",
    "SingularityMeasure",
    "UnreachableError",
    "actuated_angles",
    "base_points",
    "branch_signs",
    "elbow_points",
    "forward_kinematics",
    "inverse_kinematics",
    "jacobian",
    "jacobian_dot",
    "jacobian_factors",
    "joint_axes",
    "joint_motion",
    "limb_rotations",
    "platform_points",
    "platform_velocity",
    "sample_workspace",
    "singularity",
]

Branch = Literal["out", "in"]


class UnreachableError(ValueError):
    """A platform position outside the workspace, or joint angles with no assembly."""


@dataclass(frozen=True)
class LimbAngles:
    """Joint angles of every limb (rad), each of shape (..., 3): one column per limb.

    q1: actuated angle at A_i (Eq. 2), in [-3 pi/2, pi/2) so that it is continuous for links
    below the base plane; q2: elbow angle in the x_i-z_i plane; q3: angle of the rod
    from y_i (Eq. 4), taken in [0, pi].
    """

    q1: Array
    q2: Array
    q3: Array


@dataclass(frozen=True)
class JointMotion:
    """Actuated joint positions (rad), rates (rad/s), accelerations (rad/s^2), shape (..., 3)."""

    q: Array
    qdot: Array
    qddot: Array


@dataclass(frozen=True)
class SingularityMeasure:
    """Distances from the two kinds of singularity, each in [0, 1], 0 at the singularity.

    inverse: B of Eq. 13 singular (a limb stretched or folded, min_i |u_i . (a_i x b_i)| / (a b));
    the platform can stay while an actuator moves. direct: A of Eq. 13 singular (smallest singular
    value of A divided by b); the platform can move while the actuators are locked.
    """

    inverse: Array
    direct: Array


def limb_rotations(geometry: Geometry) -> Array:
    """Rotation of each limb frame in the base frame, shape (3, 3, 3); columns x_i, y_i, z_i."""
    c, s = np.cos(geometry.phi), np.sin(geometry.phi)
    rot = np.zeros((3, 3, 3))
    rot[:, 0, 0], rot[:, 1, 0] = c, s
    rot[:, 0, 1], rot[:, 1, 1] = -s, c
    rot[:, 2, 2] = 1.0
    return rot


def base_points(geometry: Geometry) -> Array:
    """Actuated joint centres A_i = r x_i in the base frame (m), shape (3, 3), one row a limb."""
    return geometry.r * limb_rotations(geometry)[:, :, 0]


def joint_axes(geometry: Geometry) -> Array:
    """Unit axes u_i = -y_i about which q1i turns (rows), so that dB_i/dq1i = u_i x a_i."""
    return -limb_rotations(geometry)[:, :, 1]


def platform_points(p: ArrayLike, geometry: Geometry) -> Array:
    """Platform joint centres C_i = p + h x_i (m), shape (..., 3, 3)."""
    p = np.asarray(p, dtype=float)
    return p[..., None, :] + geometry.h * limb_rotations(geometry)[:, :, 0]


def branch_signs(branch: Branch | Sequence[Branch]) -> Array:
    """Sign of q2 for each limb: -1 for knee-out (elbow outside the line A_iC_i), +1 knee-in."""
    branches = (branch,) * 3 if isinstance(branch, str) else tuple(branch)
    if len(branches) != 3 or any(b not in ("out", "in") for b in branches):
        raise ValueError(f"branch must be 'out', 'in' or three of them, got {branch!r}")
    return np.array([-1.0 if b == "out" else 1.0 for b in branches])


def _first_bad(mask: Array, p: Array) -> str:
    index = np.argwhere(mask)[0]
    point = p[tuple(index[:-1])] if p.ndim > 1 else p
    where = f" (sample {tuple(int(i) for i in index[:-1])})" if p.ndim > 1 else ""
    return f"p = {np.array2string(point, precision=6)} m{where}, limb {int(index[-1]) + 1}"


def inverse_kinematics(
    p: ArrayLike, geometry: Geometry, branch: Branch | Sequence[Branch] = "out"
) -> LimbAngles:
    """All joint angles of every limb for platform positions p (m), Eqs. 2-7.

    Raises UnreachableError naming the first point and limb for which Eq. 4 or Eq. 6 has no
    real solution.
    """
    p = np.asarray(p, dtype=float)
    rot = limb_rotations(geometry)
    # Eq. 3: c_i = Rz(phi_i)^T p + (h - r, 0, 0), for every limb at once.
    c = np.einsum("lji,...j->...li", rot, p)
    c[..., 0] += geometry.h - geometry.r
    cx, cy, cz = c[..., 0], c[..., 1], c[..., 2]
    a, b = geometry.a, geometry.b
    ratio = cy / b
    bad = ~(np.abs(ratio) < 1.0)
    if np.any(bad):
        raise UnreachableError(
            f"unreachable (rod parallel to its joint axis): {_first_bad(bad, p)}"
        )
    q3 = np.arccos(ratio)  # Eq. 4
    b_eff = b * np.sin(q3)
    k = (cx**2 + cy**2 + cz**2 - a**2 - b**2) / (2.0 * a * b_eff)  # Eq. 7
    bad = ~(np.abs(k) <= 1.0)
    if np.any(bad):
        raise UnreachableError(
            f"unreachable (limb cannot stretch or fold to it): {_first_bad(bad, p)}"
        )
    q2 = branch_signs(branch) * np.arccos(k)  # Eq. 6
    q1 = np.arctan2(cz, cx) - np.arctan2(b_eff * np.sin(q2), a + b_eff * np.cos(q2))
    # Wrapped to [-3 pi/2, pi/2): continuous for every link pointing below the base plane.
    q1 = np.mod(q1 + 1.5 * np.pi, 2.0 * np.pi) - 1.5 * np.pi
    return LimbAngles(q1=q1, q2=q2, q3=q3)


def actuated_angles(
    p: ArrayLike, geometry: Geometry, branch: Branch | Sequence[Branch] = "out"
) -> Array:
    """Actuated joint angles q = (q11, q12, q13) (rad) for platform positions p (m)."""
    return inverse_kinematics(p, geometry, branch).q1


def elbow_points(q: ArrayLike, geometry: Geometry) -> Array:
    """Elbow centres B_i = A_i + a (cos q1i x_i + sin q1i z_i) (m), shape (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    rot = limb_rotations(geometry)
    direction = np.cos(q)[..., None] * rot[:, :, 0] + np.sin(q)[..., None] * rot[:, :, 2]
    return base_points(geometry) + geometry.a * direction


def forward_kinematics(
    q: ArrayLike, geometry: Geometry, assembly: Literal["below", "above"] = "below"
) -> Array:
    """Platform position p (m) for actuated angles q (rad): intersection of three spheres.

    P lies at distance b from each S_i = B_i - h x_i; of the two intersections the one below the
    plane of the sphere centres is the assembly mode of the robot ("above" gives the other one).
    Raises UnreachableError if the spheres do not meet.
    """
    q = np.asarray(q, dtype=float)
    centres = elbow_points(q, geometry) - geometry.h * limb_rotations(geometry)[:, :, 0]
    s1 = centres[..., 0, :]
    e1 = centres[..., 1, :] - s1
    e2 = centres[..., 2, :] - s1
    n = np.cross(e1, e2)
    n2 = np.sum(n * n, axis=-1, keepdims=True)
    # Collinear sphere centres (n2 = 0, a degenerate robot) give NaN here: no assembly, and
    # reported as such just below rather than as numpy's divide warning.
    with np.errstate(invalid="ignore", divide="ignore"):
        offset = np.cross(
            np.sum(e1 * e1, axis=-1, keepdims=True) * e2
            - np.sum(e2 * e2, axis=-1, keepdims=True) * e1,
            n,
        ) / (2.0 * n2)
    depth2 = geometry.b**2 - np.sum(offset * offset, axis=-1)
    if np.any(~(depth2 >= 0.0)):
        index = np.argwhere(~(depth2 >= 0.0))[0]
        angles = q[tuple(index)] if q.ndim > 1 else q
        raise UnreachableError(
            f"no assembly for q = {np.array2string(angles, precision=6)} rad: the rods cannot meet"
        )
    normal = n / np.sqrt(n2)
    downward = normal[..., 2:3] > 0.0 if assembly == "below" else normal[..., 2:3] < 0.0
    normal = np.where(downward, -normal, normal)
    return s1 + offset + np.sqrt(depth2)[..., None] * normal


def _link_vectors(q: Array, p: Array, geometry: Geometry) -> tuple[Array, Array]:
    """a_i = A_iB_i and b_i = B_iC_i (m), each of shape (..., 3, 3)."""
    elbows = elbow_points(q, geometry)
    return elbows - base_points(geometry), platform_points(p, geometry) - elbows


def jacobian_factors(q: ArrayLike, p: ArrayLike, geometry: Geometry) -> tuple[Array, Array]:
    """A (..., 3, 3) with rows b_i^T and the diagonal of B (..., 3), u_i . (a_i x b_i) (Eq. 13)."""
    q, p = np.asarray(q, dtype=float), np.asarray(p, dtype=float)
    a_vec, b_vec = _link_vectors(q, p, geometry)
    b_diag = np.sum(joint_axes(geometry) * np.cross(a_vec, b_vec), axis=-1)
    return b_vec, b_diag


def jacobian(q: ArrayLike, p: ArrayLike, geometry: Geometry) -> Array:
    """J = B^-1 A (Eq. 14), qdot = J pdot, in rad/m; shape (..., 3, 3)."""
    a_mat, b_diag = jacobian_factors(q, p, geometry)
    return a_mat / b_diag[..., None]


def platform_velocity(q: ArrayLike, p: ArrayLike, qdot: ArrayLike, geometry: Geometry) -> Array:
    """pdot = J^-1 qdot (Eq. 20), m/s, by solving A pdot = B qdot."""
    a_mat, b_diag = jacobian_factors(q, p, geometry)
    rhs = b_diag * np.asarray(qdot, dtype=float)
    return np.linalg.solve(a_mat, rhs[..., None])[..., 0]


def jacobian_dot(q: ArrayLike, p: ArrayLike, pdot: ArrayLike, geometry: Geometry) -> Array:
    """Time derivative of J along a motion with platform velocity pdot (m/s), in rad/(m s).

    From d/dt (A pdot = B qdot): Jdot = B^-1 (Adot - Bdot J), with adot_i = qdot_i u_i x a_i,
    bdot_i = pdot - adot_i and Bdot_ii = u_i . (adot_i x b_i + a_i x bdot_i).
    """
    q, p, pdot = (np.asarray(x, dtype=float) for x in (q, p, pdot))
    a_vec, b_vec = _link_vectors(q, p, geometry)
    u = joint_axes(geometry)
    b_diag = np.sum(u * np.cross(a_vec, b_vec), axis=-1)
    jac = b_vec / b_diag[..., None]
    qdot = np.einsum("...ij,...j->...i", jac, pdot)
    a_dot = qdot[..., None] * np.cross(u, a_vec)
    b_dot = pdot[..., None, :] - a_dot
    b_diag_dot = np.sum(u * (np.cross(a_dot, b_vec) + np.cross(a_vec, b_dot)), axis=-1)
    return (b_dot - b_diag_dot[..., None] * jac) / b_diag[..., None]


def joint_motion(
    p: ArrayLike,
    pdot: ArrayLike,
    pddot: ArrayLike,
    geometry: Geometry,
    branch: Branch | Sequence[Branch] = "out",
) -> JointMotion:
    """Actuated joint motion of a Cartesian platform motion, without finite differences.

    q from the IK, qdot = J pdot (Eq. 14), qddot = J pddot + Jdot pdot.
    """
    p, pdot, pddot = (np.asarray(x, dtype=float) for x in (p, pdot, pddot))
    q = actuated_angles(p, geometry, branch)
    jac = jacobian(q, p, geometry)
    jac_dot = jacobian_dot(q, p, pdot, geometry)
    qdot = np.einsum("...ij,...j->...i", jac, pdot)
    qddot = np.einsum("...ij,...j->...i", jac, pddot) + np.einsum("...ij,...j->...i", jac_dot, pdot)
    return JointMotion(q=q, qdot=qdot, qddot=qddot)


def singularity(q: ArrayLike, p: ArrayLike, geometry: Geometry) -> SingularityMeasure:
    """How far (q, p) is from inverse (B singular) and direct (A singular) singularities."""
    a_mat, b_diag = jacobian_factors(q, p, geometry)
    inverse = np.min(np.abs(b_diag), axis=-1) / (geometry.a * geometry.b)
    direct = np.asarray(np.linalg.svd(a_mat, compute_uv=False)[..., -1] / geometry.b, dtype=float)
    return SingularityMeasure(inverse=inverse, direct=direct)


def sample_workspace(
    geometry: Geometry,
    n: int,
    seed: int,
    margin: float = 0.05,
    low: tuple[float, float, float] = (-0.18, -0.15, -0.36),
    high: tuple[float, float, float] = (0.18, 0.22, -0.16),
) -> Array:
    """n platform positions (m), uniform in the box [low, high], that both branches reach with
    both singularity measures at least margin; seeded, so the same seed gives the same points."""
    rng = np.random.default_rng(seed)
    points: list[Array] = []
    while len(points) < n:
        p = rng.uniform(low, high)
        try:
            for branch in ("out", "in"):
                q = actuated_angles(p, geometry, branch)
                s = singularity(q, p, geometry)
                if min(float(s.inverse), float(s.direct)) < margin:
                    raise UnreachableError("near a singularity")
        except UnreachableError:
            continue
        points.append(p)
    return np.array(points)
