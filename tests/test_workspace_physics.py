"""Physics-consistency tests of the workspace analysis: the MuJoCo plant against the analytic maps.

- Near a direct singularity (det A -> 0) the plant's own free-motion map must degenerate: the
  passive block of its loop-closure Jacobian loses rank and its effective inertia blows up, at
  the place the analytic locus says.
- The analytic force capability must be what the plant holds still against a static platform
  force at the torque limit.
- The boundary of the reachable set must agree with IK failure on both sides.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.optimize import minimize

from delta_sim.model import dynamics, kinematics
from delta_sim.plant.mjcf import HOME_POSITION
from delta_sim.plant.plant import Plant, PlantSpec
from delta_sim.workspace.grid import grid_for
from delta_sim.workspace.loci import singularity_loci
from delta_sim.workspace.measures import evaluate, evaluate_grid
from delta_sim.workspace.spec import WorkspaceSpec, symmetric

SPECS = {"paper": WorkspaceSpec(), "symmetric": symmetric(WorkspaceSpec())}


def _loci(spec: WorkspaceSpec, shape=(30, 30, 16)):
    grid = grid_for(spec.params.geometry, shape)
    maps = evaluate_grid(grid, spec)
    return grid, maps, singularity_loci(grid, maps, spec)


def _passive_block(plant: Plant) -> np.ndarray:
    """Columns of the plant's 18 loop-closure rows for its 18 non-actuated dofs."""
    m = plant.model
    actuated = [m.joint(f"q1{n}").dofadr[0] for n in (1, 2, 3)]
    passive = np.setdiff1d(np.arange(m.nv), actuated)
    return plant.constraint_jacobian()[:, passive]


@pytest.mark.parametrize("name", sorted(SPECS))
def test_plant_free_motion_map_degenerates_at_the_direct_locus(name: str) -> None:
    spec = SPECS[name]
    _, _, loci = _loci(spec)
    home = np.asarray(HOME_POSITION)
    # The nearest locus point where the platform centre crosses the plane of the sphere centres
    # S_i = B_i - h x_i (not one where two S_i coincide on the z axis).
    g = spec.params.geometry
    q = kinematics.actuated_angles(loci.direct, g)
    s_points = kinematics.elbow_points(q, g) - g.h * kinematics.limb_rotations(g)[:, :, 0]
    normal = np.cross(s_points[:, 1] - s_points[:, 0], s_points[:, 2] - s_points[:, 0])
    candidates = loci.direct[np.linalg.norm(normal, axis=1) > 1e-4]
    star = candidates[np.argmin(np.linalg.norm(candidates - home, axis=1))]
    plant = Plant(PlantSpec(params=spec.params))
    s_values = np.array([0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.999, 0.9997])
    measure, stretch, inertia, model_inertia = [], [], [], []
    for s in s_values:
        p = home + s * (star - home)
        maps = evaluate(p, spec)
        assert maps.home_mode, "the path from home to the locus stays in the home mode"
        plant.reset(p)
        assert plant.loop_closure_error() < 1e-12
        measure.append(float(maps.direct))
        # The plant's own platform velocity per unit actuated rate (its J^-1, from the loop
        # closures): its largest gain grows without bound at a direct singularity.
        plant_map = plant.platform_velocity_map()
        stretch.append(np.linalg.svd(plant_map, compute_uv=False)[0])
        np.testing.assert_allclose(
            plant_map, np.linalg.inv(kinematics.jacobian(maps.q, p, g)), atol=1e-6 * stretch[-1]
        )
        inertia.append(np.linalg.eigvalsh(plant.effective_dynamics().M)[-1])
        model_inertia.append(np.linalg.eigvalsh(dynamics.mass_matrix(maps.q, spec.params))[-1])
    measure, stretch, inertia = np.array(measure), np.array(stretch), np.array(inertia)
    assert np.all(np.diff(measure) < 0) and measure[-1] < measure[0] / 50, "approaches det A = 0"
    # The gain grows without bound, like 1 / measure as the locus is reached (over the last two
    # points the measure falls 3-fold; a plant that did not degenerate would stay bounded).
    assert stretch[-1] > 20 * stretch[0]
    scaled = stretch * measure
    assert scaled[-2:].max() < 1.2 * scaled[-2:].min()
    # At the analytic locus point itself the plant's loop closures lose rank in the passive
    # joints: the platform can move with the actuators locked.
    plant.reset(star)
    singular_values = np.linalg.svd(_passive_block(plant), compute_uv=False)
    assert singular_values[-1] < 1e-7 * singular_values[0]
    # The effective inertia through the plant's free motions blows up like 1 / measure^2,
    # and equals the model's J^-T M_p J^-1 + I_a all the way.
    assert inertia[-1] > 300 * inertia[0]
    scaled = inertia * measure**2
    assert scaled[-2:].max() < 1.3 * scaled[-2:].min()
    np.testing.assert_allclose(inertia, model_inertia, rtol=2e-3)


