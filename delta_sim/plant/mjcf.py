"""MJCF of the 3-RRPaR robot, generated from the one parameter source (delta_sim.model.params).

Per limb: the actuated hinge at A_i (axis -y_i, so the MuJoCo joint angle IS q1i of Eq. 2), the
upper link, and a real parallelogram of two rods spaced rod_spacing apart along y_i. Each rod
hangs from the upper link on a universal joint (a hinge along y_i, then one perpendicular to it
and the rod) and its far end is tied to the free-floating platform by a site-form <connect>:
21 dofs, 18 constraint rows, 3 dofs left. Nothing is welded to the world: the platform's pure
translation comes out of the parallelograms.

Fidelities:
- ideal: the paper's hypotheses. Each rod carries m_b as two point masses m_b/2 at its ends
  (its inertia about the centre m_b b^2/4 across the rod), which is exactly the lumping of
  Section III-A; upper links are uniform; no friction.
- realistic: uniform rods with their own rotational inertia (m_b b^2/12 across), plus optional
  joint damping, friction loss, motor armature and a platform payload.

The committed files in models/delta_3rrpar/ are the output of write_model_files(); a test
proves they are equal.
"""

from __future__ import annotations

import functools
import math
from dataclasses import field
from pathlib import Path
from typing import Annotated, Literal

import mujoco
import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass as checked_dataclass

from delta_sim._types import PARAMETERS, Array, NonNegativeFloat, PositiveFloat
from delta_sim.model import kinematics
from delta_sim.model.kinematics import Branch
from delta_sim.model.params import Geometry, RobotParams
from delta_sim.plant.actuation import Actuation, actuator_xml, check_timestep, joint_friction

__all__ = [
    "HOME_POSITION",
    "MODEL_DIR",
    "Fidelity",
    "Integrator",
    "PlantOptions",
    "PlantSpec",
    "Timestep",
    "assembly_qpos",
    "robot_xml",
    "scene_xml",
    "write_model_files",
]

Fidelity = Literal["ideal", "realistic"]
Integrator = Literal["RK4", "implicitfast", "implicit", "Euler"]
Timestep = Annotated[float, Field(gt=0, le=0.01, allow_inf_nan=False)]
"""The physics timestep (s): at most 10 ms."""
MODEL_DIR = Path(__file__).resolve().parents[2] / "models" / "delta_3rrpar"
HOME_POSITION = (0.0, 0.0, -0.29)
ROD_RADIUS = 0.004
LINK_RADIUS = 0.008
# Stiff equality constraints (see models/delta_3rrpar/README.md): solref[0] is clamped by MuJoCo
# to at least 2 timesteps; solimp near 1 makes the constraint almost hard.
SOLREF = (0.002, 1.0)
SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)


@checked_dataclass(frozen=True, config=PARAMETERS)
class PlantOptions:
    """The plant's fidelity and extras: what a scenario's ``plant:`` section sets.

    damping (N.m.s/rad), friction_loss (N.m) and armature (kg m^2) act on the actuated joints
    and need the realistic fidelity (the ideal plant is the paper's frictionless hypotheses);
    payload (kg) is a point mass at the platform centre; torque_limit (N.m) is the actuators'
    range. RK4 is the default integrator; implicitfast and Euler cost about a quarter of its
    time per step and, read out half a step back by the loop, track it within 1e-4 rad on
    every shipped scenario (docs/model.md).
    """

    fidelity: Fidelity = "ideal"
    damping: NonNegativeFloat = 0.0
    friction_loss: NonNegativeFloat = 0.0
    armature: NonNegativeFloat = 0.0
    payload: NonNegativeFloat = 0.0
    torque_limit: PositiveFloat = 10.0
    integrator: Integrator = "RK4"

    def __post_init__(self) -> None:
        if self.fidelity == "ideal" and (self.damping or self.friction_loss or self.armature):
            raise ValueError(
                "the ideal fidelity is frictionless by definition; damping, friction_loss and "
                "armature need fidelity 'realistic'"
            )


