"""The screwdriver of the P-to-Q and Pivot scenes, and the geometry their detectors measure it with.

Where it sits in the data path: scene geometry of the simulated hand (:mod:`respilot.sim.tasks`).
:func:`add_screwdriver` builds it into a task's MuJoCo spec; the detectors of ``p_to_q`` and ``pivot``
read the recorded :class:`~respilot.sim.sink.TaskTrace` poses with :func:`screwdriver_axis`,
:func:`tip_gaps_m` and :func:`lowest_point_m`.

A 6 mm slotted screwdriver with a 100 mm blade, the common workshop size (numbers are estimates from
that size and its materials):

- handle: a hexagonal prism 100 mm long, 30 mm across corners and 26 mm across flats (a 28 mm mean
  diameter; 6 mm screwdrivers have 25-32 mm handles; the flats are the anti-roll faces many handles have,
  and without them a round handle rolls across the flat palm at the slightest touch), 6 mm chamfers at
  both ends; 60 g (about 55 cm^3 of cellulose acetate or polypropylene, 0.9-1.3 g/cm^3);
- shaft: a 6 mm x 100 mm steel capsule, 22 g (2.8 cm^3 of steel at 7.85 g/cm^3);
- 82 g in all (typical of the size: 60-100 g), the centre of mass 23 mm inside the handle from the
  junction (:data:`COM_OFFSET_M`);
- friction 0.5 for the handle (plastic on plastic or aluminium, 0.3-0.5) and 0.4 for the shaft (steel on
  plastic); MuJoCo takes the larger coefficient of a pair, so the rubber fingertips grip both with 1.0
  and the hand's link shells slide on the handle with 0.5.

The body's origin is the handle-shaft junction and its +z axis points from the handle to the tip.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.sim.tasks.base import add_free_body, quat_rotate

__all__ = [
    "COM_OFFSET_M",
    "CONTACT_TOLERANCE_M",
    "HANDLE_INSCRIBED_RADIUS_M",
    "HANDLE_LENGTH_M",
    "HANDLE_RADIUS_M",
    "SCREWDRIVER_MASS_KG",
    "SHAFT_LENGTH_M",
    "SHAFT_RADIUS_M",
    "TIP_RADIUS_M",
    "add_screwdriver",
    "handle_vertices_m",
    "lowest_point_m",
    "quat_z_to",
    "screwdriver_axis",
    "screwdriver_com_m",
    "surface_gap_m",
    "tip_gaps_m",
]

HANDLE_RADIUS_M = 0.015
"""The handle's corners lie on this radius [m] (30 mm across corners)."""
HANDLE_FLATS = 6
HANDLE_INSCRIBED_RADIUS_M = HANDLE_RADIUS_M * np.cos(np.pi / HANDLE_FLATS)
"""Half the width across flats [m] (26 mm across flats)."""
HANDLE_CHAMFER_M = 0.006
HANDLE_LENGTH_M = 0.100
HANDLE_MASS_KG = 0.060
HANDLE_FRICTION = 0.5
SHAFT_RADIUS_M = 0.003
SHAFT_LENGTH_M = 0.100
SHAFT_MASS_KG = 0.022
SHAFT_FRICTION = 0.4
SCREWDRIVER_MASS_KG = HANDLE_MASS_KG + SHAFT_MASS_KG
COM_OFFSET_M = (HANDLE_MASS_KG * (-HANDLE_LENGTH_M / 2) + SHAFT_MASS_KG * (SHAFT_LENGTH_M / 2)) / SCREWDRIVER_MASS_KG
"""Where the centre of mass lies on the axis, from the handle-shaft junction toward the tip [m] (negative: in the handle)."""
TIP_RADIUS_M = 0.012
"""The Allegro's fingertip spheres [m] (the hand description's tip convention: keypoints at their centres)."""
CONTACT_TOLERANCE_M = 0.003
"""A fingertip touches the screwdriver when its sphere is within this of the handle's flats or the shaft [m]:
the hexagon's corners stand 2 mm proud of the flats, plus 1 mm for the soft contacts."""


