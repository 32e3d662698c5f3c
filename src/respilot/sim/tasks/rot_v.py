"""Rot V (the paper's task 2): turn a cube resting on the palm-up hand 90 deg about the vertical axis.

Where it sits in the data path: a task scene of the simulated hand (:mod:`respilot.sim.tasks`). Its
script is played by the synthetic operator into the glove source; the run goes through the full
retargeting pipeline and controller to the PD-driven MuJoCo hand; :meth:`RotVTask.score` reads the
recorded :class:`~respilot.sim.sink.TaskTrace`.

Scene. The hand is mounted ``palm_up`` (palm face at world z = 0.2111 m, fingers toward -x, thumb
side +y). The cube, shared with ``rot_h``, is a 5 cm wooden toy block (the size of common children's
building blocks and of the cubes used in in-hand reorientation work):

- size 50 x 50 x 50 mm; mass 0.075 kg: 125 cm^3 of beech or maple at about 600 kg/m^3 (dry hardwood
  600-700 kg/m^3, pine about 500), so a real block weighs 65-90 g;
- friction coefficient 0.4 (dry wood on plastic or metal, 0.3-0.5 in engineering tables). MuJoCo
  combines two geoms' friction by taking the larger, so the cube's contacts with the palm shell use the
  hand's link friction 0.5 and those with the rubber fingertips 1.0; the 0.4 matters only against
  surfaces less grippy than wood (none in this scene);
- it starts centred on the palm (x = 4.5 cm, the middle of the 9.5 cm palm box, y = 0), lying on a face.

Detector (:meth:`RotVTask.score`), from the cube's recorded pose:

- the yaw turned is the world-vertical component of the cube's angular velocity integrated over the run
  (tick by tick), so a cube turned 90 deg is told from one left alone although the two look the same
  (a cube has 90 deg symmetry); either direction counts;
- the tilt is the angle between world up and the cube axis that pointed up at the start;
- the cube rests on the palm when its centre is over the palm box (x 0-0.095 m, |y| <= 0.0565 m), no
  more than 1 cm above its resting height on the palm, and it moves slower than 2 cm/s and 0.3 rad/s;
- the final state is reached at the first tick from which, to the end of the run, the cube rests on the
  palm with ``|yaw| = 90 +- 20 deg`` (:data:`YAW_TOLERANCE_RAD`); that tick is the completion time;
- score 1 if the final state is reached and the tilt never exceeded 25 deg (:data:`TILT_TOLERANCE_RAD`);
  0.5 if the final state is reached but the cube was tilted further on the way (rotation about an
  unwanted axis); 0 if the cube left the palm or the yaw is not reached.

Script (:meth:`RotVTask.script`). Made by practice with Res-GP, the way an operator tries a task again
and again: a few hundred short trial runs over finger postures and thumb paths (from the Res-GP images
of the glove's thumb range), then the best two-stroke gait kept, checked on rendered frames and its
timing checked for robustness (it still scores with every step 10 % faster or slower). What it does:

1. the index and middle fingers curl over the cube's finger-side top edge (a fence that keeps it from
   drifting toward the wrist) and the ring finger curls beside its ring-side face; the thumb comes
   low from the index side (``thumb_index_side`` with the thumb spread and flexed further) and sweeps
   to the palm base (``thumb_palm_base`` with less CMC flexion), pushing the cube's thumb-side face at
   its finger end: the cube turns clockwise seen from above, about 55 deg for Res-GP;
2. the operator pinches the index finger toward the thumb (index pedal, 4.5-5.5 s) while the thumb
   finishes the stroke, holding the turned cube's corner, then takes the thumb back;
3. the ring finger re-curls (spread toward the cube, MCP less and PIP more flexed) while the fence
   relaxes: the ring tip, on the cube's ring-side face, drags it toward the fingers and the cube turns
   on to about 80 deg, square with the palm again;
4. the hand opens and the cube rests on the palm.

The index constraint is not what turns the cube (the same script without the pedal also turns it by
about 84 deg); it is used once, as the paper asks of runs with constraints. The script was not adjusted
for any baseline.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from respilot.hands.robot import RobotHand
from respilot.sim.hand_model import Mounting
from respilot.sim.script import OperatorScript, pose
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks.base import Task, TaskScore, add_box, add_free_body, quat_rotate

__all__ = [
    "CUBE_FRICTION",
    "CUBE_HALF_SIZE_M",
    "CUBE_MASS_KG",
    "CUBE_REST_Z_M",
    "TASK",
    "TILT_TOLERANCE_RAD",
    "YAW_TOLERANCE_RAD",
    "RotVTask",
    "add_cube",
    "cube_motion",
    "resting_on_palm",
]

CUBE_HALF_SIZE_M = 0.025
"""Half the cube's edge [m] (a 5 cm wooden block)."""
CUBE_MASS_KG = 0.075
"""The cube's mass [kg] (125 cm^3 of hardwood at about 600 kg/m^3)."""
CUBE_FRICTION = 0.4
"""Sliding friction coefficient of dry wood."""
PALM_FACE_Z_M = 0.2111
"""World height of the palm's collision face in the ``palm_up`` mounting [m]."""
CUBE_REST_Z_M = PALM_FACE_Z_M + CUBE_HALF_SIZE_M
"""The cube centre's height when it lies on the palm [m]."""
CUBE_START_M = (0.045, 0.0, CUBE_REST_Z_M + 0.0005)
"""Where the cube is dropped from (0.5 mm above the palm; it settles before the run) [m]."""
PALM_X_M = (0.0, 0.095)
PALM_Y_M = (-0.0565, 0.0565)
"""The palm box's footprint in the world [m] (finger bases at x = 0, wrist at x = 0.095)."""