@checked_dataclass(frozen=True, config=PARAMETERS)
class PlantSpec(PlantOptions):
    """Everything that decides the MJCF: the robot, the fidelity and extras (PlantOptions), the
    physics timestep (s) and the drives (plant.actuation.Actuation: a scenario's
    ``actuation:``; its command delay is the loop's, checked against the control period)."""

    params: RobotParams = field(default_factory=RobotParams)
    timestep: Timestep = 0.001
    actuation: Actuation = field(default_factory=Actuation)

    def __post_init__(self) -> None:
        super().__post_init__()
        check_timestep(self.actuation, self.timestep)


def _f(*values: float) -> str:
    return " ".join(f"{v:.12g}" if abs(v) > 1e-15 else "0" for v in values)


def _f_stable(*values: float) -> str:
    """Computed values (the home keyframe) written so that two correct maths libraries give the
    same text: 12 significant digits, and anything below 1e-12 (rounding noise of an exact zero)
    as 0. numpy's transcendental functions differ in the last ulp between CPUs; 17-digit text
    made the committed files CPU-dependent."""
    return " ".join(f"{v:.12g}" if abs(v) >= 1e-12 else "0" for v in values)


def _disk_inertia(i: float) -> str:
    """diaginertia (i, i, 2 i) of a thin disk: on the edge of MuJoCo's A + B >= C check, so
    where 12 digits round C up past A + B, the exact (round-trip) values are written instead."""
    text = _f(i, i, 2 * i)
    a, b, c = (float(x) for x in text.split())
    return text if a + b >= c else " ".join(repr(float(x)) for x in (i, i, 2 * i))


def _rotations(*turns: tuple[tuple[float, float, float], float]) -> Array:
    """Unit quaternion (w, x, y, z) of rotations (axis, angle in rad) applied one after the
    other, each in the frame the previous ones left (MuJoCo's own quaternion routines)."""
    total = np.array([1.0, 0.0, 0.0, 0.0])
    turn = np.empty(4)
    for axis, angle in turns:
        mujoco.mju_axisAngle2Quat(turn, np.array(axis), angle)
        mujoco.mju_mulQuat(total, total.copy(), turn)
    return total


def _home_angles(spec: PlantSpec) -> list[tuple[float, float, float]]:
    """Per limb (q1i, swing, tilt) of the assembled home pose, rounded as the file writes them
    (the model's frames are built at these angles and each joint's ref is the same number)."""
    qpos = [float(v) for v in _f_stable(*assembly_qpos(spec.params, HOME_POSITION)).split()]
    return [(qpos[5 * i], qpos[5 * i + 1], qpos[5 * i + 2]) for i in range(3)]