def handle_vertices_m() -> NDArray[np.float64]:
    """The handle's convex hull in the body frame [m] (24, 3): the hexagonal prism from the butt (z = -0.1) to the
    junction (z = 0), its ends chamfered; flats face the body's +-x."""
    angles = (np.arange(HANDLE_FLATS) + 0.5) * 2 * np.pi / HANDLE_FLATS
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    small = HANDLE_RADIUS_M - HANDLE_CHAMFER_M
    layers = [
        (-HANDLE_LENGTH_M, small),
        (-HANDLE_LENGTH_M + HANDLE_CHAMFER_M, HANDLE_RADIUS_M),
        (-HANDLE_CHAMFER_M, HANDLE_RADIUS_M),
        (0.0, small),
    ]
    return np.concatenate([np.column_stack([ring * r, np.full(HANDLE_FLATS, z)]) for z, r in layers])


def add_screwdriver(
    spec: Any, name: str, position_m: tuple[float, float, float], quat_wxyz: tuple[float, float, float, float]
) -> Any:
    """The screwdriver as a free body: body origin at the handle-shaft junction, body +z from the handle to the tip."""
    import mujoco

    body = add_free_body(spec, name, position_m, quat_wxyz=quat_wxyz)
    spec.add_mesh(name=f"{name}_handle_mesh", uservert=handle_vertices_m().ravel().tolist())
    body.add_geom(
        name=f"{name}_handle",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=f"{name}_handle_mesh",
        mass=HANDLE_MASS_KG,
        friction=[HANDLE_FRICTION, 0.005, 1e-4],
        condim=4,
        rgba=[0.85, 0.15, 0.12, 1.0],
    )
    body.add_geom(
        name=f"{name}_shaft",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=[SHAFT_RADIUS_M, SHAFT_LENGTH_M / 2 - SHAFT_RADIUS_M, 0.0],
        pos=[0.0, 0.0, SHAFT_LENGTH_M / 2],
        mass=SHAFT_MASS_KG,
        friction=[SHAFT_FRICTION, 0.005, 1e-4],
        condim=4,
        rgba=[0.75, 0.75, 0.78, 1.0],
    )
    return body


def quat_z_to(direction: NDArray[np.float64]) -> tuple[float, float, float, float]:
    """The quaternion (w, x, y, z) turning the body +z axis onto the unit vector ``direction``."""
    z = np.array([0.0, 0.0, 1.0])
    d = np.asarray(direction, dtype=np.float64)
    axis = np.cross(z, d)
    norm = float(np.linalg.norm(axis))
    half = float(np.arccos(np.clip(np.dot(z, d), -1.0, 1.0))) / 2
    axis = axis / norm if norm > 1e-12 else np.array([1.0, 0.0, 0.0])
    x, y, z_ = (float(v) for v in np.sin(half) * axis)
    return (float(np.cos(half)), x, y, z_)


