"""Kinematics against the paper's equations written out, the geometry and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from delta_sim.model import kinematics
from delta_sim.model.params import Geometry, RobotParams


def paper_ik_limb(p: np.ndarray, geometry: Geometry, i: int, q2_sign: float) -> tuple[float, ...]:
    """Eqs. 3, 4, 6, 7 of the paper for limb i, scalar by scalar, then q1 from Eq. 2 rows 1, 3."""
    phi = geometry.phi[i]
    cxi = math.cos(phi) * p[0] + math.sin(phi) * p[1] + geometry.h - geometry.r
    cyi = -math.sin(phi) * p[0] + math.cos(phi) * p[1]
    czi = p[2]
    a, b = geometry.a, geometry.b
    q3 = math.acos(cyi / b)
    k = (cxi**2 + cyi**2 + czi**2 - a**2 - b**2) / (2 * a * b * math.sin(q3))
    q2 = q2_sign * math.acos(k)
    # Eq. 2 rows 1 and 3 are linear in (cos q1, sin q1) once q2, q3 are known.
    m = np.array(
        [
            [a + b * math.sin(q3) * math.cos(q2), -b * math.sin(q3) * math.sin(q2)],
            [b * math.sin(q3) * math.sin(q2), a + b * math.sin(q3) * math.cos(q2)],
        ]
    )
    cos_q1, sin_q1 = np.linalg.solve(m, [cxi, czi])
    return math.atan2(sin_q1, cos_q1), q2, q3


def eq2_lhs(q1: float, q2: float, q3: float, geometry: Geometry) -> np.ndarray:
    a, b = geometry.a, geometry.b
    return np.array(
        [
            a * math.cos(q1) + b * math.sin(q3) * math.cos(q1 + q2),
            b * math.cos(q3),
            a * math.sin(q1) + b * math.sin(q3) * math.sin(q1 + q2),
        ]
    )


@pytest.mark.parametrize("branch, sign", [("out", -1.0), ("in", 1.0)])
def test_ik_matches_paper_equations_written_out(workspace, params, branch, sign) -> None:
    g = params.geometry
    for p in workspace[:200]:
        angles = kinematics.inverse_kinematics(p, g, branch)
        for i in range(3):
            expected = paper_ik_limb(p, g, i, sign)
            got = (angles.q1[i], angles.q2[i], angles.q3[i])
            wrapped = np.angle(np.exp(1j * (np.array(got) - expected)))
            np.testing.assert_allclose(wrapped, 0.0, atol=1e-12)
            assert -1.5 * math.pi <= got[0] < 0.5 * math.pi
            c = np.array(
                [
                    math.cos(g.phi[i]) * p[0] + math.sin(g.phi[i]) * p[1] + g.h - g.r,
                    -math.sin(g.phi[i]) * p[0] + math.cos(g.phi[i]) * p[1],
                    p[2],
                ]
            )
            np.testing.assert_allclose(eq2_lhs(*got, g), c, atol=1e-12)


def test_ik_gives_rods_of_length_b(workspace, params) -> None:
    g = params.geometry
    q = kinematics.actuated_angles(workspace, g)
    rods = kinematics.platform_points(workspace, g) - kinematics.elbow_points(q, g)
    np.testing.assert_allclose(np.linalg.norm(rods, axis=-1), g.b, rtol=1e-12)


@pytest.mark.parametrize("branch", ["out", "in"])
def test_fk_inverts_ik(workspace, params, branch) -> None:
    assert len(workspace) >= 1000
    q = kinematics.actuated_angles(workspace, params.geometry, branch)
    p = kinematics.forward_kinematics(q, params.geometry)
    assert np.max(np.abs(p - workspace)) < 1e-12


def test_mixed_branches_per_limb(workspace, params) -> None:
    g = params.geometry
    branch = ("out", "in", "out")
    q = kinematics.actuated_angles(workspace[:50], g, branch)
    np.testing.assert_allclose(q[:, 0], kinematics.actuated_angles(workspace[:50], g, "out")[:, 0])
    np.testing.assert_allclose(q[:, 1], kinematics.actuated_angles(workspace[:50], g, "in")[:, 1])
    # A mixed branch can put the platform on either intersection of the three spheres.
    below = kinematics.forward_kinematics(q, g)
    above = kinematics.forward_kinematics(q, g, assembly="above")
    err = np.minimum(np.abs(below - workspace[:50]).max(-1), np.abs(above - workspace[:50]).max(-1))
    assert np.max(err) < 1e-12


def test_knee_out_elbow_is_outside_the_line_from_a_to_c(workspace, params) -> None:
    g = params.geometry
    rot = kinematics.limb_rotations(g)
    a_pts = kinematics.base_points(g)
    c_pts = kinematics.platform_points(workspace, g)
    for branch, expected in (("out", 1.0), ("in", -1.0)):
        b_pts = kinematics.elbow_points(kinematics.actuated_angles(workspace, g, branch), g)
        # Component of (B - A) x (C - A) along y_i: positive when B is on the outer (x_i) side.
        side = np.einsum("...li,li->...l", np.cross(b_pts - a_pts, c_pts - a_pts), rot[:, :, 1])
        assert np.all(np.sign(side) == expected)


def test_unreachable_point_names_point_and_limb(params) -> None:
    # Only limb 2 fails here: its rod would have to lie along its joint axis (|c_y2| > b).
    with pytest.raises(kinematics.UnreachableError, match=r"p = \[.*\] m, limb 2"):
        kinematics.actuated_angles([-0.22543, 0.10237, -0.19112], params.geometry)
    with pytest.raises(kinematics.UnreachableError, match=r"sample \(1,\)"):
        kinematics.actuated_angles([[0.0, 0.0, -0.3], [0.0, 0.0, -0.6]], params.geometry)


def test_fk_rejects_angles_with_no_assembly(params) -> None:
    with pytest.raises(kinematics.UnreachableError, match="no assembly"):
        kinematics.forward_kinematics([1.5, -1.5, 1.5], params.geometry)


def test_jacobian_matches_central_differences_of_ik(workspace, params) -> None:
    g, step = params.geometry, 1e-6
    for branch in ("out", "in"):
        for p in workspace[:150]:
            q = kinematics.actuated_angles(p, g, branch)
            jac = kinematics.jacobian(q, p, g)
            fd = np.column_stack(
                [
                    (
                        kinematics.actuated_angles(p + step * e, g, branch)
                        - kinematics.actuated_angles(p - step * e, g, branch)
                    )
                    / (2 * step)
                    for e in np.eye(3)
                ]
            )
            assert np.max(np.abs(jac - fd)) <= 1e-7 * np.max(np.abs(jac))


def test_jacobian_dot_matches_central_differences(workspace, params) -> None:
    g, step = params.geometry, 1e-5
    rng = np.random.default_rng(7)
    for branch in ("out", "in"):
        for p in workspace[:150]:
            v = rng.normal(size=3) * 0.5

            def jac_at(s: float, p=p, v=v, branch=branch) -> np.ndarray:
                ps = p + s * v
                return kinematics.jacobian(kinematics.actuated_angles(ps, g, branch), ps, g)

            q = kinematics.actuated_angles(p, g, branch)
            jdot = kinematics.jacobian_dot(q, p, v, g)
            fd = (jac_at(step) - jac_at(-step)) / (2 * step)
            assert np.max(np.abs(jdot - fd)) <= 1e-5 * np.max(np.abs(jdot))


def test_platform_velocity_inverts_jacobian(workspace, params) -> None:
    g = params.geometry
    q = kinematics.actuated_angles(workspace, g)
    pdot = np.random.default_rng(3).normal(size=workspace.shape)
    qdot = np.einsum("nij,nj->ni", kinematics.jacobian(q, workspace, g), pdot)
    np.testing.assert_allclose(
        kinematics.platform_velocity(q, workspace, qdot, g), pdot, atol=1e-12
    )


def last_success(f, hi: float) -> float:
    """Bisection on [0, hi] for the largest s where f(s) does not raise UnreachableError."""
    lo = 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        try:
            f(mid)
            lo = mid
        except kinematics.UnreachableError:
            hi = mid
    return lo


@pytest.mark.parametrize("direction", [(0.0, 0.0, -1.0), (1.0, 0.0, -1.0), (0.0, -1.0, -1.0)])
def test_workspace_boundary_is_an_inverse_singularity(params, direction) -> None:
    """Bisect to the edge of the workspace: there a limb is stretched, B is singular, A is not."""
    g = params.geometry
    p0, d = np.array([0.0, 0.0, -0.3]), np.array(direction) / np.linalg.norm(direction)
    lo = last_success(lambda s: kinematics.actuated_angles(p0 + s * d, g), 1.0)
    p = p0 + lo * d
    s = kinematics.singularity(kinematics.actuated_angles(p, g), p, g)
    assert s.inverse < 1e-6 and s.direct > 0.03
    inside = p0 + 0.5 * lo * d
    s_in = kinematics.singularity(kinematics.actuated_angles(inside, g), inside, g)
    assert s_in.inverse > 0.1


def test_direct_singularity_at_the_edge_of_the_assembly(params) -> None:
    """Raise limb 2, the others locked, until the two assembly modes merge: A is singular there."""
    g = params.geometry
    q0 = kinematics.actuated_angles([0.0, 0.0, -0.3], g)
    step = np.array([0.0, 1.0, 0.0])
    lo = last_success(lambda s: kinematics.forward_kinematics(q0 + s * step, g), 3.0)
    q = q0 + lo * step
    p = kinematics.forward_kinematics(q, g)
    s = kinematics.singularity(q, p, g)
    assert s.direct < 1e-6 and s.inverse > 0.1
    q_half = q0 + 0.5 * lo * step
    assert kinematics.singularity(q_half, kinematics.forward_kinematics(q_half, g), g).direct > 0.1


def test_geometry_change_moves_everything(params) -> None:
    wide = RobotParams(geometry=Geometry(r=0.18))
    p = np.array([0.02, 0.05, -0.3])
    q = kinematics.actuated_angles(p, wide.geometry)
    np.testing.assert_allclose(kinematics.forward_kinematics(q, wide.geometry), p, atol=1e-12)
    assert np.all(q != kinematics.actuated_angles(p, params.geometry))


def test_joint_motion_matches_finite_differences_of_the_ik_along_a_path(params) -> None:
    """q(t) = IK(p(t)) along a smooth platform path: qdot and qddot are its central first and
    second differences (h = 1e-4 s), for both branches and a mixed one."""
    g = params.geometry

    def path(t):
        t = np.asarray(t, float)[..., None]
        w = np.array([2.0, 3.0, 1.5])
        return np.array([0.02, -0.01, -0.3]) + 0.04 * np.sin(w * t + [0.0, 0.5, 1.0])

    def rate(t):
        w = np.array([2.0, 3.0, 1.5])
        return 0.04 * w * np.cos(w * np.asarray(t, float)[..., None] + [0.0, 0.5, 1.0])

    def accel(t):
        w = np.array([2.0, 3.0, 1.5])
        return -0.04 * w**2 * np.sin(w * np.asarray(t, float)[..., None] + [0.0, 0.5, 1.0])

    t, h = np.linspace(0.0, 2.0, 9), 1e-4
    for branch in ("out", "in", ("out", "in", "out")):
        m = kinematics.joint_motion(path(t), rate(t), accel(t), g, branch)
        q = [kinematics.actuated_angles(path(t + s * h), g, branch) for s in (-1, 0, 1)]
        np.testing.assert_allclose(m.q, q[1], rtol=0, atol=1e-15)
        np.testing.assert_allclose(m.qdot, (q[2] - q[0]) / (2 * h), rtol=0, atol=1e-7)
        np.testing.assert_allclose(m.qddot, (q[2] - 2 * q[1] + q[0]) / h**2, rtol=0, atol=2e-4)
        assert np.max(np.abs(m.qddot)) > 0.05 and np.max(np.abs(m.qdot)) > 0.05
    default = kinematics.joint_motion(path(t), rate(t), accel(t), g)  # branch "out"
    np.testing.assert_array_equal(default.q, kinematics.actuated_angles(path(t), g, "out"))


def test_unreachable_samples_name_their_full_index_and_point(params) -> None:
    g = params.geometry
    good, bad = [0.0, 0.0, -0.3], [0.0, 0.0, -0.6]
    with pytest.raises(kinematics.UnreachableError) as info:
        kinematics.actuated_angles([[good, good], [good, bad]], g)
    assert "p = [ 0.   0.  -0.6] m (sample (1, 1)), limb 1" in str(info.value)
    with pytest.raises(kinematics.UnreachableError) as info:
        kinematics.actuated_angles([0.1234567, 0.0, -0.6], g)
    assert "p = [ 0.123457  0.       -0.6     ] m, limb 1" in str(info.value)


def test_fk_gives_both_assemblies_mirrored_in_the_plane_of_the_sphere_centres(params) -> None:
    g = params.geometry
    p = np.array([0.03, -0.02, -0.28])
    q = kinematics.actuated_angles(p, g)
    below = kinematics.forward_kinematics(q, g, "below")
    above = kinematics.forward_kinematics(q, g, "above")
    np.testing.assert_allclose(below, p, atol=1e-12)
    assert above[2] > below[2] + 0.1
    # Both are at rod length b from each sphere centre S_i = B_i - h x_i.
    centres = kinematics.elbow_points(q, g) - g.h * kinematics.limb_rotations(g)[:, :, 0]
    for point in (below, above):
        np.testing.assert_allclose(np.linalg.norm(centres - point, axis=-1), g.b, rtol=1e-12)


def test_sample_workspace_gives_n_seeded_points_clear_of_both_singularities_on_both_branches(
    params,
) -> None:
    g = params.geometry
    points = kinematics.sample_workspace(g, 40, seed=9)  # default margin 0.05
    assert points.shape == (40, 3)
    np.testing.assert_array_equal(points, kinematics.sample_workspace(g, 40, 9, margin=0.05))
    assert not np.array_equal(points, kinematics.sample_workspace(g, 40, seed=10))
    low, high = np.array([-0.18, -0.15, -0.36]), np.array([0.18, 0.22, -0.16])
    assert np.all((points >= low) & (points <= high))
    for branch in ("out", "in"):
        q = kinematics.actuated_angles(points, g, branch)
        s = kinematics.singularity(q, points, g)
        assert np.all(np.minimum(s.inverse, s.direct) >= 0.05), branch
    # The batch measure is the per-point one (the smallest over limbs of each point, not of all).
    q = kinematics.actuated_angles(points, g)
    batch = kinematics.singularity(q, points, g)
    for i in (0, 17, 39):
        one = kinematics.singularity(q[i], points[i], g)
        assert batch.inverse[i] == pytest.approx(float(one.inverse), rel=1e-12)
        assert batch.direct[i] == pytest.approx(float(one.direct), rel=1e-12)
    assert np.ptp(batch.inverse) > 0.01


def test_limb_frames_branches_and_the_reason_a_point_is_unreachable(params) -> None:
    g = params.geometry
    rot = kinematics.limb_rotations(g)
    assert rot.shape == (3, 3, 3)
    for i, phi in enumerate(g.phi):
        expected = [[np.cos(phi), -np.sin(phi), 0.0], [np.sin(phi), np.cos(phi), 0.0], [0, 0, 1]]
        np.testing.assert_allclose(rot[i], expected, atol=1e-15)
    np.testing.assert_array_equal(kinematics.branch_signs(("out", "in", "out")), [-1, 1, -1])
    for bad in ("up", ("out", "in"), ("out", "in", "sideways")):
        with pytest.raises(ValueError, match=r"branch must be 'out', 'in' or three of them, got"):
            kinematics.branch_signs(bad)
    p = [0.02, -0.01, -0.3]
    default = kinematics.inverse_kinematics(p, g)  # branch "out"
    np.testing.assert_array_equal(default.q2, kinematics.inverse_kinematics(p, g, "out").q2)
    assert np.all(default.q2 < 0)
    with pytest.raises(kinematics.UnreachableError, match=r"rod parallel to its joint axis"):
        kinematics.inverse_kinematics([-0.22543, 0.10237, -0.19112], g)
    with pytest.raises(kinematics.UnreachableError, match=r"limb cannot stretch or fold to it"):
        kinematics.inverse_kinematics([0.0, 0.0, -0.6], g)