REST_HEIGHT_TOLERANCE_M = 0.01
REST_SPEED_M_S = 0.02
REST_ANGULAR_SPEED_RAD_S = 0.3
REST_WINDOW_S = 0.1
"""Speeds are averaged over this window [s] when deciding whether the cube rests."""
YAW_TARGET_RAD = np.pi / 2
YAW_TOLERANCE_RAD = np.deg2rad(20.0)
TILT_TOLERANCE_RAD = np.deg2rad(25.0)


def add_cube(spec: Any, name: str = "cube", position_m: tuple[float, float, float] = CUBE_START_M) -> Any:
    """The wooden cube as a free body lying on the palm (and a light over the hand for videos)."""
    body = add_free_body(spec, name, position_m)
    add_box(body, (CUBE_HALF_SIZE_M,) * 3, mass_kg=CUBE_MASS_KG, friction=CUBE_FRICTION, rgba=(0.80, 0.62, 0.38, 1.0))
    spec.worldbody.add_light(pos=[0.05, -0.1, 0.6], dir=[0.0, 0.15, -1.0], diffuse=[0.8, 0.8, 0.8])
    return body


def _increments(quat_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
    """World-frame rotation vectors [rad] taking each tick's orientation to the next's, (T-1, 3)."""
    a, b = quat_wxyz[:-1], quat_wxyz[1:]
    aw, av = a[:, 0], -a[:, 1:]
    bw, bv = b[:, 0], b[:, 1:]
    w = bw * aw - np.sum(bv * av, axis=1)
    v = bw[:, None] * av + aw[:, None] * bv + np.cross(bv, av)
    sign = np.where(w < 0, -1.0, 1.0)
    w, v = w * sign, v * sign[:, None]
    norm = np.linalg.norm(v, axis=1)
    angle = 2.0 * np.arctan2(norm, w)
    return np.where(norm[:, None] > 1e-15, v * (angle / np.maximum(norm, 1e-15))[:, None], 0.0)


def cube_motion(t_s: ArrayLike, poses: ArrayLike) -> dict[str, NDArray[np.float64]]:
    """Per tick, from (T, 7) poses (position, quaternion wxyz):

    ``yaw_rad`` the rotation about world vertical so far (angular velocity integrated), ``tilt_rad`` the
    angle of the start-up cube axis from world up, ``speed_m_s`` and ``angular_speed_rad_s`` (finite
    differences, 0 at the first tick).
    """
    t = np.asarray(t_s, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    quat = poses[:, 3:7] / np.linalg.norm(poses[:, 3:7], axis=1, keepdims=True)
    start = quat[0].copy()
    start[1:] = -start[1:]
    body_up = quat_rotate(start, np.array([0.0, 0.0, 1.0]))
    up = quat_rotate(quat, np.broadcast_to(body_up, (len(quat), 3)))
    tilt = np.arccos(np.clip(up[:, 2], -1.0, 1.0))
    rotvec = _increments(quat)
    yaw = np.concatenate([[0.0], np.cumsum(rotvec[:, 2])])
    dt = np.maximum(np.diff(t), 1e-9)
    speed = np.concatenate([[0.0], np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1) / dt])
    angular = np.concatenate([[0.0], np.linalg.norm(rotvec, axis=1) / dt])
    return {"yaw_rad": yaw, "tilt_rad": tilt, "speed_m_s": speed, "angular_speed_rad_s": angular}


def _window_mean(values: NDArray[np.float64], t_s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Mean of ``values`` over the ticks in the last :data:`REST_WINDOW_S` up to each tick."""
    n = max(1, round(REST_WINDOW_S / float(np.median(np.diff(t_s))))) if len(t_s) > 1 else 1
    cumulative = np.concatenate([[0.0], np.cumsum(values)])
    index = np.arange(len(values))
    lo = np.maximum(index + 1 - n, 0)
    return (cumulative[index + 1] - cumulative[lo]) / (index + 1 - lo)


def resting_on_palm(t_s: ArrayLike, poses: ArrayLike) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Per tick: (the cube's centre is over the palm at resting height, and it also is at rest)."""
    t = np.asarray(t_s, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    motion = cube_motion(t, poses)
    x, y, z = poses[:, 0], poses[:, 1], poses[:, 2]
    on_palm = (
        (x >= PALM_X_M[0])
        & (x <= PALM_X_M[1])
        & (y >= PALM_Y_M[0])
        & (y <= PALM_Y_M[1])
        & (z <= CUBE_REST_Z_M + REST_HEIGHT_TOLERANCE_M)
        & (z >= CUBE_REST_Z_M - REST_HEIGHT_TOLERANCE_M)
    )
    slow = (_window_mean(motion["speed_m_s"], t) < REST_SPEED_M_S) & (
        _window_mean(motion["angular_speed_rad_s"], t) < REST_ANGULAR_SPEED_RAD_S
    )
    return on_palm, on_palm & slow


def first_lasting(condition: NDArray[np.bool_]) -> int | None:
    """The first index from which ``condition`` holds to the end, or None when it does not hold at the end."""
    if len(condition) == 0 or not condition[-1]:
        return None
    false = np.flatnonzero(~condition)
    return int(false[-1] + 1) if len(false) else 0


class RotVTask(Task):
    """The cube on the palm, turned 90 deg about the vertical (see the module docstring)."""

    name = "rot_v"
    title = "Rot V: turn the cube on the palm 90 deg about the vertical axis"
    mounting = "palm_up"
    objects = ("cube",)
    settle_s = 0.5

    def build_scene(self, spec: Any, hand: RobotHand, mount: Mounting) -> None:
        add_cube(spec)

    def script(self) -> OperatorScript:
        fence = {
            "index_mcp_flex": 51.0,
            "index_pip_flex": 90.0,
            "index_dip_flex": 60.0,
            "middle_mcp_flex": 51.0,
            "middle_pip_flex": 90.0,
            "middle_dip_flex": 60.0,
        }
        ring_beside = {"ring_mcp_spread": -10.0, "ring_mcp_flex": 79.0, "ring_pip_flex": 66.0, "ring_dip_flex": 63.0}
        first = {**fence, **ring_beside}
        relaxed = {**fence, "index_mcp_flex": 39.0, "middle_mcp_flex": 39.0}
        ring_drag = {"ring_mcp_spread": 4.0, "ring_mcp_flex": 54.0, "ring_pip_flex": 95.0, "ring_dip_flex": 59.0}
        second = {**relaxed, **ring_drag}
        # the thumb low at the cube's thumb-side face (finger end), then swept to the palm base
        meet = pose("thumb_index_side", thumb_cmc_spread=-15.0, thumb_mcp_flex=65.0, thumb_ip_flex=80.0, **first)
        swept = pose("thumb_palm_base", thumb_cmc_flex=5.0, **first)
        return OperatorScript.build(
            [
                (0.0, pose("flat"), "open hand"),
                (1.0, pose("thumb_out", **first), "fence over the cube's finger-side edge, ring finger beside it"),
                (1.0, meet, "thumb low at the cube's thumb-side face"),
                (2.0, swept, "thumb sweeps to the palm base: the cube turns about 55 deg"),
                (0.5, swept, "hold (index pinched toward the thumb)"),
                (1.0, pose("thumb_out", **first), "thumb back"),
                (1.0, pose("thumb_out", **second), "ring finger re-curls and drags the cube on to about 80 deg"),
                (1.0, pose("thumb_out", **second), "hold"),
                (1.5, pose("thumb_out"), "open the hand"),
            ],
            [(4.5, "index"), (5.5, "index")],
            notes=(
                "Index and middle fingers curled over the cube's finger-side edge as a fence, ring finger beside it; the "
                "thumb sweeps from the index side to the palm base pushing the cube's thumb-side face (about 55 deg), the "
                "index constraint (pedal) holds the turned corner at the end of the stroke; then the ring finger re-curls "
                "and drags the cube on to about 80 deg."
            ),
            tail_s=1.5,
        )

    def score(self, trace: TaskTrace) -> TaskScore:
        t = np.asarray(trace.t, dtype=np.float64)
        poses = np.asarray(trace.object_pose["cube"], dtype=np.float64)
        if len(t) < 2:
            return TaskScore(0.0, None, "the run is too short to score")
        motion = cube_motion(t, poses)
        on_palm, resting = resting_on_palm(t, poses)
        yaw_deg = float(np.rad2deg(motion["yaw_rad"][-1]))
        if not on_palm[-1]:
            x, y, z = poses[-1, :3]
            return TaskScore(0.0, None, f"the cube is not on the palm at the end (centre at {x:.3f}, {y:.3f}, {z:.3f} m)")
        yawed = np.abs(np.abs(motion["yaw_rad"]) - YAW_TARGET_RAD) <= YAW_TOLERANCE_RAD
        done = first_lasting(resting & yawed)
        if done is None:
            return TaskScore(0.0, None, f"the cube turned {yaw_deg:.0f} deg about the vertical (needs 90 +- 20 deg, at rest)")
        tilt_deg = float(np.rad2deg(np.max(motion["tilt_rad"])))
        if tilt_deg > np.rad2deg(TILT_TOLERANCE_RAD):
            return TaskScore(
                0.5, float(t[done]), f"turned {yaw_deg:.0f} deg but tilted up to {tilt_deg:.0f} deg on the way (tolerance 25)"
            )
        return TaskScore(1.0, float(t[done]), f"turned {yaw_deg:.0f} deg about the vertical, tilt at most {tilt_deg:.0f} deg")


TASK = RotVTask()
