"""Rot H (the paper's task 1): lift the cube off the palm-up hand, turn it 180 deg about a horizontal axis, put it back.

Where it sits in the data path: a task scene of the simulated hand (:mod:`respilot.sim.tasks`). Its
script is played by the synthetic operator into the glove source; the run goes through the full
retargeting pipeline and controller to the PD-driven MuJoCo hand; :meth:`RotHTask.score` reads the
recorded :class:`~respilot.sim.sink.TaskTrace`.

Scene. The same as ``rot_v`` (:mod:`respilot.sim.tasks.rot_v`): the hand mounted ``palm_up`` and a 5 cm
wooden cube of 0.075 kg, friction 0.4 (contacts use the larger friction of the pair: 0.5 on the palm
shell, 1.0 on the rubber fingertips), lying centred on the palm.

Detector (:meth:`RotHTask.score`), from the cube's recorded pose:

- flipped: the cube axis that pointed up at the start points down at the end, within 30 deg
  (:data:`FLIP_TOLERANCE_RAD`); any 180 deg turn about a horizontal axis does this;
- unwanted rotation: the rotation about world vertical, the vertical component of the cube's angular
  velocity integrated over the run (:func:`~respilot.sim.tasks.rot_v.cube_motion`), must stay within
  30 deg (:data:`YAW_TOLERANCE_RAD`) at the end;
- the cube rests on the palm as in ``rot_v`` (centre over the palm box, at resting height within 1 cm,
  slower than 2 cm/s and 0.3 rad/s);
- the final state is reached at the first tick from which, to the end, the cube rests on the palm
  flipped; that tick is the completion time. Score 1 if the unwanted rotation is within tolerance, 0.5
  if it is not, 0 if the cube left the palm or is not flipped. The detector does not insist that the
  cube was lifted clear of the palm (a cube tumbled over twice also ends flipped); the reason says
  whether it was (lowest corner more than 5 mm above the palm at some tick).

Script (:meth:`RotHTask.script`). Made by trial with Res-GP, watching rendered frames and the cube's
pose: the ring finger curls beside the cube and the thumb comes against the cube's thumb-side face; the
ring finger's constraint (pedal) squeezes the cube between the ring tip and the thumb (a pinch across
the cube); the operator raises the thumb to lift the cube off the palm and curls the middle finger
against the cube's finger-side face below the pinch to turn it about the pinch axis, then lowers it and
lets go (pedal again). What it does with Res-GP: the pinch holds the cube tipped about 60 deg on its
ring-side edge rather than lifting it, the middle finger does not reach it, and on release the cube
falls onto its side (turned 90 deg, score 0). The script was not adjusted for any baseline.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from respilot.hands.robot import RobotHand
from respilot.sim.hand_model import Mounting
from respilot.sim.script import OperatorScript, blend, pose
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks.base import Task, TaskScore, quat_rotate
from respilot.sim.tasks.rot_v import CUBE_HALF_SIZE_M, PALM_FACE_Z_M, add_cube, cube_motion, first_lasting, resting_on_palm

__all__ = ["FLIP_TOLERANCE_RAD", "LIFT_CLEARANCE_M", "TASK", "YAW_TOLERANCE_RAD", "RotHTask", "lowest_corner_z_m"]

FLIP_TOLERANCE_RAD = np.deg2rad(30.0)
YAW_TOLERANCE_RAD = np.deg2rad(30.0)
LIFT_CLEARANCE_M = 0.005
"""The cube counts as lifted when its lowest corner is this far above the palm face [m]."""

_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64) * CUBE_HALF_SIZE_M


def lowest_corner_z_m(poses: Any) -> Any:
    """Per tick, the world height of the cube's lowest corner [m]."""
    poses = np.asarray(poses, dtype=np.float64)
    quat = poses[:, None, 3:7] / np.linalg.norm(poses[:, None, 3:7], axis=2, keepdims=True)
    corners = quat_rotate(np.broadcast_to(quat, (len(poses), 8, 4)), np.broadcast_to(_CORNERS, (len(poses), 8, 3)))
    return np.min(corners[:, :, 2], axis=1) + poses[:, 2]


class RotHTask(Task):
    """The cube lifted, turned over and put back on the palm (see the module docstring)."""

    name = "rot_h"
    title = "Rot H: lift the cube, turn it 180 deg about a horizontal axis, put it back on the palm"
    mounting = "palm_up"
    objects = ("cube",)
    settle_s = 0.5

    def build_scene(self, spec: Any, hand: RobotHand, mount: Mounting) -> None:
        add_cube(spec)

    def script(self) -> OperatorScript:
        ring_ready = {"ring_mcp_spread": 20.0, "ring_mcp_flex": 45.0, "ring_pip_flex": 60.0, "ring_dip_flex": 30.0}
        ring_side = {"ring_mcp_spread": 20.0, "ring_mcp_flex": 75.0, "ring_pip_flex": 85.0, "ring_dip_flex": 45.0}
        middle_curl = {"middle_mcp_flex": 80.0, "middle_pip_flex": 95.0, "middle_dip_flex": 60.0}
        beside = pose("thumb_index_side", **ring_side)
        against = blend(beside, pose("thumb_palm_base", **ring_side), 0.45)
        raised = blend(against, pose("thumb_up", **ring_side), 0.35)
        turned = blend(against, pose("thumb_up", **ring_side, **middle_curl), 0.35)
        return OperatorScript.build(
            [
                (0.0, pose("flat"), "open hand"),
                (1.0, pose("thumb_out", **ring_ready), "thumb out, ring finger ready"),
                (1.0, pose("thumb_index_side", **ring_ready), "thumb low beside the cube"),
                (1.5, beside, "ring finger beside the cube"),
                (1.0, against, "thumb against the cube's side"),
                (1.0, against, "pinch on (pedal)"),
                (1.5, raised, "lift"),
                (2.0, turned, "middle finger turns the cube about the pinch"),
                (1.5, against, "lower"),
                (1.0, pose("thumb_out", **ring_ready), "let go"),
            ],
            [(5.0, "ring"), (11.5, "ring")],
            notes=(
                "Thumb-ring pinch across the cube (the ring finger's constraint), lifted by raising the thumb, "
                "turned about the pinch axis by the middle finger, lowered and released."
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
        lifted = bool(np.any(lowest_corner_z_m(poses) > PALM_FACE_Z_M + LIFT_CLEARANCE_M))
        how = "lifted clear of the palm" if lifted else "never lifted clear of the palm"
        if not on_palm[-1]:
            x, y, z = poses[-1, :3]
            return TaskScore(0.0, None, f"the cube is not on the palm at the end (centre at {x:.3f}, {y:.3f}, {z:.3f} m)")
        flip_deg = np.rad2deg(motion["tilt_rad"])
        flipped = flip_deg >= 180.0 - np.rad2deg(FLIP_TOLERANCE_RAD)
        done = first_lasting(resting & flipped)
        if done is None:
            return TaskScore(
                0.0, None, f"the cube's start-up face is tilted {flip_deg[-1]:.0f} deg at the end (needs 150-180, at rest); {how}"
            )
        yaw_deg = float(np.rad2deg(motion["yaw_rad"][-1]))
        turned = f"turned over ({flip_deg[-1]:.0f} deg) and {yaw_deg:.0f} deg about the vertical"
        if abs(yaw_deg) > np.rad2deg(YAW_TOLERANCE_RAD):
            return TaskScore(0.5, float(t[done]), f"{turned}, more than the 30 deg tolerated; {how}")
        return TaskScore(1.0, float(t[done]), f"{turned}; {how}")


TASK = RotHTask()