def screwdriver_axis(poses: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit vectors (T, 3) from the handle toward the tip, in the world, from poses (T, 7)."""
    quat = np.asarray(poses, dtype=np.float64)[..., 3:7]
    return quat_rotate(quat, np.broadcast_to(np.array([0.0, 0.0, 1.0]), quat.shape[:-1] + (3,)))


def screwdriver_com_m(poses: NDArray[np.float64]) -> NDArray[np.float64]:
    """The centre of mass (T, 3) in the world [m]."""
    poses = np.asarray(poses, dtype=np.float64)
    return poses[:, :3] + screwdriver_axis(poses) * COM_OFFSET_M


def _segment_distance_m(points: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    ab = b - a
    s = np.clip(np.sum((points - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-18), 0.0, 1.0)
    return np.asarray(np.linalg.norm(points - (a + s[..., None] * ab), axis=-1))


def _handle_profile_m() -> NDArray[np.float64]:
    """The handle's flats as a solid of revolution: its outline in the (along the axis from the butt, radius) plane [m],
    (6, 2) corners from the butt's centre round to the junction's centre (flat ends, 45 deg chamfers)."""
    flat = np.cos(np.pi / HANDLE_FLATS)  # across flats / across corners
    end = (HANDLE_RADIUS_M - HANDLE_CHAMFER_M) * flat
    return np.array(
        [
            [0.0, 0.0],
            [0.0, end],
            [HANDLE_CHAMFER_M, HANDLE_INSCRIBED_RADIUS_M],
            [HANDLE_LENGTH_M - HANDLE_CHAMFER_M, HANDLE_INSCRIBED_RADIUS_M],
            [HANDLE_LENGTH_M, end],
            [HANDLE_LENGTH_M, 0.0],
        ]
    )


def _handle_gap_m(along_m: NDArray[np.float64], radial_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Signed distance [m] from points at ``along_m`` (from the butt toward the junction) and ``radial_m`` off the axis to
    the handle's flats (its inscribed solid of revolution, chamfers and flat ends included); negative inside."""
    corners = _handle_profile_m()
    point = np.stack([along_m, radial_m], axis=-1)[..., None, :]
    a, b = corners[:-1], corners[1:]
    ab = b - a
    s = np.clip(np.sum((point - a) * ab, axis=-1) / np.sum(ab * ab, axis=-1), 0.0, 1.0)
    distance = np.min(np.linalg.norm(point - (a + s[..., None] * ab), axis=-1), axis=-1)
    outline = np.interp(along_m, corners[1:-1, 0], corners[1:-1, 1])
    inside = (along_m >= 0.0) & (along_m <= HANDLE_LENGTH_M) & (radial_m <= outline)
    return np.asarray(np.where(inside, -distance, distance))


def surface_gap_m(poses: NDArray[np.float64], points_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, K): distance [m] from world points (T, K, 3) to the screwdriver, measured from the handle's flats (its
    inscribed solid of revolution: the hexagon's corners stand 2 mm proud of it; its chamfered, flat ends as they are)
    and the shaft's surface; negative inside."""
    poses = np.asarray(poses, dtype=np.float64)
    points = np.asarray(points_m, dtype=np.float64)
    origin = poses[:, None, :3]
    axis = screwdriver_axis(poses)[:, None, :]
    offset = points - origin
    along = np.sum(offset * axis, axis=-1) + HANDLE_LENGTH_M
    radial = np.linalg.norm(offset - (along - HANDLE_LENGTH_M)[..., None] * axis, axis=-1)
    handle = _handle_gap_m(along, radial)
    shaft = _segment_distance_m(points, origin, origin + axis * (SHAFT_LENGTH_M - SHAFT_RADIUS_M))
    return np.asarray(np.minimum(handle, shaft - SHAFT_RADIUS_M))


def tip_gaps_m(poses: NDArray[np.float64], fingertips_world_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, 4) gap [m] between the thumb, index, middle and ring tip spheres and the screwdriver (from the trace's
    keypoints: wrist, palm, thumb_tip, index_tip, middle_tip, ring_tip)."""
    return surface_gap_m(poses, np.asarray(fingertips_world_m, dtype=np.float64)[:, 2:6]) - TIP_RADIUS_M


def lowest_point_m(poses: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, 3) the screwdriver's lowest surface point in the world [m] (a handle hull corner or the shaft's bottom)."""
    poses = np.asarray(poses, dtype=np.float64)
    n = len(poses)
    vertices = handle_vertices_m()
    corners = poses[:, None, :3] + quat_rotate(np.broadcast_to(poses[:, None, 3:7], (n, len(vertices), 4)), vertices)
    axis = screwdriver_axis(poses)
    ends = np.stack([poses[:, :3] + axis * SHAFT_RADIUS_M, poses[:, :3] + axis * (SHAFT_LENGTH_M - SHAFT_RADIUS_M)], axis=1)
    ends[..., 2] -= SHAFT_RADIUS_M
    candidates = np.concatenate([corners, ends], axis=1)
    k = np.argmin(candidates[..., 2], axis=1)
    return np.asarray(candidates[np.arange(n), k])
