"""MuJoCo geometry to Rerun archetypes: a body's geoms in its frame, quaternion conversions.

Rerun has no MJCF loader: each body gets a world Transform3D (written by the writer) and its
geoms are logged once, static, beneath it. MuJoCo quaternions are (w, x, y, z), Rerun's
(x, y, z, w).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import rerun as rr
from numpy.typing import NDArray

__all__: list[str] = []


def _quat_to_mat(q_wxyz: NDArray[np.floating[Any]]) -> NDArray[np.float64]:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) in w, x, y, z order."""
    w, x, y, z = np.moveaxis(np.asarray(q_wxyz, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _xyzw(q_wxyz: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
    """MuJoCo (w, x, y, z) quaternions to Rerun's (x, y, z, w), float32."""
    q = np.asarray(q_wxyz, dtype=np.float32)
    return np.ascontiguousarray(q[..., [1, 2, 3, 0]])


def _geom_archetypes(model: mujoco.MjModel, body: int) -> list[tuple[str, Any]]:
    """(child entity name, static archetype) for the body's geoms, in the body frame.

    MuJoCo sizes: capsule and cylinder (radius, half-length), box half-sizes, sphere radius,
    ellipsoid semi-axes; capsules and cylinders lie along the geom's local z. Planes, meshes,
    height fields and SDFs are not drawn.
    """
    ids = np.flatnonzero(model.geom_bodyid == body)
    by_type: dict[int, list[int]] = {}
    for g in ids:
        by_type.setdefault(int(model.geom_type[g]), []).append(int(g))
    out: list[tuple[str, Any]] = []
    gt = mujoco.mjtGeom

    def common(g: list[int]) -> dict[str, Any]:
        rgba = np.clip(np.round(model.geom_rgba[g] * 255), 0, 255).astype(np.uint8)
        return {"quaternions": _xyzw(model.geom_quat[g]), "colors": rgba}

    if caps := by_type.get(int(gt.mjGEOM_CAPSULE)):
        size = model.geom_size[caps]
        axis = _quat_to_mat(model.geom_quat[caps])[:, :, 2]
        # Rerun's capsule runs from its origin along +z: start at the lower cap's centre.
        start = model.geom_pos[caps] - size[:, 1:2] * axis
        out.append(
            (
                "capsules",
                rr.Capsules3D(
                    lengths=2 * size[:, 1], radii=size[:, 0], translations=start, **common(caps)
                ),
            )
        )
    if cyls := by_type.get(int(gt.mjGEOM_CYLINDER)):
        size = model.geom_size[cyls]
        out.append(
            (
                "cylinders",
                rr.Cylinders3D(
                    lengths=2 * size[:, 1],
                    radii=size[:, 0],
                    centers=model.geom_pos[cyls],
                    **common(cyls),
                ),
            )
        )
    if boxes := by_type.get(int(gt.mjGEOM_BOX)):
        out.append(
            (
                "boxes",
                rr.Boxes3D(
                    half_sizes=model.geom_size[boxes],
                    centers=model.geom_pos[boxes],
                    fill_mode="solid",
                    **common(boxes),
                ),
            )
        )
    spheres = by_type.get(int(gt.mjGEOM_SPHERE), []) + by_type.get(int(gt.mjGEOM_ELLIPSOID), [])
    if spheres:
        size = np.array(
            [
                np.repeat(model.geom_size[g, 0], 3)
                if model.geom_type[g] == gt.mjGEOM_SPHERE
                else model.geom_size[g]
                for g in spheres
            ]
        )
        out.append(
            (
                "ellipsoids",
                rr.Ellipsoids3D(
                    half_sizes=size,
                    centers=model.geom_pos[spheres],
                    fill_mode="solid",
                    **common(spheres),
                ),
            )
        )
    return out