def _limb_xml(spec: PlantSpec, i: int) -> list[str]:
    """Limb i, its bodies placed in the assembled home pose with each joint's ref the home angle
    (so qpos0 is the home pose and a joint still reads the same angle as with unrotated frames:
    the frame turned by the ref, then by qpos - ref). The swing axis is the old y axis seen from
    the tilted frame, Rx(-tilt0) y, since MuJoCo applies a body's joints one after the other."""
    g, m = spec.params.geometry, spec.params.masses
    q0, swing0, tilt0 = _home_angles(spec)[i]
    n = i + 1
    phi = g.phi[i]
    a, b, s = g.a, g.b, g.rod_spacing / 2
    link_perp = m.m_a * a**2 / 12
    link_spin = max(m.m_a * LINK_RADIUS**2 / 2, 1e-9)
    if spec.fidelity == "ideal":
        rod_perp, rod_spin = m.m_b * b**2 / 4, 1e-7 * m.m_b * b**2 / 4
    else:
        rod_perp, rod_spin = m.m_b * b**2 / 12, m.m_b * ROD_RADIUS**2 / 2
    upper_quat = _rotations(((0.0, 0.0, 1.0), phi), ((0.0, -1.0, 0.0), q0))
    rod_quat = _rotations(((0.0, 1.0, 0.0), swing0), ((1.0, 0.0, 0.0), tilt0))
    swing_axis = (0.0, math.cos(tilt0), -math.sin(tilt0))
    lines = [
        f'      <body name="upper_{n}" pos="{_f(g.r * math.cos(phi), g.r * math.sin(phi), 0)}" '
        f'quat="{_f(*upper_quat)}">',
        f'        <joint name="q1{n}" class="actuated" ref="{_f(q0)}"/>',
        f'        <inertial pos="{_f(a / 2, 0, 0)}" mass="{_f(m.m_a)}" '
        f'diaginertia="{_f(link_spin, link_perp, link_perp)}"/>',
        f'        <geom name="upper_{n}" class="upper_link" fromto="0 0 0 {_f(a)} 0 0"/>',
        f'        <geom class="elbow" fromto="{_f(a, -s, 0, a, s, 0)}"/>',
    ]
    for side, y in (("a", -s), ("b", s)):
        lines += [
            f'        <body name="rod_{n}{side}" pos="{_f(a, y, 0)}" quat="{_f(*rod_quat)}">',
            f'          <joint name="rod_{n}{side}_swing" class="rod_joint" '
            f'axis="{_f(*swing_axis)}" ref="{_f(swing0)}"/>',
            f'          <joint name="rod_{n}{side}_tilt" class="rod_joint" axis="1 0 0" '
            f'ref="{_f(tilt0)}"/>',
            f'          <inertial pos="{_f(0, 0, -b / 2)}" mass="{_f(m.m_b)}" '
            f'diaginertia="{_f(rod_perp, rod_perp, rod_spin)}"/>',
            f'          <geom name="rod_{n}{side}" class="rod" fromto="0 0 0 0 0 {_f(-b)}"/>',
            f'          <site name="rod_{n}{side}_end" class="joint_site" pos="0 0 {_f(-b)}"/>',
            "        </body>",
        ]
    lines.append("      </body>")
    return lines


