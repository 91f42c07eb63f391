"""The MJCF: committed files equal the generator, compile cleanly, and follow Menagerie's layout."""

from __future__ import annotations

import re

import mujoco
import numpy as np
import pytest

from delta_sim.model.params import Geometry, RobotParams
from delta_sim.plant import mjcf

FIDELITIES = ["ideal", "realistic"]


def test_committed_model_files_equal_the_generator(tmp_path) -> None:
    written = mjcf.write_model_files(tmp_path)
    for path in written:
        committed = mjcf.MODEL_DIR / path.name
        assert committed.read_text() == path.read_text(), (
            f"{committed} is stale: run python -c 'from delta_sim import mjcf; "
            "mjcf.write_model_files()'"
        )


@pytest.mark.parametrize("scene", ["scene.xml", "scene_realistic.xml"])
def test_scene_compiles_with_floor_light_camera_and_home(scene) -> None:
    model = mujoco.MjModel.from_xml_path(str(mjcf.MODEL_DIR / scene))
    assert model.geom("floor").id >= 0 and model.nlight >= 1
    assert model.camera("workspace").id >= 0
    assert model.key("home").id == 0
    assert (model.nv, model.neq, model.nu) == (21, 6, 3)


def test_two_space_indentation() -> None:
    for path in mjcf.MODEL_DIR.glob("*.xml"):
        for line in path.read_text().splitlines():
            indent = len(line) - len(line.lstrip(" "))
            assert indent % 2 == 0 and "\t" not in line, f"{path.name}: {line!r}"


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_home_keyframe_is_assembled(fidelity) -> None:
    model = mujoco.MjModel.from_xml_path(str(mjcf.MODEL_DIR / f"delta_3rrpar_{fidelity}.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    gaps = [
        np.linalg.norm(data.site_xpos[model.eq_obj1id[k]] - data.site_xpos[model.eq_obj2id[k]])
        for k in range(model.neq)
    ]
    assert max(gaps) < 1e-12
    np.testing.assert_allclose(data.site("platform_center").xpos, mjcf.HOME_POSITION, atol=1e-15)


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_mass_distribution_matches_the_fidelity(fidelity) -> None:
    spec = mjcf.PlantSpec(fidelity=fidelity)
    model = mujoco.MjModel.from_xml_string(mjcf.robot_xml(spec))
    m, g = spec.params.masses, spec.params.geometry
    rod = model.body("rod_1a")
    assert rod.mass[0] == pytest.approx(m.m_b)
    across = m.m_b * g.b**2 / (4 if fidelity == "ideal" else 12)
    assert rod.inertia[0] == pytest.approx(across)
    link = model.body("upper_2")
    # About the joint axis, a uniform upper link has m_a a^2 / 3.
    assert link.inertia[1] + m.m_a * (g.a / 2) ** 2 == pytest.approx(m.m_a * g.a**2 / 3)
    moving = model.body_dofnum > 0
    assert np.sum(model.body_mass[moving]) == pytest.approx(m.m_p + 3 * m.m_a + 6 * m.m_b)


def test_geometry_change_reaches_the_model() -> None:
    spec = mjcf.PlantSpec(params=RobotParams(geometry=Geometry(r=0.2)))
    model = mujoco.MjModel.from_xml_string(mjcf.robot_xml(spec))
    np.testing.assert_allclose(model.body("upper_1").pos, [0.2, 0.0, 0.0], atol=1e-15)


def test_no_contacts_inside_the_mechanism() -> None:
    xml = mjcf.robot_xml(mjcf.PlantSpec())
    model = mujoco.MjModel.from_xml_string(xml)
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)
    assert re.search(r"<weld", xml) is None


def test_bad_spec_is_named() -> None:
    with pytest.raises(ValueError, match="fidelity"):
        mjcf.PlantSpec(fidelity="perfect")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="realistic"):
        mjcf.PlantSpec(damping=0.1)
    with pytest.raises(ValueError, match="payload"):
        mjcf.PlantSpec(payload=-1.0)


def test_any_platform_mass_passes_the_inertia_triangle_check() -> None:
    """The thin-disk platform (I, I, 2 I) sits on MuJoCo's A + B >= C edge; at this mass the
    12-digit text rounds C above A + B, which MuJoCo refused (a Monte Carlo study found it)."""
    from dataclasses import replace

    from delta_sim.plant.plant import PlantSpec

    masses = replace(RobotParams().masses, m_p=0.5547846749285816)
    spec = PlantSpec(params=RobotParams(geometry=Geometry(), masses=masses))
    model = mujoco.MjModel.from_xml_string(mjcf.robot_xml(spec))
    inertia = model.body("platform").inertia
    assert inertia[0] + inertia[1] >= inertia[2]
    assert inertia[2] == pytest.approx(2 * 0.5547846749285816 * 0.12**2 / 4, rel=1e-15)


