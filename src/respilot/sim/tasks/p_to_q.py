"""P-to-Q (the paper's task 3): a screwdriver lying on the palm, brought into a quadpod grasp.

Where it sits in the data path: a task scene of the simulated hand (:mod:`respilot.sim.tasks`). Its
script is played by the synthetic operator into the glove source; the run goes through the full
retargeting pipeline, the constraint projection and the controller to the PD-driven MuJoCo hand;
:meth:`PToQTask.score` reads the recorded :class:`~respilot.sim.sink.TaskTrace`. The screwdriver
defined here (:func:`add_screwdriver` and its geometry helpers) is also the one of ``pivot``.

The screwdriver (a 6 mm slotted screwdriver with a 100 mm blade, the common workshop size; numbers are
estimates from that size and its materials):

- handle: a hexagonal prism 100 mm long, 30 mm across corners and 26 mm across flats (a 28 mm mean
  diameter; 6 mm screwdrivers have 25-32 mm handles; the flats are the anti-roll faces many handles have,
  and without them a round handle rolls across the flat palm at the slightest touch), 6 mm chamfers at
  both ends; 60 g (about 55 cm^3 of cellulose acetate or polypropylene, 0.9-1.3 g/cm^3);
- shaft: a 6 mm x 100 mm steel capsule, 22 g (2.8 cm^3 of steel at 7.85 g/cm^3);
- 82 g in all (typical of the size: 60-100 g), the centre of mass 23 mm inside the handle from the
  junction (:data:`COM_OFFSET_M`);
- friction 0.5 for the handle (plastic on plastic or aluminium, 0.3-0.5) and 0.4 for the shaft (steel on
  plastic); MuJoCo takes the larger coefficient of a pair, so the rubber fingertips grip both with 1.0
  and the palm shell slides on the handle with 0.5.

Scene. The hand is mounted ``palm_up`` (palm face at world z = 0.2111 m, fingers toward -x, thumb side
+y) and starts in the ``flat`` posture of the calibration library. The screwdriver lies on a flat of its
handle along the middle finger: the butt on the palm 10 mm from its finger edge (x = 0.01 m, y = 0), the
handle over the finger bases and the middle finger, the shaft past the fingertips. The palm (95 x 113 mm)
is short for a 200 mm tool, so it rests on the palm and the middle finger together, its centre of mass
over the middle finger's proximal link.

Detector (:meth:`PToQTask.score`), from the screwdriver's pose and the fingertip positions:

- a tip touches the screwdriver when its sphere is within 3 mm of the handle's flats or the shaft
  (:data:`CONTACT_TOLERANCE_M`: the hexagon's corners stand 2 mm proud of the flats);
- the quadpod: the thumb, index, middle and ring tips all touch it;
- the palm supports it when its lowest point (a handle corner or the shaft) is within 2 mm of the palm
  face (:data:`PALM_CLEARANCE_M`) over the palm or the finger bases (x from -17 mm to the wrist,
  |y| <= 60 mm);
- upright: its axis (handle to tip) within 30 deg of the palm normal (:data:`UPRIGHT_TOLERANCE_RAD`): a
  quadpod holds a screwdriver roughly along the normal of the ring of fingertips, which on the palm-up
  hand points up;
- still: its centre of mass slower than 2 cm/s;
- score 1 if, for the last 1 s of the run at least (:data:`FINAL_HOLD_S`), the quadpod holds it still,
  upright and off the palm; the completion time is the first tick of that stretch. 0.5 if the quadpod
  holds it still for the last 1 s but the palm still supports it or it is tilted beyond 30 deg. 0 if it
  left the hand (centre of mass below the palm face) or no quadpod holds it at the end.

Script (:meth:`PToQTask.script`). Made by trial with Res-GP, watching rendered frames, the screwdriver's
pose and the four tips' gaps, as an operator practises. Picking the handle off the flat palm with the
tips failed in every form tried: at palm level the Allegro's tips reach the handle only above its widest
point (they press it down), a thumb-index pinch across it at palm level is narrower than the handle, and
a pinch on the shaft (which lies 13 mm above the palm) puts the pinching finger's own proximal link on
the shaft's line. What works is the fingers as a lever: the operator raises the three fingers straight up
(``table_top``), which stands the screwdriver on its butt against them (about 25 deg from vertical), brings
the thumb to the handle (the ``quadpod`` thumb, with the ``quadpod`` finger spread), presses the index,
middle and ring pedals (7.5-7.7 s: each tip is pulled toward the thumb, squeezing the handle top between
them) and curls the index toward it. The thumb, middle and ring tips end on the screwdriver, the index
about 1 cm off it, and the butt stays on the palm: Res-GP scores 0 with this script (see
``docs/tasks/p_to_q.md``). The script was not adjusted for any baseline.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.hands.robot import RobotHand
from respilot.sim.hand_model import Mounting
from respilot.sim.script import OperatorScript, blend, pose
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks.base import Task, TaskScore, add_free_body, quat_rotate

__all__ = [
    "COM_OFFSET_M",
    "CONTACT_TOLERANCE_M",
    "HANDLE_LENGTH_M",
    "SCREWDRIVER_MASS_KG",
    "START_M",
    "TASK",
    "TIP_RADIUS_M",
    "PToQTask",
    "add_screwdriver",
    "handle_vertices_m",
    "lowest_point_m",
    "quadpod_state",
    "quat_z_to",
    "screwdriver_axis",
    "screwdriver_com_m",
    "surface_gap_m",
    "tip_gaps_m",
]

# ------------------------------------------------------------------------------------------ the screwdriver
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


def surface_gap_m(poses: NDArray[np.float64], points_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, K): distance [m] from world points (T, K, 3) to the screwdriver, measured from the handle's flats (its
    inscribed cylinder) and the shaft's surface; negative inside."""
    poses = np.asarray(poses, dtype=np.float64)
    origin = poses[:, None, :3]
    axis = screwdriver_axis(poses)[:, None, :]
    handle = _segment_distance_m(points_m, origin - axis * HANDLE_LENGTH_M, origin)
    shaft = _segment_distance_m(points_m, origin, origin + axis * (SHAFT_LENGTH_M - SHAFT_RADIUS_M))
    return np.asarray(np.minimum(handle - HANDLE_INSCRIBED_RADIUS_M, shaft - SHAFT_RADIUS_M))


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


