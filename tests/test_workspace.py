"""Tests of delta_sim.workspace (the analysis and the modules it is built from), its outputs and
the `workspace` command.

Oracles: the IK's own UnreachableError, Monte Carlo integration, numpy's condition number of
kinematics.jacobian, brute-force searches over boxes and cylinders, forward kinematics (the
two assembly modes meet on det A = 0), brute-force nearest distances, check_reference, the
robots' symmetries and Rerun's own reader.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from delta_sim.experiment.scenario import ScenarioError, parse_scenario
from delta_sim.model import dynamics, kinematics
from delta_sim.model.trajectory import paper_eq37
from delta_sim.plant.mjcf import HOME_POSITION
from delta_sim.workspace.analysis import analyse
from delta_sim.workspace.grid import Grid, grid_for, reachable
from delta_sim.workspace.loci import distance_to, singularity_loci
from delta_sim.workspace.measures import evaluate, evaluate_grid
from delta_sim.workspace.regions import largest_box, largest_cylinder, usable_region, volume
from delta_sim.workspace.spec import WorkspaceSpec, symmetric
from delta_sim.workspace.trajectory import trajectory_report

PAPER = WorkspaceSpec()
SYMMETRIC = symmetric(PAPER)


@pytest.fixture(scope="module")
def small() -> dict:
    out = {}
    for spec in (PAPER, SYMMETRIC):
        grid = grid_for(spec.params.geometry, (36, 36, 18))
        maps = evaluate_grid(grid, spec)
        out[spec.name] = (grid, maps, singularity_loci(grid, maps, spec))
    return out


def _ik_solves(p: np.ndarray, geometry) -> bool:
    try:
        kinematics.actuated_angles(p, geometry)
    except kinematics.UnreachableError:
        return False
    return bool(p[2] < 0)


@pytest.mark.parametrize("spec", [PAPER, SYMMETRIC], ids=["paper", "symmetric"])
def test_reachable_is_where_the_ik_does_not_raise(spec: WorkspaceSpec) -> None:
    g = spec.params.geometry
    rng = np.random.default_rng(0)
    p = rng.uniform((-0.25, -0.25, -0.42), (0.25, 0.25, 0.05), size=(3000, 3))
    expected = np.array([_ik_solves(x, g) for x in p])
    assert 0.2 < expected.mean() < 0.8
    np.testing.assert_array_equal(reachable(p, g), expected)


@pytest.mark.parametrize("spec", [PAPER, SYMMETRIC], ids=["paper", "symmetric"])
def test_volume_agrees_with_monte_carlo_integration(spec: WorkspaceSpec) -> None:
    g = spec.params.geometry
    grid = grid_for(g, (60, 60, 30))
    maps = evaluate_grid(grid, spec)
    low, high = grid.bounds()
    rng = np.random.default_rng(11)
    n = 20_000
    p = rng.uniform(low, high, size=(n, 3))
    hits = np.array([_ik_solves(x, g) for x in p])
    box = float(np.prod(high - low))
    mc, sigma = box * hits.mean(), box * math.sqrt(hits.mean() * (1 - hits.mean()) / n)
    coarse = Grid.over(low, high, (30, 30, 15))
    error = abs(
        volume(grid, maps.reachable) - volume(coarse, evaluate_grid(coarse, spec).reachable)
    )
    assert volume(grid, maps.reachable) == pytest.approx(mc, abs=4 * sigma + error)
    # Nothing reachable lies outside the box the grid was built on.
    wide = rng.uniform((-0.45, -0.45, -0.45), (0.45, 0.45, 0.0), size=(20_000, 3))
    outside = ~np.all((wide >= low) & (wide <= high), axis=1)
    assert not reachable(wide[outside], g).any()


def test_condition_number_and_gci_are_numpys_on_the_jacobian(small) -> None:
    grid, maps, _ = small["paper"]
    usable = usable_region(grid, maps, PAPER.margin)
    pts = grid.points()[usable]
    g = PAPER.params.geometry
    expected = np.array(
        [np.linalg.cond(kinematics.jacobian(kinematics.actuated_angles(x, g), x, g)) for x in pts]
    )
    np.testing.assert_allclose(maps.condition[usable], expected, rtol=1e-9)
    gci = float(np.mean(1.0 / expected))
    assert 0 < gci < 1
    result = analyse(PAPER, (36, 36, 18))
    assert result.gci[0] == pytest.approx(gci, rel=1e-12)


class _PointwiseMask:
    """Stands in for measures.Maps: usable_pointwise gives a fixed mask whatever the margin."""

    def __init__(self, mask: np.ndarray) -> None:
        self.mask = mask

    def usable_pointwise(self, margin: float) -> np.ndarray:
        return self.mask.copy()


def _two_blocks(small_first: bool) -> tuple[Grid, np.ndarray, np.ndarray, np.ndarray]:
    """A 10 x 6 x 4 grid (x from 0 to 9 m) with two usable blocks that share no face, split by
    the unusable plane x = 4: 2 x 6 x 4 points on one side, 5 x 6 x 4 on the other (the small
    one at low x when small_first, so it is labelled first)."""
    grid = Grid(np.arange(10.0), np.arange(6.0), np.arange(4.0))
    small, large = np.zeros((10, 6, 4), bool), np.zeros((10, 6, 4), bool)
    if small_first:
        small[1:3], large[5:10] = True, True
    else:
        large[0:4, :, :] = True
        large[0, :, :] = False  # 3 x 6 x 4 = 72 points
        small[6:8] = True  # 48 points
    return grid, small | large, small, large


@pytest.mark.parametrize("small_first", [True, False])
def test_usable_region_falls_back_to_the_largest_part_when_home_is_not_usable(small_first) -> None:
    grid, mask, small, large = _two_blocks(small_first)
    assert small.sum() < large.sum() and not (small & large).any()
    maps = _PointwiseMask(mask)
    # Home on the unusable plane x = 4: the larger part, whichever label it has.
    home = (4.0, 2.0, 1.0)
    assert not mask[4, 2, 1]
    np.testing.assert_array_equal(usable_region(grid, maps, 0.1, home), large)
    # Home inside either part: that part, large or not.
    inside_small = tuple(float(c) for c in np.argwhere(small)[0])
    np.testing.assert_array_equal(usable_region(grid, maps, 0.1, inside_small), small)
    inside_large = tuple(float(c) for c in np.argwhere(large)[-1])
    np.testing.assert_array_equal(usable_region(grid, maps, 0.1, inside_large), large)


def test_usable_region_of_one_part_is_the_pointwise_mask_wherever_home_is() -> None:
    grid, mask, _, large = _two_blocks(True)
    np.testing.assert_array_equal(usable_region(grid, _PointwiseMask(large), 0.1, (0, 0, 0)), large)
    empty = np.zeros_like(mask)
    assert not usable_region(grid, _PointwiseMask(empty), 0.1, (4, 2, 1)).any()


def test_usable_points_respect_margin_joint_limits_and_assembly_mode(small) -> None:
    grid, maps, _ = small["paper"]
    limited = WorkspaceSpec(joint_limits=(-1.2, 0.3), margin=0.2)
    lmaps = evaluate_grid(grid, limited)
    usable = usable_region(grid, lmaps, limited.margin)
    assert usable.any()
    assert np.all(np.fmin(lmaps.inverse, lmaps.direct)[usable] >= 0.2)
    assert np.all((lmaps.q[usable] >= -1.2) & (lmaps.q[usable] <= 0.3))
    assert volume(grid, usable) < volume(grid, usable_region(grid, maps, PAPER.margin))
    # Where forward kinematics' "below" solution is the platform position, the capability is
    # the one from the public dynamics functions (which find p by forward kinematics).
    g = PAPER.params.geometry
    home = maps.home_mode
    pts, q = grid.points()[home], maps.q[home]
    fk = kinematics.forward_kinematics(q, g)
    same = np.linalg.norm(fk - pts, axis=1) < 1e-9
    assert same.mean() > 0.9
    grav = dynamics.gravity(q[same], PAPER.params)
    j_inv_t = np.linalg.inv(kinematics.jacobian(q[same], pts[same], g)).swapaxes(-1, -2)
    headroom = np.clip(PAPER.torque_limit - np.abs(grav), 0.0, None)
    expected = np.min(headroom / np.linalg.norm(j_inv_t, axis=-1), -1)
    np.testing.assert_allclose(maps.force[home][same], expected, rtol=1e-9)


def _brute_box(grid: Grid, mask: np.ndarray) -> float:
    """Largest centred box volume by trying every half-width pair and slab."""
    best = 0.0
    pts = grid.points()
    xs = np.unique(np.abs(grid.x))
    ys = np.unique(np.abs(grid.y))
    xs = xs[xs <= min(-grid.x[0], grid.x[-1]) + 1e-12]
    ys = ys[ys <= min(-grid.y[0], grid.y[-1]) + 1e-12]
    for k0 in range(grid.shape[2]):
        for k1 in range(k0, grid.shape[2]):
            for wx in xs:
                for wy in ys:
                    inside = (
                        (np.abs(pts[..., 0]) <= wx)
                        & (np.abs(pts[..., 1]) <= wy)
                        & (pts[..., 2] >= grid.z[k0])
                        & (pts[..., 2] <= grid.z[k1])
                    )
                    if np.all(mask[inside]):
                        best = max(best, 4 * wx * wy * (grid.z[k1] - grid.z[k0]))
    return best


def _brute_cylinder(grid: Grid, mask: np.ndarray) -> float:
    best = 0.0
    pts = grid.points()
    rho = np.hypot(pts[..., 0], pts[..., 1])
    room = min(-grid.x[0], grid.x[-1], -grid.y[0], grid.y[-1]) + 1e-12
    for k0 in range(grid.shape[2]):
        for k1 in range(k0, grid.shape[2]):
            for r in np.unique(rho[..., 0]):
                inside = (rho <= r) & (pts[..., 2] >= grid.z[k0]) & (pts[..., 2] <= grid.z[k1])
                if r <= room and np.all(mask[inside]):
                    best = max(best, math.pi * r**2 * (grid.z[k1] - grid.z[k0]))
    return best


def _offset_grid(offset: float) -> Grid:
    """6 x 7 x 4 points over a box whose x low and y high move by `offset` (m) off the axis."""
    return Grid.over((-0.3 + offset, -0.35, -0.4), (0.3, 0.35 + offset, -0.1), (6, 7, 4))


@settings(max_examples=25, deadline=None)
@given(
    mask=arrays(bool, (6, 7, 4), elements=st.booleans()),
    offset=st.floats(-0.3, 0.3),
    fill=st.floats(0.5, 0.95),
)
# Found by hypothesis: the centre row 5e-7 m off the axis puts the outermost point of that row
# 5e-13 m past the grid's x edge (the cylinder's rim), and a 6e-13 m shift puts the far x
# layer past the near one's (the box's face); both used to count or not by a relative 1e-12.
@example(mask=np.ones((6, 7, 4), bool), offset=1e-5, fill=0.5)
@example(mask=np.ones((6, 7, 4), bool), offset=6e-12, fill=0.5)
def test_box_and_cylinder_are_the_largest_by_brute_force(mask, offset, fill) -> None:
    grid = _offset_grid(0.1 * offset)
    rng = np.random.default_rng(int(fill * 1000))
    mask = mask | (rng.random(mask.shape) < fill)
    box, cyl = largest_box(grid, mask), largest_cylinder(grid, mask)
    assert (0.0 if box is None else box.volume) == pytest.approx(_brute_box(grid, mask), abs=1e-15)
    assert (0.0 if cyl is None else cyl.volume) == pytest.approx(
        _brute_cylinder(grid, mask), abs=1e-15
    )
    pts = grid.points()
    for region in (box, cyl):
        if region is not None:
            assert np.all(mask[region.contains(pts)])


def test_full_grid_box_and_cylinder_reach_its_edge_when_it_is_off_the_axis() -> None:
    # The whole grid is in the mask, so the box's faces are the grid's nearest edge points and
    # the cylinder's rim is a grid point within 1e-12 m of its nearest edge (the outermost
    # point of the row nearest the axis is one: |x| + y^2 / 2|x| with y <= 5e-7 m), whatever
    # the offset's size.
    for offset in (0.0, 6e-13, 1e-6, -1e-6):
        grid = _offset_grid(offset)
        full = np.ones(grid.shape, bool)
        box, cyl = largest_box(grid, full), largest_cylinder(grid, full)
        assert box is not None and cyl is not None
        height = grid.z[-1] - grid.z[0]
        assert box.half_x == pytest.approx(0.25, abs=2e-6)
        assert box.half_y == pytest.approx(0.3, abs=2e-6)
        assert (box.z_low, box.z_high) == (grid.z[0], grid.z[-1])
        edge = min(-grid.x[0], grid.x[-1])
        assert abs(cyl.radius - edge) <= 1e-12
        assert np.any(np.hypot(grid.x[:, None], grid.y[None, :]) == cyl.radius)
        assert cyl.volume == pytest.approx(math.pi * 0.25**2 * height, rel=1e-5)


def test_no_box_or_cylinder_on_a_grid_that_misses_the_axis() -> None:
    grid = Grid.over((-0.3, 0.1, -0.4), (0.3, 0.5, -0.1), (6, 6, 3))
    full = np.ones(grid.shape, bool)
    assert largest_box(grid, full) is None
    assert largest_cylinder(grid, full) is None


def test_box_and_cylinder_of_the_robot_contain_only_usable_points(small) -> None:
    grid, maps, _ = small["paper"]
    usable = usable_region(grid, maps, PAPER.margin)
    box, cyl = largest_box(grid, usable), largest_cylinder(grid, usable)
    assert box is not None and cyl is not None
    for region in (box, cyl):
        inside = region.contains(grid.points())
        assert inside.sum() > 100
        assert np.all(usable[inside])
        # Independently of the grid: the corners or rim of the region are reachable, in the
        # home mode and clear of both singularities by the margin (to within one grid step).
    corners = np.array(
        [
            (sx * box.half_x, sy * box.half_y, z)
            for sx in (-1, 1)
            for sy in (-1, 1)
            for z in (box.z_low, box.z_high)
        ]
    )
    m = evaluate(corners, PAPER)
    assert m.reachable.all() and m.home_mode.all()
    assert np.all(np.fmin(m.inverse, m.direct) >= PAPER.margin)
    # Between the grid points: nearly all of a dense random sample of the box is usable.
    rng = np.random.default_rng(2)
    inner = rng.uniform(
        (-box.half_x, -box.half_y, box.z_low), (box.half_x, box.half_y, box.z_high), (5000, 3)
    )
    assert evaluate(inner, PAPER).usable_pointwise(PAPER.margin).mean() > 0.99


@pytest.mark.parametrize("name", ["paper", "symmetric"])
def test_direct_locus_is_where_the_two_assembly_modes_meet(small, name: str) -> None:
    loci = small[name][2]
    spec = PAPER if name == "paper" else SYMMETRIC
    g = spec.params.geometry
    assert len(loci.direct) > 100
    # det A = (P - S_1) . ((S_2 - S_1) x (S_3 - S_1)) with S_i = B_i - h x_i: zero where the
    # platform centre is in the plane of the S_i (there the two forward-kinematics solutions
    # meet) or where the S_i are collinear or coincide (r - h < a puts two S_i on the z axis
    # together: the rods then pivot about one point).
    q = kinematics.actuated_angles(loci.direct, g, spec.branch)
    s_points = kinematics.elbow_points(q, g) - g.h * kinematics.limb_rotations(g)[:, :, 0]
    normal = np.cross(s_points[:, 1] - s_points[:, 0], s_points[:, 2] - s_points[:, 0])
    degenerate = np.linalg.norm(normal, axis=1) < 1e-9
    for qk, pk in zip(q[~degenerate], loci.direct[~degenerate], strict=True):
        try:
            below = kinematics.forward_kinematics(qk, g, "below")
            above = kinematics.forward_kinematics(qk, g, "above")
        except kinematics.UnreachableError:
            continue  # the spheres touch at a single point: tangent by rounding
        assert np.linalg.norm(below - above) < 1e-4
        assert min(np.linalg.norm(below - pk), np.linalg.norm(above - pk)) < 1e-4
    s = kinematics.singularity(q, loci.direct, g)
    assert s.direct.max() < 1e-3
    # The inverse locus is where a limb is stretched or folded: B_ii = 0.
    inside = loci.inverse + 1e-9 * (np.asarray(HOME_POSITION) - loci.inverse)
    ok = reachable(inside, g)
    assert ok.mean() > 0.99
    s = kinematics.singularity(kinematics.actuated_angles(inside[ok], g), inside[ok], g)
    assert s.inverse.max() < 2e-3


def test_distance_to_locus_is_the_nearest_point(small) -> None:
    _, _, loci = small["paper"]
    rng = np.random.default_rng(5)
    p = rng.uniform((-0.1, -0.1, -0.35), (0.1, 0.1, -0.2), size=(50, 3))
    d_inv, d_dir = loci.distance(p)
    brute = np.linalg.norm(p[:, None] - loci.direct[None], axis=-1).min(axis=1)
    np.testing.assert_allclose(d_dir, brute, rtol=1e-12)
    brute = np.linalg.norm(p[:, None] - loci.inverse[None], axis=-1).min(axis=1)
    np.testing.assert_allclose(d_inv, brute, rtol=1e-12)
    assert np.all(np.isinf(distance_to(p, np.zeros((0, 3)))))


def _rotate(p: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return p @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T


point = arrays(
    float, (3,), elements=st.floats(-0.2, 0.2, allow_nan=False, allow_infinity=False)
).map(lambda v: v * np.array([1.0, 1.0, 0.9]) + np.array([0.0, 0.0, -0.2]))


@settings(max_examples=60, deadline=None)
@given(p=point)
def test_symmetric_robot_maps_repeat_every_120_degrees(p) -> None:
    a, b = evaluate(p, SYMMETRIC), evaluate(_rotate(p, 2 * math.pi / 3), SYMMETRIC)
    assert bool(a.reachable) == bool(b.reachable)
    if a.reachable:
        for key in ("inverse", "direct", "condition", "force", "acceleration"):
            np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=1e-7, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(p=point)
def test_paper_robot_maps_are_mirror_symmetric_in_x(p) -> None:
    # phi = 0, 90, 180 deg: x -> -x swaps limbs 1 and 3 and mirrors limb 2.
    a, b = evaluate(p, PAPER), evaluate(p * np.array([-1.0, 1.0, 1.0]), PAPER)
    assert bool(a.reachable) == bool(b.reachable)
    if a.reachable:
        for key in ("inverse", "direct", "condition", "force", "acceleration"):
            np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=1e-7, atol=1e-12)


def _eq37_scenario(margin: float) -> dict:
    return {
        "name": "eq37",
        "duration": 4.0,
        "singularity_margin": margin,
        "trajectory": {"kind": "eq37"},
        "controllers": [{"name": "pd", "kind": "pd", "gains": {"kp": 85, "kd": 18.4}}],
    }


def test_trajectory_report_agrees_with_the_model_and_check_reference(small) -> None:
    _, _, loci = small["paper"]
    t = np.linspace(0.0, 4.0, 4001)
    report = trajectory_report(paper_eq37(), t, PAPER, loci)
    p = paper_eq37()(t).p
    g = PAPER.params.geometry
    q = kinematics.actuated_angles(p, g)
    s = kinematics.singularity(q, p, g)
    worst = np.minimum(s.inverse, s.direct)
    assert report.singularity[0] == pytest.approx(worst.min(), rel=1e-12)
    assert report.singularity[1] == pytest.approx(t[np.argmin(worst)])
    tau = dynamics.trajectory_torques(paper_eq37(), t, PAPER.params)
    assert report.torque_ratio[0] == pytest.approx(np.abs(tau).max() / PAPER.torque_limit)
    cond = np.linalg.cond(kinematics.jacobian(q, p, g))
    assert report.condition[0] == pytest.approx(cond.max(), rel=1e-9)
    assert report.inside_usable
    # check_reference accepts the reference with a margin just below the reported one and
    # rejects it just above (it checks every control instant and half-period point).
    parse_scenario(_eq37_scenario(report.singularity[0] - 0.005))
    with pytest.raises(ScenarioError, match="singularity"):
        parse_scenario(_eq37_scenario(report.singularity[0] + 0.005))


def test_trajectory_report_refuses_a_reference_outside_the_workspace(small) -> None:
    from delta_sim.model.trajectory import Hold

    _, _, loci = small["paper"]
    with pytest.raises(kinematics.UnreachableError, match="leaves the workspace"):
        trajectory_report(Hold((0.0, 0.0, -0.5)), np.linspace(0, 1, 11), PAPER, loci)


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "delta_sim", "workspace", "--no-progress", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_cli_writes_json_slices_and_recording_for_both_robots(tmp_path: Path) -> None:
    out = tmp_path / "ws"
    done = _run("--grid", "24", "24", "12", "--compare", "symmetric", "--out", str(out))
    assert done.returncode == 0, done.stderr
    content = json.loads((out / "workspace.json").read_text())
    assert set(content["robots"]) == {"paper", "symmetric"}
    for name, robot in content["robots"].items():
        s = robot["summary"]
        assert s["volume_reachable_m3"] > s["volume_usable_m3"] > s["largest_cylinder"]["volume_m3"]
        assert 0 < s["gci"] < 1 and s["volume_reachable_error_m3"] >= 0
        assert robot["trajectory"]["singularity"]["value"] > 0.1
        assert f"{name}:" in done.stdout
        for key in ("conditioning", "force", "acceleration", "singularity"):
            png = out / f"slices_{name}_{key}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    phi = content["robots"]["symmetric"]["robot"]["geometry"]["phi_rad"]
    np.testing.assert_allclose(phi, [0.0, 2 * math.pi / 3, 4 * math.pi / 3])
    entities = set()
    for chunk in rr.chunk.RrdReader(out / "workspace.rrd").stream():
        entities.add(str(chunk.entity_path))
    for name in ("paper", "symmetric"):
        for part in (
            "maps/conditioning",
            "singularities/direct",
            "singularities/inverse",
            "trajectory",
            "robot",
            "regions/box",
            "legend/text",
        ):
            assert f"/{name}/{part}" in entities, (name, part, sorted(entities))


def test_cli_takes_geometry_flags_and_scenario_files(tmp_path: Path) -> None:
    robot = tmp_path / "robot.yaml"
    robot.write_text("geometry:\n  b: 0.22\n")
    done = _run(
        str(robot),
        "--grid",
        "12",
        "12",
        "6",
        "--phi",
        "0",
        "120",
        "240",
        *("--point", "0", "0", "-0.29", "--point", "0.3", "0", "-0.2"),
        "--torque-limit",
        "3",
        "--payload",
        "0.1",
        "--joint-limits",
        "-2",
        "1",
        "--margin",
        "0.05",
        "--no-recording",
        "--out",
        str(tmp_path / "a"),
    )
    assert done.returncode == 0, done.stderr
    robot_json = json.loads((tmp_path / "a" / "workspace.json").read_text())["robots"]["robot"]
    assert robot_json["robot"]["geometry"]["b"] == 0.22
    assert robot_json["conditions"] == {
        "branch": "out",
        "torque_limit_Nm": 3.0,
        "payload_kg": 0.1,
        "singularity_margin": 0.05,
        "joint_limits_rad": [-2.0, 1.0],
    }
    assert not (tmp_path / "a" / "workspace.rrd").exists()
    near, far = robot_json["points"]
    assert near["reachable"] and not far["reachable"] and far["condition_number"] is None
    assert near["distance_to_inverse_locus_m"] > 0.05
    scenario = Path(__file__).resolve().parent.parent / "scenarios" / "model_mismatch.yaml"
    done = _run(
        str(scenario), "--grid", "12", "12", "6", "--no-recording", "--out", str(tmp_path / "b")
    )
    assert done.returncode == 0, done.stderr
    content = json.loads((tmp_path / "b" / "workspace.json").read_text())
    assert "model_mismatch" in content["source"]


def test_cli_errors_have_their_exit_codes(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("geometry:\n  wheel: 3\n")
    done = _run(str(bad), "--grid", "8", "8", "4", "--out", str(tmp_path / "x"))
    assert done.returncode == 3 and "geometry.wheel" in done.stderr
    done = _run(str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "x"))
    assert done.returncode == 3 and "no such" in done.stderr
    done = _run("--a", "-0.1", "--out", str(tmp_path / "x"))
    assert done.returncode == 3 and "Geometry.a" in done.stderr
    blocker = tmp_path / "file"
    blocker.write_text("")
    done = _run("--grid", "8", "8", "4", "--no-recording", "--out", str(blocker / "sub"))
    assert done.returncode == 4 and "cannot write" in done.stderr
    done = _run("--grid", "2", "8", "4")
    assert done.returncode == 2


def test_home_pose_falls_back_to_the_best_axis_point_for_a_small_robot() -> None:
    from dataclasses import replace

    from delta_sim.model.params import Geometry, RobotParams

    small_robot = WorkspaceSpec(params=RobotParams(geometry=Geometry(a=0.1, b=0.1)))
    home = small_robot.home
    assert home[0] == home[1] == 0.0 and -0.2 < home[2] < 0.0
    assert not reachable(np.asarray(HOME_POSITION), small_robot.params.geometry)
    m = evaluate(home, small_robot)
    z = np.linspace(-0.2, 0.0, 401)[1:-1]
    axis = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
    others = evaluate(axis, small_robot)
    assert np.fmin(m.inverse, m.direct) >= np.nanmax(np.fmin(others.inverse, others.direct)) - 1e-12
    assert analyse(small_robot, (16, 16, 8)).usable.any()
    with pytest.raises(ValueError, match="z axis"):
        replace(small_robot, params=RobotParams(geometry=Geometry(a=0.02, b=0.02, r=0.3)))


def test_half_volumes_add_up_and_follow_each_robots_mirror_symmetry() -> None:
    paper, delta = analyse(PAPER, (24, 24, 12)), analyse(SYMMETRIC, (24, 24, 12))
    for result in (paper, delta):
        halves = result.half_volumes()
        for kind, total in (
            ("reachable", result.volume_reachable[0]),
            ("usable", result.volume_usable[0]),
        ):
            assert halves["x<0"][kind] + halves["x>0"][kind] == pytest.approx(total)
            assert halves["y<0"][kind] + halves["y>0"][kind] == pytest.approx(total)
    # phi = 0, 90, 180 deg is symmetric under x -> -x; 0, 120, 240 under y -> -y.
    assert paper.half_volumes()["x<0"] == pytest.approx(paper.half_volumes()["x>0"])
    assert delta.half_volumes()["y<0"] == pytest.approx(delta.half_volumes()["y>0"])
    assert paper.half_volumes()["y<0"]["usable"] < 0.7 * paper.half_volumes()["y>0"]["usable"]