def robot_xml(spec: PlantSpec) -> str:
    """The robot MJCF as a string (2-space indentation, Menagerie conventions)."""
    g, m = spec.params.geometry, spec.params.masses
    s = g.rod_spacing / 2
    home = _f_stable(*assembly_qpos(spec.params, HOME_POSITION))
    platform_mass = m.m_p + spec.payload
    plat_inertia = platform_mass * g.h**2 / 4
    friction_loss, damping = joint_friction(spec.actuation)
    friction_loss += spec.friction_loss
    damping += spec.damping
    lines = [
        f'<mujoco model="delta_3rrpar_{spec.fidelity}">',
        '  <compiler angle="radian" autolimits="true"/>',
        "",
        f'  <option timestep="{_f(spec.timestep)}" integrator="{spec.integrator}" '
        f'gravity="0 0 {_f(-m.g)}"/>',
        "",
        "  <default>",
        '    <default class="delta_3rrpar">',
        '      <geom contype="0" conaffinity="0" group="2"/>',
        '      <site group="4" size="0.003"/>',
        f'      <equality solref="{_f(*SOLREF)}" solimp="{_f(*SOLIMP)}"/>',
        '      <default class="actuated">',
        f'        <joint type="hinge" axis="0 -1 0" damping="{_f(damping)}" '
        f'frictionloss="{_f(friction_loss)}" armature="{_f(spec.armature)}"/>',
        "      </default>",
        '      <default class="rod_joint">',
        '        <joint type="hinge"/>',
        "      </default>",
        '      <default class="base">',
        '        <geom type="cylinder" rgba="0.35 0.35 0.4 1"/>',
        "      </default>",
        '      <default class="upper_link">',
        f'        <geom type="capsule" size="{_f(LINK_RADIUS)}" rgba="0.85 0.45 0.1 1"/>',
        "      </default>",
        '      <default class="elbow">',
        f'        <geom type="cylinder" size="{_f(LINK_RADIUS * 0.75)}" rgba="0.5 0.5 0.5 1"/>',
        "      </default>",
        '      <default class="rod">',
        f'        <geom type="capsule" size="{_f(ROD_RADIUS)}" rgba="0.7 0.7 0.75 1"/>',
        "      </default>",
        '      <default class="platform">',
        '        <geom type="cylinder" rgba="0.2 0.45 0.8 1"/>',
        "      </default>",
        '      <default class="joint_site">',
        '        <site type="sphere"/>',
        "      </default>",
        "    </default>",
        "  </default>",
        "",
        "  <worldbody>",
        '    <body name="base" childclass="delta_3rrpar">',
        f'      <geom name="base" class="base" size="{_f(g.r + 0.02, 0.01)}" pos="0 0 0.012"/>',
    ]
    for i in range(3):
        lines += _limb_xml(spec, i)
    lines += [
        "    </body>",
        f'    <body name="platform" childclass="delta_3rrpar" pos="{_f(*HOME_POSITION)}">',
        '      <freejoint name="platform"/>',
        f'      <inertial pos="0 0 0" mass="{_f(platform_mass)}" '
        f'diaginertia="{_disk_inertia(plat_inertia)}"/>',
        f'      <geom name="platform" class="platform" size="{_f(g.h, 0.006)}"/>',
        '      <site name="platform_center" class="joint_site"/>',
    ]
    rot = kinematics.limb_rotations(g)
    for i in range(3):
        for side, y in (("a", -s), ("b", s)):
            pos = g.h * rot[i, :, 0] + y * rot[i, :, 1]
            lines.append(
                f'      <site name="platform_{i + 1}{side}" class="joint_site" pos="{_f(*pos)}"/>'
            )
    lines += [
        "    </body>",
        "  </worldbody>",
        "",
        "  <equality>",
    ]
    for n in (1, 2, 3):
        for side in "ab":
            lines.append(
                f'    <connect name="loop_{n}{side}" class="delta_3rrpar" '
                f'site1="rod_{n}{side}_end" site2="platform_{n}{side}"/>'
            )
    lines += ["  </equality>", "", "  <actuator>"]
    lines += [
        actuator_xml(f"tau_{n}", f"q1{n}", spec.actuation, spec.torque_limit, spec.timestep)
        for n in (1, 2, 3)
    ]
    lines += ["  </actuator>", "", "  <sensor>"]
    lines += [f'    <jointpos name="q1{n}_pos" joint="q1{n}"/>' for n in (1, 2, 3)]
    lines += [f'    <jointvel name="q1{n}_vel" joint="q1{n}"/>' for n in (1, 2, 3)]
    # The upper link turns about its fixed hinge only: its angular acceleration (world frame)
    # is the hinge axis times q1n's acceleration, computed in mj_step's first forward, which
    # RK4's later stages leave alone (they skip sensors). See Plant.qddot_sensor.
    lines += [
        f'    <frameangacc name="q1{n}_acc" objtype="body" objname="upper_{n}"/>' for n in (1, 2, 3)
    ]
    if not spec.actuation.ideal:  # the torque the drives produce at the joints (N.m)
        lines += [f'    <jointactuatorfrc name="q1{n}_torque" joint="q1{n}"/>' for n in (1, 2, 3)]
    lines += [
        '    <framepos name="platform_pos" objtype="site" objname="platform_center"/>',
        '    <framelinvel name="platform_vel" objtype="site" objname="platform_center"/>',
        "  </sensor>",
        "",
        "  <keyframe>",
        f'    <key name="home" qpos="{home}"/>',
        "  </keyframe>",
        "</mujoco>",
        "",
    ]
    return "\n".join(lines)