# -------------------------------------------------------------------------------------------------- the task
PALM_FACE_Z_M = 0.2111
"""The palm's collision face in the palm-up mounting [m]."""
PALM_REGION_X_M = (-0.017, 0.095)
"""The palm box and the finger bases in world x [m] (the fingers' first links end 17 mm past the palm)."""
PALM_REGION_HALF_Y_M = 0.060
START_AXIS = np.array([-1.0, 0.0, 0.0])
"""The screwdriver points along the fingers (toward world -x) at the start."""
START_BUTT_M = np.array([0.010, 0.0, PALM_FACE_Z_M + HANDLE_INSCRIBED_RADIUS_M + 0.0005])
_START = START_BUTT_M + HANDLE_LENGTH_M * START_AXIS
START_M = (float(_START[0]), float(_START[1]), float(_START[2]))
"""The handle-shaft junction at the start [m] (lying on a flat, the butt 10 mm onto the palm)."""

CONTACT_TIPS = ("thumb", "index", "middle", "ring")
UPRIGHT_TOLERANCE_RAD = np.deg2rad(30.0)
PALM_CLEARANCE_M = 0.002
STILL_SPEED_M_S = 0.02
FINAL_HOLD_S = 1.0

_THUMB_CHANNELS = slice(0, 4)
_SPREAD_CHANNELS = (4, 8, 12, 16)
_INDEX_PIP, _INDEX_DIP = 6, 7


def quadpod_state(trace: TaskTrace) -> dict[str, NDArray[Any]]:
    """Per tick: the four tip gaps [m], whether all four touch, the tilt from the palm normal [rad], the lowest
    point's height above the palm face [m], whether the palm supports it, the centre of mass's height [m] and speed [m/s]."""
    poses = np.asarray(trace.object_pose["screwdriver"], dtype=np.float64)
    t = np.asarray(trace.t, dtype=np.float64)
    gaps = tip_gaps_m(poses, trace.fingertips_world)
    tilt = np.arccos(np.clip(screwdriver_axis(poses)[:, 2], -1.0, 1.0))
    low = lowest_point_m(poses)
    clearance = low[:, 2] - PALM_FACE_Z_M
    in_x = (low[:, 0] >= PALM_REGION_X_M[0]) & (low[:, 0] <= PALM_REGION_X_M[1])
    over_palm = in_x & (np.abs(low[:, 1]) <= PALM_REGION_HALF_Y_M)
    com = screwdriver_com_m(poses)
    speed = np.zeros(len(t))
    if len(t) > 1:
        speed[1:] = np.linalg.norm(np.diff(com, axis=0), axis=1) / np.diff(t)
    return {
        "gaps_m": gaps,
        "quadpod": np.asarray((gaps <= CONTACT_TOLERANCE_M).all(axis=1)),
        "tilt_rad": tilt,
        "clearance_m": clearance,
        "palm_supports": over_palm & (clearance <= PALM_CLEARANCE_M),
        "com_z_m": com[:, 2],
        "speed_m_s": speed,
    }