def test_the_home_keyframe_text_does_not_depend_on_the_last_ulp() -> None:
    """The committed files are compared as text, so a CPU whose maths library rounds the last
    bit of a sine differently (numpy picks its code path by CPU) must write the same text:
    every keyframe value, moved one ulp either way, prints the same."""
    values = mjcf.assembly_qpos(mjcf.PlantSpec().params, mjcf.HOME_POSITION)
    for v in values:
        text = mjcf._f_stable(v)
        assert mjcf._f_stable(np.nextafter(v, np.inf)) == text
        assert mjcf._f_stable(np.nextafter(v, -np.inf)) == text
    written = mjcf.robot_xml(mjcf.PlantSpec())
    assert f'<key name="home" qpos="{mjcf._f_stable(*values)}"/>' in written


@pytest.mark.parametrize("name", ["scene.xml", "scene_realistic.xml"])
def test_the_default_configuration_is_the_assembled_home_pose(name) -> None:
    """What MuJoCo's viewer, `simulate` and mj_resetData start from (qpos0) is the home
    keyframe, assembled; let go without torque from there the mechanism falls with its loops
    closed and no MuJoCo warning (from the old unassembled qpos0 the loops were 0.256 m open and
    the ideal model warned of a huge QVEL at t = 0.76 s)."""
    model = mujoco.MjModel.from_xml_path(str(mjcf.MODEL_DIR / name))
    data = mujoco.MjData(model)
    np.testing.assert_array_equal(model.qpos0, model.key("home").qpos)
    spec = mjcf.PlantSpec()
    np.testing.assert_allclose(
        model.qpos0, mjcf.assembly_qpos(spec.params, mjcf.HOME_POSITION), atol=1e-12
    )
    mujoco.mj_resetData(model, data)
    mujoco.mj_forward(model, data)
    assert _worst_gap(model, data) < 1e-12
    for _ in range(1000):  # 1 s at 1 ms
        mujoco.mj_step(model, data)
        assert _worst_gap(model, data) < 1e-3
    assert not data.warning.number.any()
    assert np.isfinite(data.qvel).all()


def _worst_gap(model: mujoco.MjModel, data: mujoco.MjData) -> float:
    return max(
        float(
            np.linalg.norm(data.site_xpos[model.eq_obj1id[k]] - data.site_xpos[model.eq_obj2id[k]])
        )
        for k in range(model.neq)
    )


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_a_joint_reads_the_same_angle_with_frames_built_at_home(fidelity) -> None:
    """Frames built at the home pose with ref = home angle: at any assembled pose (from the
    analytic IK, not from the model), the loops close and the platform is where IK put it."""
    spec = mjcf.PlantSpec(fidelity=fidelity)
    model = mujoco.MjModel.from_xml_string(mjcf.robot_xml(spec))
    data = mujoco.MjData(model)
    for p in [(0.05, -0.03, -0.25), (-0.08, 0.06, -0.33), (0.0, 0.1, -0.2)]:
        data.qpos[:] = mjcf.assembly_qpos(spec.params, p)
        mujoco.mj_forward(model, data)
        assert _worst_gap(model, data) < 1e-11
        np.testing.assert_allclose(data.site("platform_center").xpos, p, atol=1e-15)


def test_assembly_qpos_is_the_ik_at_every_call_whatever_a_caller_did_with_the_last() -> None:
    # assembly_qpos keeps its results by point (a study's plants share one): each call must
    # still give the IK's angles and the point, in an array of its own.
    from delta_sim.model import kinematics

    params = mjcf.PlantSpec().params
    p = np.array([0.03, -0.02, -0.28])
    first = mjcf.assembly_qpos(params, p)
    first[:] = 0.0
    for branch in ("out", "in"):
        again = mjcf.assembly_qpos(params, p, branch)
        np.testing.assert_array_equal(
            again[[0, 5, 10]], kinematics.actuated_angles(p, params.geometry, branch)
        )
        np.testing.assert_array_equal(again[15:18], p)
    # -0.0 and 0.0 are kept apart: both calls equal an IK of their own point.
    for x in (-0.0, 0.0):
        point = np.array([x, 0.0, -0.28])
        np.testing.assert_array_equal(
            mjcf.assembly_qpos(params, point)[[0, 5, 10]],
            kinematics.actuated_angles(point, params.geometry, "out"),
        )