def _holding_torque(plant: Plant, force: np.ndarray) -> np.ndarray:
    """Actuator torque that holds the plant still at rest against an external platform force
    (N, world frame, at the platform's centre of mass): tau = S^T (bias - J^T F)."""
    m, d = plant.model, plant.data
    body = m.body("platform").id
    mujoco.mj_forward(m, d)
    applied = np.zeros(m.nv)
    mujoco.mj_applyFT(m, d, force, np.zeros(3), d.xipos[body].copy(), body, applied)
    return plant.free_motion_basis().T @ (d.qfrc_bias - applied)


@pytest.mark.parametrize("p", [(0.0, 0.0, -0.29), (0.05, 0.08, -0.25), (-0.1, -0.05, -0.32)])
def test_force_capability_is_what_the_plant_holds_at_the_torque_limit(p) -> None:
    torque_limit, payload = 2.0, 0.2
    spec = WorkspaceSpec(torque_limit=torque_limit, payload=payload)
    plant = Plant(PlantSpec(torque_limit=torque_limit, payload=payload))
    p = np.asarray(p, float)
    maps = evaluate(p, spec)
    capability = float(maps.force)
    assert capability > 0.1
    plant.reset(p)
    # The plant's holding torque is affine in the force: tau = still + W F, W from three probes.
    still = _holding_torque(plant, np.zeros(3))
    w = np.column_stack([_holding_torque(plant, -e) - still for e in np.eye(3)])
    rng = np.random.default_rng(7)
    probe = rng.normal(size=3)
    np.testing.assert_allclose(_holding_torque(plant, -probe), still + w @ probe, atol=1e-9)
    np.testing.assert_allclose(
        still, dynamics.gravity(maps.q, spec.loaded), rtol=1e-6, err_msg="plant gravity"
    )

    def largest(d: np.ndarray) -> float:
        """The plant's largest force (N) along d before a joint reaches the torque limit."""
        d = d / np.linalg.norm(d)
        per_unit = w @ d
        with np.errstate(divide="ignore"):
            room = np.where(per_unit > 0, torque_limit - still, -torque_limit - still) / per_unit
        return float(room.min())

    # Its minimum over directions, found numerically (many samples, then Nelder-Mead), is the
    # analytic capability (the inscribed-ball radius).
    dirs = rng.normal(size=(2000, 3))
    values = np.array([largest(d) for d in dirs])
    assert values.min() >= capability * (1 - 1e-9)
    best = minimize(
        lambda d: largest(d),
        dirs[np.argmin(values)],
        method="Nelder-Mead",
        options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000},
    )
    assert best.fun == pytest.approx(capability, rel=1e-6)
    weakest = best.x / np.linalg.norm(best.x)
    # In the weakest direction the plant holds still at the capability and not beyond it.
    for scale, moves in ((1.0, False), (1.05, True)):
        plant.reset(p)
        external = -scale * capability * weakest
        tau = _holding_torque(plant, external)
        plant.set_disturbance(platform_force=external)
        for _ in range(200):
            plant.step(tau)
        moved = np.linalg.norm(plant.platform_position - p)
        assert (moved > 1e-4) if moves else (moved < 1e-6), (scale, moved)


