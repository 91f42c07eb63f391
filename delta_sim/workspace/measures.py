"""Every pointwise measure of the workspace at a set of platform positions (Maps):
evaluate, and evaluate_grid one x-slab of a grid at a time.

- assembly mode: det A (Eq. 13, rows b_i = P - S_i with S_i = B_i - h x_i) equals
  (P - S_1) . ((S_2 - S_1) x (S_3 - S_1)): it changes sign where the platform crosses the plane
  of the S_i (there the two forward-kinematics solutions meet) and where the S_i become
  collinear or two of them coincide (r - h < a lets them meet on the z axis; the rods then
  pivot about one point). Both are direct singularities. Points with the sign of the home
  pose (home_sign) are the ones the mechanism reaches without passing a direct singularity
  (forward_kinematics' "below" is a different, height-based choice that disagrees with it
  where the plane of the sphere centres is steep).
- usable, pointwise: reachable (delta_sim.workspace.grid), in the home assembly mode, both
  singularity measures of kinematics.singularity at least `margin` (the measure
  check_reference uses) and actuated angles inside the optional joint limits
  (Maps.usable_pointwise); connected to the home pose is delta_sim.workspace.regions' part.
- condition number kappa = sigma_max(J) / sigma_min(J) of J = B^-1 A (Eq. 14, every entry in
  rad/m, so kappa is unit-free).
- force capability: the radius (N) of the largest ball of platform forces F, centred on zero,
  that the actuators can exert on the environment while also holding the robot and payload
  against gravity: at zero velocity tau = J^-T F + G(q) with |tau_i| <= tau_max. That is the
  minimum over directions of the largest force in that direction; per joint face it is
  (tau_max - |G_i|) / |(J^-T)_i|, 0 where gravity alone saturates a joint.
- acceleration capability: the same for platform accelerations a (m/s^2) from rest, with
  tau = M(q) J a + G(q) (Eq. 26 at zero velocity, qddot = J a).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from delta_sim._types import Array
from delta_sim.model import dynamics, kinematics
from delta_sim.workspace.grid import Grid, Mask, reachable
from delta_sim.workspace.spec import WorkspaceSpec

__all__ = ["Maps", "capability", "evaluate", "evaluate_grid", "home_sign"]


@dataclass(frozen=True)
class Maps:
    """Every measure at a set of points (shape (...) of the points); NaN where not defined.

    reachable, home_mode, within_limits: booleans. inverse, direct: kinematics.singularity
    measures; det_a: det A (m^3); condition: kappa(J); force (N), acceleration (m/s^2): the
    capabilities of the module docstring (NaN outside the home assembly mode); q: actuated
    angles (rad).
    """

    reachable: Mask
    home_mode: Mask
    within_limits: Mask
    inverse: Array
    direct: Array
    det_a: Array
    condition: Array
    force: Array
    acceleration: Array
    q: Array

    def usable_pointwise(self, margin: float) -> Mask:
        """Every pointwise condition of "usable" (connectivity is the grid's business)."""
        with np.errstate(invalid="ignore"):
            clear = np.fmin(self.inverse, self.direct) >= margin
        return self.reachable & self.home_mode & self.within_limits & clear


def home_sign(spec: WorkspaceSpec) -> float:
    """Sign of det A at the home pose: which sign of it is the home assembly mode."""
    home = spec.home
    g = spec.params.geometry
    a_mat, _ = kinematics.jacobian_factors(
        kinematics.actuated_angles(home, g, spec.branch), home, g
    )
    return float(np.sign(np.linalg.det(a_mat)))


def _inverses(jac: Array) -> Array:
    """The inverse of each Jacobian (..., 3, 3); NaN where one is exactly singular (a point
    on a singularity, or a degenerate robot such as phi = 0, 0, 0), which would otherwise make
    the whole batch raise LinAlgError."""
    try:
        return np.asarray(np.linalg.inv(jac), dtype=float)
    except np.linalg.LinAlgError:
        out = np.full(jac.shape, np.nan)
        for i in np.ndindex(jac.shape[:-2]):
            with contextlib.suppress(np.linalg.LinAlgError):
                out[i] = np.linalg.inv(jac[i])
        return out


def capability(q: ArrayLike, p: ArrayLike, spec: WorkspaceSpec) -> tuple[Array, Array]:
    """Force (N) and acceleration (m/s^2) capability at (q, p).

    Inscribed-ball radii of the polytopes {F : |J^-T F + G|_i <= tau_max} and
    {a : |M J a + G|_i <= tau_max} (module docstring); G and M of Eq. 26 with the payload on the
    platform, evaluated at the given p: dynamics.gravity and mass_matrix would find p by
    forward kinematics, whose "below" solution is the other assembly mode where the plane of
    the sphere centres is steep.
    """
    q, p = np.asarray(q, float), np.asarray(p, float)
    params = spec.loaded
    jac = kinematics.jacobian(q, p, params.geometry)
    j_inv = _inverses(jac)
    grav = dynamics._gravity(q, j_inv, params)
    mass = dynamics._mass(j_inv, params)
    headroom = np.clip(spec.torque_limit - np.abs(grav), 0.0, None)
    force = np.min(headroom / np.linalg.norm(np.swapaxes(j_inv, -1, -2), axis=-1), axis=-1)
    accel = np.min(headroom / np.linalg.norm(mass @ jac, axis=-1), axis=-1)
    return force, accel


def evaluate(p: ArrayLike, spec: WorkspaceSpec) -> Maps:
    """All pointwise measures at platform positions p (m), shape (..., 3); vectorised."""
    p = np.asarray(p, dtype=float)
    shape = p.shape[:-1]
    g = spec.params.geometry
    reach = reachable(p, g)
    nan = np.full(shape, np.nan)
    out = {k: nan.copy() for k in ("inverse", "direct", "det_a", "condition", "force", "accel")}
    q_all = np.full((*shape, 3), np.nan)
    home_mode = np.zeros(shape, bool)
    limits = np.zeros(shape, bool)
    pts = p[reach]
    if pts.size:
        q = kinematics.actuated_angles(pts, g, spec.branch)
        a_mat, b_diag = kinematics.jacobian_factors(q, pts, g)
        s = kinematics.singularity(q, pts, g)
        det = np.linalg.det(a_mat)
        sv = np.linalg.svd(a_mat / b_diag[..., None], compute_uv=False)
        with np.errstate(divide="ignore"):
            condition = sv[..., 0] / sv[..., -1]
        mode = np.sign(det) == home_sign(spec)
        force, accel = np.full(len(pts), np.nan), np.full(len(pts), np.nan)
        if mode.any():
            force[mode], accel[mode] = capability(q[mode], pts[mode], spec)
        lim = spec.joint_limits
        ok = np.ones(len(pts), bool) if lim is None else np.all((q >= lim[0]) & (q <= lim[1]), -1)
        for key, value in (
            ("inverse", s.inverse),
            ("direct", s.direct),
            ("det_a", det),
            ("condition", condition),
            ("force", force),
            ("accel", accel),
        ):
            out[key][reach] = value
        q_all[reach] = q
        home_mode[reach] = mode
        limits[reach] = ok
    return Maps(
        reachable=reach,
        home_mode=home_mode,
        within_limits=limits,
        inverse=out["inverse"],
        direct=out["direct"],
        det_a=out["det_a"],
        condition=out["condition"],
        force=out["force"],
        acceleration=out["accel"],
        q=q_all,
    )


def evaluate_grid(
    grid: Grid, spec: WorkspaceSpec, progress: Callable[[Any], Any] | None = None
) -> Maps:
    """evaluate() over a grid, one x-slab at a time (wrapped in `progress`, e.g. tqdm)."""
    pts = grid.points()
    slabs = range(grid.shape[0])
    parts = [evaluate(pts[i], spec) for i in (progress(slabs) if progress else slabs)]
    return Maps(**{k: np.stack([getattr(m, k) for m in parts]) for k in Maps.__dataclass_fields__})