def _fingers_with_thumb(fingers: NDArray[np.float64], thumb: NDArray[np.float64]) -> NDArray[np.float64]:
    """A pose with the thumb channels of ``thumb`` and every other channel of ``fingers``."""
    out = np.array(fingers, dtype=np.float64)
    out[_THUMB_CHANNELS] = thumb[_THUMB_CHANNELS]
    return out


def _with_spread(angles: NDArray[np.float64], other: NDArray[np.float64]) -> NDArray[np.float64]:
    """``angles`` with the four fingers' spread channels of ``other``."""
    out = np.array(angles, dtype=np.float64)
    for channel in _SPREAD_CHANNELS:
        out[channel] = other[channel]
    return out


def _trailing_run(mask: NDArray[np.bool_]) -> int:
    """How many ticks at the end of ``mask`` are True."""
    mask = np.asarray(mask, dtype=bool)
    return len(mask) if mask.all() else int(np.argmin(mask[::-1]))


class PToQTask(Task):
    name = "p_to_q"
    title = "P-to-Q: screwdriver from the palm to a quadpod grasp"
    mounting = "palm_up"
    objects = ("screwdriver",)

    def build_scene(self, spec: Any, hand: RobotHand, mount: Mounting) -> None:
        add_screwdriver(spec, "screwdriver", START_M, quat_z_to(START_AXIS))

    def initial_q(self, hand: RobotHand) -> NDArray[np.float64]:
        from respilot.calibration.poses import load_pose_library

        return hand.clip(np.array(load_pose_library(hand=hand).pose("flat").robot_q_rad, dtype=np.float64))

    def script(self) -> OperatorScript:
        flat = pose("flat")
        up = pose("table_top")
        quadpod = pose("quadpod")
        thumb_on = _fingers_with_thumb(_with_spread(up, quadpod), quadpod)
        curl = _fingers_with_thumb(blend(_with_spread(up, quadpod), quadpod, 0.2), quadpod)
        curl[_INDEX_PIP], curl[_INDEX_DIP] = np.deg2rad(30.0), np.deg2rad(20.0)
        return OperatorScript.build(
            [
                (0.0, flat, "open"),
                (1.0, flat, "open"),
                (3.0, up, "fingers straight up: the screwdriver stands on its butt against them"),
                (1.5, thumb_on, "thumb to the handle, fingers spread as in the quadpod"),
                (1.5, thumb_on, "hold"),
                (2.0, curl, "tips toward the thumb, index curled toward the handle"),
                (2.0, curl, "hold"),
            ],
            [(7.5, "index"), (7.6, "middle"), (7.7, "ring")],
            notes="Fingers raised as a lever stand the screwdriver up; the thumb closes on it; the index, middle and "
            "ring constraints squeeze the handle top toward the thumb.",
        )

    def score(self, trace: TaskTrace) -> TaskScore:
        t = np.asarray(trace.t, dtype=np.float64)
        s = quadpod_state(trace)
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
        need = int(np.ceil(FINAL_HOLD_S / dt - 1e-9))
        if s["com_z_m"][-1] < PALM_FACE_Z_M:
            return TaskScore(0.0, None, "dropped: the screwdriver left the hand")
        held = s["quadpod"] & (s["speed_m_s"] < STILL_SPEED_M_S)
        touching = ", ".join(f for f, g in zip(CONTACT_TIPS, s["gaps_m"][-1], strict=True) if g <= CONTACT_TOLERANCE_M)
        if _trailing_run(held) < need:
            return TaskScore(0.0, None, f"no quadpod at the end (tips on it: {touching or 'none'})")
        success = held & (s["tilt_rad"] <= UPRIGHT_TOLERANCE_RAD) & ~s["palm_supports"]
        tilt_deg = float(np.rad2deg(s["tilt_rad"][-1]))
        run = _trailing_run(success)
        if run >= need:
            return TaskScore(1.0, float(t[len(t) - run]), f"quadpod, {tilt_deg:.0f} deg from upright, off the palm")
        run = _trailing_run(held)
        why = "the palm still supports it" if s["palm_supports"][-1] else f"tilted {tilt_deg:.0f} deg (tolerance 30)"
        return TaskScore(0.5, float(t[len(t) - run]), f"quadpod reached but {why}")


TASK = PToQTask()
