"""The plant's true dynamic parameters, read from its MuJoCo model, in the regressor's terms.

Per limb i, from the compiled MJCF (delta_sim.plant.mjcf):

* ZZ_i: the upper link's inertia about its hinge (body inertia rotated into the body frame plus
  m (|c|^2 - (u.c)^2), u the hinge axis, c the centre of mass), plus the joint's armature and
  the motor's rotor inertia times gear^2 (actuator_armature).
* MX_i: the link's mass times its centre's coordinate along the link (body x).
* MB_i, MC_i: each rod's mass split between its ends so that mass and first moment are kept,
  m (1 - c/b) at B_i and m c/b at C_i (c: its centre's distance from B_i).
* MP: the platform's mass with the payload; FV_i: joint damping plus actuator damping times
  gear^2; FC_i: the joint's friction loss (MuJoCo's soft-constraint Coulomb friction); OFF_i: 0.

What the lumped masses cannot represent is each rod's rotational inertia about its centre beyond
that of the two end masses, m c (b - c) across the rod: rod_inertia_deficit gives it per rod;
structure_error the torque it makes along a motion, from the plant's own effective dynamics.
"""

from __future__ import annotations

import mujoco
import numpy as np

from delta_sim._types import Array
from delta_sim.model import regressor
from delta_sim.plant.plant import Plant, PlantSpec

__all__ = ["mass_matrix_mismatch", "rod_inertia_deficit", "true_parameters"]


def _body_inertia_about(model: mujoco.MjModel, body: int, axis: Array) -> float:
    """Inertia (kg m^2) of body about the axis (unit, body frame) through the body origin."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.body_iquat[body])
    r = rot.reshape(3, 3)
    inertia = r @ np.diag(model.body_inertia[body]) @ r.T
    c = model.body_ipos[body]
    m = float(model.body_mass[body])
    return float(axis @ inertia @ axis + m * (c @ c - (axis @ c) ** 2))


def true_parameters(spec: PlantSpec) -> Array:
    """The standard parameters (22, regressor.PARAMETER_NAMES) of the plant built from spec."""
    plant = Plant(spec)
    model = plant.model
    b = spec.params.geometry.b
    pi = np.zeros(regressor.N_PARAMETERS)
    for n in (1, 2, 3):
        joint = model.joint(f"q1{n}")
        body = int(joint.bodyid[0])
        dof = int(joint.dofadr[0])
        axis = np.asarray(model.jnt_axis[joint.id], dtype=float)
        actuator = model.actuator(f"tau_{n}")
        gear = float(actuator.gear[0])
        zz = _body_inertia_about(model, body, axis)
        zz += float(model.dof_armature[dof]) + float(model.actuator_armature[actuator.id]) * gear**2
        pi[regressor.parameter_index(f"ZZ{n}")] = zz
        pi[regressor.parameter_index(f"MX{n}")] = float(
            model.body_mass[body] * model.body_ipos[body][0]
        )
        mb = mc = 0.0
        for side in "ab":
            rod = model.body(f"rod_{n}{side}").id
            m = float(model.body_mass[rod])
            c = float(np.linalg.norm(model.body_ipos[rod]))
            mb += m * (1.0 - c / b)
            mc += m * c / b
        pi[regressor.parameter_index(f"MB{n}")] = mb
        pi[regressor.parameter_index(f"MC{n}")] = mc
        damping = (
            float(model.dof_damping[dof]) + float(model.actuator_damping[actuator.id]) * gear**2
        )
        pi[regressor.parameter_index(f"FV{n}")] = damping
        pi[regressor.parameter_index(f"FC{n}")] = float(model.dof_frictionloss[dof])
    pi[regressor.parameter_index("MP")] = float(model.body_mass[model.body("platform").id])
    return pi


def rod_inertia_deficit(spec: PlantSpec) -> float:
    """Per rod: its inertia across the rod about its centre (kg m^2) minus that of the two end
    masses the model lumps it into, m c (b - c). 0 for the ideal plant's rods; -m b^2 / 6 for a
    uniform rod (the realistic plant): the part of the plant no lumped parameter represents."""
    plant = Plant(spec)
    model = plant.model
    b = spec.params.geometry.b
    rod = model.body("rod_1a").id
    m = float(model.body_mass[rod])
    c = float(np.linalg.norm(model.body_ipos[rod]))
    across = float(np.max(model.body_inertia[rod]))
    return across - m * c * (b - c)


def mass_matrix_mismatch(spec: PlantSpec, n: int = 20, seed: int = 0) -> tuple[float, float]:
    """How far the lumped model with the plant's true parameters is from the plant itself, in
    inertia: |M_eff - M_lumped|_F / |M_lumped|_F at n random rest poses within 5 cm of the home
    point, (mean, max). M_eff is the plant's joint-space inertia through its free motions
    (Plant.effective_dynamics); gravity agrees to rounding, so this is the structure error."""
    plant = Plant(spec)
    pi = true_parameters(spec)
    geometry = spec.params.geometry
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        plant.reset(np.array([0.0, 0.0, -0.29]) + rng.uniform(-0.05, 0.05, 3))
        q = plant.q
        lumped = np.stack(
            [
                regressor.regressor(q, np.zeros(3), np.eye(3)[j], geometry, 0.0) @ pi
                for j in range(3)
            ],
            axis=1,
        )
        out.append(
            float(np.linalg.norm(plant.effective_dynamics().M - lumped) / np.linalg.norm(lumped))
        )
    return float(np.mean(out)), float(np.max(out))