@pytest.mark.parametrize("p", [(0.0, 0.0, -0.29), (0.05, 0.08, -0.25)])
def test_acceleration_capability_is_what_the_plant_accelerates_at_the_torque_limit(p) -> None:
    torque_limit = 2.0
    spec = WorkspaceSpec(torque_limit=torque_limit)
    plant = Plant(PlantSpec(torque_limit=torque_limit))
    p = np.asarray(p, float)
    maps = evaluate(p, spec)
    accel = float(maps.acceleration)
    jac = kinematics.jacobian(maps.q, p, spec.params.geometry)
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(4000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    # From rest the model's torque is affine in the acceleration (Eq. 27 with qdot = 0).
    still = dynamics.inverse_dynamics(maps.q, np.zeros(3), np.zeros(3), spec.params)
    per_unit = dynamics.inverse_dynamics(maps.q, np.zeros(3), dirs @ jac.T, spec.params) - still
    with np.errstate(divide="ignore"):
        room = np.where(per_unit > 0, torque_limit - still, -torque_limit - still) / per_unit
    largest = room.min(axis=1)
    assert largest.min() == pytest.approx(accel, rel=5e-3)
    assert largest.min() >= accel * (1 - 1e-9)
    # The plant, driven from rest by the torque for the weakest sampled direction's largest
    # acceleration, accelerates so.
    k = int(np.argmin(largest))
    target = largest[k] * dirs[k]
    tau = still + largest[k] * per_unit[k]
    assert np.abs(tau).max() == pytest.approx(torque_limit, rel=1e-9)
    plant.reset(p)
    plant.data.ctrl[:] = tau
    mujoco.mj_forward(plant.model, plant.data)
    adr = plant.model.joint("platform").dofadr[0]
    np.testing.assert_allclose(plant.data.qacc[adr : adr + 3], target, atol=0.01 * accel)


def _ik_solves(p: np.ndarray, geometry) -> bool:
    try:
        kinematics.actuated_angles(p, geometry)
    except kinematics.UnreachableError:
        return False
    return bool(p[2] < 0)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_reachable_boundary_agrees_with_ik_failure_on_both_sides(name: str) -> None:
    spec = SPECS[name]
    g = spec.params.geometry
    grid, maps, loci = _loci(spec, (24, 24, 12))
    pts = grid.points()
    rng = np.random.default_rng(1)
    crossings = []
    for axis in range(3):
        first = np.take(maps.reachable, np.arange(grid.shape[axis] - 1), axis=axis)
        second = np.take(maps.reachable, np.arange(1, grid.shape[axis]), axis=axis)
        a = np.take(pts, np.arange(grid.shape[axis] - 1), axis=axis)[first != second]
        b = np.take(pts, np.arange(1, grid.shape[axis]), axis=axis)[first != second]
        crossings += list(zip(a, b, strict=True))
    chosen = rng.choice(len(crossings), size=60, replace=False)
    for k in chosen:
        a, b = crossings[k]
        inside, outside = (a, b) if _ik_solves(a, g) else (b, a)
        assert _ik_solves(inside, g) and not _ik_solves(outside, g)
        # Bisection with the IK's own exception as the only oracle.
        for _ in range(40):
            mid = 0.5 * (inside + outside)
            inside, outside = (mid, outside) if _ik_solves(mid, g) else (inside, mid)
        if abs(inside[2]) < 1e-6:
            continue  # the z = 0 cut of "below the base plane"
        step = 1e-7 * (outside - inside) / np.linalg.norm(outside - inside)
        boundary = 0.5 * (inside + outside)
        assert _ik_solves(boundary - step, g), "just inside solves"
        assert not _ik_solves(boundary + step, g), "just outside raises UnreachableError"
        assert evaluate(boundary - step, spec).reachable
        assert not evaluate(boundary + step, spec).reachable
        # The module's inverse locus passes there, and it is an inverse singularity.
        assert np.min(np.linalg.norm(loci.inverse - boundary, axis=1)) < 1e-8
        q = kinematics.actuated_angles(boundary - step, g)
        assert kinematics.singularity(q, boundary - step, g).inverse < 2e-3
