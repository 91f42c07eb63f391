"""The MuJoCo plant: the "real" robot the controllers drive.

Built from a PlantSpec (robot parameters, fidelity and extras) through delta_sim.plant.mjcf. The
plant exposes what a real robot would (actuated joint angles and rates, torque commands within the
actuators' range) plus what a testbed needs to prove itself: the platform pose, the loop-closure
error, disturbance inputs, and the mechanism's joint-space inertia and gravity taken through its own
free motions.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np
from numpy.typing import ArrayLike

from delta_sim._types import Array, IndexArray
from delta_sim.model import kinematics
from delta_sim.model.kinematics import Branch
from delta_sim.plant.mjcf import HOME_POSITION, PlantSpec, assembly_qpos, robot_xml

__all__ = ["EffectiveDynamics", "Plant", "PlantSpec"]


@dataclass(frozen=True)
class EffectiveDynamics:
    """Joint-space inertia (kg m^2) and gravity torque (N.m) of the plant through its free motions.

    With Jc the 18 loop-closure rows, a the 3 actuated dofs and p the 18 others, the free motions
    are qvel = S qdot_a with S = [I; -Jc_p^-1 Jc_a]; then M_eff = S^T M S and G_eff = S^T bias
    at zero velocity.
    """

    M: Array
    G: Array


def _acc_readout(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[IndexArray, Array] | None:
    """(sensordata columns, divisors) that give the actuated joints' accelerations, or None.

    Sensor q1n_acc is the angular acceleration (world frame) of the upper link, which turns
    about its hinge on the fixed base only: it is the hinge's world axis times q1n's qacc, as
    MuJoCo computes it (cdof times qacc; the base does not move, so there is no
    velocity-product term). Its largest component divided by that component of the axis is
    qacc: exactly where the component is +-1, else to within one rounding (measured: bit for
    bit on 4e7 random values for the shipped geometry's 1 - 2^-52). With RK4, mj_step
    computes sensors in its first forward only (the later stages skip them), so after a step
    they hold qddot at the step's start under the torque applied through it, which qacc (the
    last stage's) does not. None where the structure differs (no sensor, a moving parent)."""
    cols, divisors = [], []
    for n in (1, 2, 3):
        joint = model.joint(f"q1{n}")
        body = int(joint.bodyid[0])
        hinge = int(joint.type[0]) == int(mujoco.mjtJoint.mjJNT_HINGE)
        if model.body_weldid[model.body_parentid[body]] != 0 or not hinge:
            return None
        try:
            sensor = model.sensor(f"q1{n}_acc")
        except KeyError:
            return None
        axis = data.xaxis[joint.id]
        k = int(np.argmax(np.abs(axis)))
        cols.append(int(sensor.adr[0]) + k)
        divisors.append(float(axis[k]))
    return np.array(cols, dtype=np.intp), np.array(divisors)


def _torque_readout(model: mujoco.MjModel) -> IndexArray | None:
    """sensordata columns of the torque the drives produce at the actuated joints (sensors
    q1n_torque, N.m; computed, as q1n_acc, at the start of a step), or None (ideal drives)."""
    try:
        return np.array([int(model.sensor(f"q1{n}_torque").adr[0]) for n in (1, 2, 3)])
    except KeyError:
        return None


class Plant:
    """A MuJoCo simulation of the 3-RRPaR robot.

    acc_readout: (sensordata columns, divisors) whose quotient is the actuated joints' qddot
    at the start of the last step (see _acc_readout), or None. ctrl_scale: MuJoCo ctrl per
    N.m of joint torque command (Actuation.ctrl_scale). torque_readout: sensordata columns of
    the torque produced at the actuated joints (N.m), None for ideal drives."""

    def __init__(self, spec: PlantSpec | None = None) -> None:
        self.spec = spec or PlantSpec()
        self.model = mujoco.MjModel.from_xml_string(robot_xml(self.spec))
        self.data = mujoco.MjData(self.model)
        m = self.model
        joints = [m.joint(f"q1{n}") for n in (1, 2, 3)]
        self._qadr = np.array([j.qposadr[0] for j in joints])
        self._dadr = np.array([j.dofadr[0] for j in joints])
        self._passive = np.setdiff1d(np.arange(m.nv), self._dadr)
        self._platform_body = m.body("platform").id
        platform_joint = m.joint("platform")
        self._platform_qadr = platform_joint.qposadr[0]
        self._platform_dadr = platform_joint.dofadr[0]
        self._loop_sites = np.array([(m.eq_obj1id[k], m.eq_obj2id[k]) for k in range(m.neq)])
        self._platform_mass = float(m.body_mass[self._platform_body])
        self._platform_inertia = m.body_inertia[self._platform_body].copy()
        self._jacp = np.zeros((2, 3, m.nv))
        self._mass = np.zeros((m.nv, m.nv))
        self.reset(HOME_POSITION)
        self.acc_readout = _acc_readout(m, self.data)
        self.ctrl_scale = self.spec.actuation.ctrl_scale()
        self.torque_readout = _torque_readout(m)

    @cached_property
    def _scratch(self) -> mujoco.MjData:
        """A second MjData for effective_dynamics (built when first needed: 0.55 ms, a seventh
        of a plant's build, which a study pays per run)."""
        return mujoco.MjData(self.model)

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return float(self.data.time)

    @property
    def torque_limit(self) -> float:
        """Actuator range, N.m (symmetric)."""
        return self.spec.torque_limit

    def reset(
        self,
        p: ArrayLike,
        pdot: ArrayLike = (0.0, 0.0, 0.0),
        branch: Branch = "out",
        time: float = 0.0,
    ) -> None:
        """Assemble the mechanism with its platform at p (m) moving at pdot (m/s).

        Positions come from the analytic IK; velocities are the free motion with the actuated
        rates J pdot, so the whole 21-dof state is consistent with the loop closures.
        """
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.set_payload_change(0.0)
        d.qpos[:] = assembly_qpos(self.spec.params, np.asarray(p, dtype=float), branch)
        d.time = time
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        q = d.qpos[self._qadr]
        g = self.spec.params.geometry
        qdot = kinematics.jacobian(q, np.asarray(p, dtype=float), g) @ np.asarray(pdot, float)
        d.qvel[:] = self.free_motion_basis() @ qdot
        mujoco.mj_forward(m, d)

    def step(self, tau: ArrayLike, n_steps: int = 1) -> Array:
        """Apply actuator torques (N.m), clipped to the actuator range, for n_steps physics steps.

        Returns the torques actually applied.
        """
        applied = np.clip(np.asarray(tau, dtype=float), -self.torque_limit, self.torque_limit)
        self.data.ctrl[:] = applied * self.ctrl_scale
        mujoco.mj_step(self.model, self.data, n_steps)
        return applied

    def set_disturbance(
        self,
        joint_torque: ArrayLike = (0.0, 0.0, 0.0),
        platform_force: ArrayLike = (0.0, 0.0, 0.0),
        platform_torque: ArrayLike = (0.0, 0.0, 0.0),
    ) -> None:
        """External torques on the actuated joints (N.m), force (N) and torque (N.m) on the
        platform (world frame, at its centre of mass); they persist until set again."""
        self.data.qfrc_applied[:] = 0.0
        self.data.qfrc_applied[self._dadr] = joint_torque
        self.data.xfrc_applied[self._platform_body, :3] = platform_force
        self.data.xfrc_applied[self._platform_body, 3:] = platform_torque

    @property
    def platform_mass(self) -> float:
        """The platform's mass as built (kg, spec payload included): what a payload change's
        extra_kg is added to."""
        return self._platform_mass

    def set_payload_change(self, extra_kg: float) -> None:
        """Add extra_kg (kg, >= -spec payload) to the platform from now on, inertia scaled
        with it; 0 restores the mass the plant was built with."""
        mass = self._platform_mass + extra_kg
        if not mass > 0:
            raise ValueError(f"platform mass would become {mass} kg")
        body = self._platform_body
        self.model.body_mass[body] = mass
        self.model.body_inertia[body] = self._platform_inertia * mass / self._platform_mass

    @property
    def q(self) -> Array:
        """Actuated joint angles q1i (rad), same convention as delta_sim.model.kinematics."""
        return self.data.qpos[self._qadr].copy()

    @property
    def qdot(self) -> Array:
        """Actuated joint rates (rad/s)."""
        return self.data.qvel[self._dadr].copy()

    @property
    def qddot(self) -> Array:
        """Actuated joint accelerations of the last step (rad/s^2)."""
        return self.data.qacc[self._dadr].copy()

    @property
    def platform_position(self) -> Array:
        """Platform centre P in the base frame (m)."""
        return self.data.qpos[self._platform_qadr : self._platform_qadr + 3].copy()

    @property
    def platform_velocity(self) -> Array:
        """Platform linear velocity (m/s), base frame."""
        return self.data.qvel[self._platform_dadr : self._platform_dadr + 3].copy()

    @property
    def platform_quaternion(self) -> Array:
        """Platform orientation (w, x, y, z); identity for a perfect mechanism."""
        return self.data.qpos[self._platform_qadr + 3 : self._platform_qadr + 7].copy()

    def loop_closure_error(self) -> float:
        """Largest distance between a rod end and its platform site (m)."""
        x = self.data.site_xpos
        gap = np.take(x, self._loop_sites[:, 0], axis=0) - np.take(
            x, self._loop_sites[:, 1], axis=0
        )
        return float(np.sqrt((gap * gap).sum(axis=1).max()))

    def constraint_jacobian(self, data: mujoco.MjData | None = None) -> Array:
        """Rows of the 6 loop closures (18 x nv): d(rod end - platform site)/d qvel."""
        m, d = self.model, data or self.data
        rows = []
        for s1, s2 in self._loop_sites:
            mujoco.mj_jacSite(m, d, self._jacp[0], None, int(s1))
            mujoco.mj_jacSite(m, d, self._jacp[1], None, int(s2))
            rows.append(self._jacp[0] - self._jacp[1])
        return np.vstack(rows)

    def free_motion_basis(self, data: mujoco.MjData | None = None) -> Array:
        """S (nv x 3): the generalised velocity of the mechanism per unit actuated rate."""
        jc = self.constraint_jacobian(data)
        basis = np.zeros((self.model.nv, 3))
        basis[self._dadr] = np.eye(3)
        basis[self._passive] = -np.linalg.solve(jc[:, self._passive], jc[:, self._dadr])
        return basis

    def platform_velocity_map(self) -> Array:
        """The plant's own J^-1 (m/rad): platform velocity per unit actuated rate, 3 x 3."""
        return self.free_motion_basis()[self._platform_dadr : self._platform_dadr + 3]

    def effective_dynamics(self) -> EffectiveDynamics:
        """M_eff and G_eff at the current configuration (velocity ignored), without touching
        the simulation state."""
        m, s = self.model, self._scratch
        s.qpos[:] = self.data.qpos
        s.qvel[:] = 0.0
        mujoco.mj_forward(m, s)
        basis = self.free_motion_basis(s)
        mujoco.mj_fullM(m, s, self._mass)
        return EffectiveDynamics(M=basis.T @ self._mass @ basis, G=basis.T @ s.qfrc_bias)

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name (empty when there were none)."""
        numbers = self.data.warning.number
        return {mujoco.mjtWarning(i).name: int(numbers[i]) for i in np.flatnonzero(numbers)}