def scene_xml(robot_file: str) -> str:
    """A scene that includes the robot: floor, light and a camera framing the workspace."""
    return "\n".join(
        [
            '<mujoco model="delta_3rrpar scene">',
            f'  <include file="{robot_file}"/>',
            "",
            '  <statistic center="0 0 -0.2" extent="0.6"/>',
            "",
            "  <visual>",
            '    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>',
            '    <rgba haze="0.15 0.25 0.35 1"/>',
            '    <global azimuth="135" elevation="-20"/>',
            "  </visual>",
            "",
            "  <asset>",
            '    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" '
            'width="512" height="3072"/>',
            '    <texture type="2d" name="groundplane" builtin="checker" mark="edge" '
            'rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" '
            'height="300"/>',
            '    <material name="groundplane" texture="groundplane" texuniform="true" '
            'texrepeat="5 5" reflectance="0.2"/>',
            "  </asset>",
            "",
            "  <worldbody>",
            '    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>',
            '    <geom name="floor" pos="0 0 -0.5" size="0 0 0.05" type="plane" '
            'material="groundplane" contype="0" conaffinity="0"/>',
            '    <camera name="workspace" pos="0.75 -0.75 0.1" xyaxes="1 1 0 -0.2 0.2 1" '
            'fovy="45"/>',
            "  </worldbody>",
            "</mujoco>",
            "",
        ]
    )


def _rod_angles(direction_local: Array) -> tuple[float, float]:
    """Universal-joint angles (swing about y, then tilt about the new x) that turn -z into d."""
    dx, dy, dz = direction_local
    return math.atan2(-dx, -dz), math.asin(max(-1.0, min(1.0, dy)))


def assembly_qpos(
    params: RobotParams, p: tuple[float, float, float] | Array, branch: Branch = "out"
) -> Array:
    """The full qpos (22 numbers) of the assembled mechanism with its platform at p (m).

    Order as in the MJCF: per limb q1i then the (swing, tilt) of rods a and b, then the
    platform's free joint (position p, identity orientation). Both rods of a parallelogram are
    parallel to b_i = C_i - B_i.
    """
    point = np.asarray(p, dtype=float)
    if point.shape != (3,) or not np.isfinite(point).all():
        return _assembly_qpos(params.geometry, point, branch)
    return _cached_assembly(params.geometry, point.tobytes(), branch).copy()


@functools.lru_cache(maxsize=256)
def _cached_assembly(g: Geometry, p: bytes, branch: Branch) -> Array:
    """assembly_qpos by geometry, point (its float64 bytes: -0.0 and 0.0 are different keys,
    as they can be different angles through atan2) and branch: a study builds each of its
    plants (whose masses, friction or payload differ, not their geometry) at the same home pose
    and initial point, and the IK is a third of a plant's build. Callers get a copy."""
    return _assembly_qpos(g, np.frombuffer(p, dtype=np.float64).copy(), branch)


def _assembly_qpos(g: Geometry, p: Array, branch: Branch) -> Array:
    q = kinematics.actuated_angles(p, g, branch)
    rods = kinematics.platform_points(p, g) - kinematics.elbow_points(q, g)
    rot = kinematics.limb_rotations(g)
    qpos: list[float] = []
    for i in range(3):
        c, s = math.cos(q[i]), math.sin(q[i])
        # Upper-link frame: Rz(phi_i) then rotation by q1i about -y (x towards z).
        link = rot[i] @ np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
        swing, tilt = _rod_angles(link.T @ (rods[i] / g.b))
        qpos += [q[i], swing, tilt, swing, tilt]
    qpos += [*p, 1.0, 0.0, 0.0, 0.0]
    return np.array(qpos)


def write_model_files(directory: Path = MODEL_DIR) -> list[Path]:
    """Write both fidelities and their scenes for the paper's robot; returns the paths."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    models: tuple[tuple[Fidelity, str], ...] = (
        ("ideal", "scene.xml"),
        ("realistic", "scene_realistic.xml"),
    )
    for fidelity, scene in models:
        robot_file = f"delta_3rrpar_{fidelity}.xml"
        (directory / robot_file).write_text(robot_xml(PlantSpec(fidelity=fidelity)))
        (directory / scene).write_text(scene_xml(robot_file))
        written += [directory / robot_file, directory / scene]
    return written
