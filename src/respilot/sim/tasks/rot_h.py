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

Script (:meth:`RotHTask.script`). Made by practice with Res-GP: trial runs over the ring finger's
posture, the lift, the middle finger's push and the timing, watching rendered frames, then the most
repeatable variant kept (rounded poses; it does the same with every step 10 % faster). What it does is
half of the task:

1. the ring finger curls beside the cube's ring-side face and the thumb comes low from the index side
   against its thumb-side face; the ring finger's constraint (pedal at 2.3 s) squeezes the cube between
   the ring tip and the thumb, a pinch across the cube's finger-side upper part;
2. the thumb rises toward ``thumb_up`` and the ring finger flexes further: the pinch lifts the cube
   clear of the palm (its lowest corner about 3 cm up);
3. the middle finger curls under the hanging cube and pushes its lower finger-side edge toward the
   wrist: the held cube tilts 30-40 deg;
4. the hand lowers, the pedal releases the pinch (8.95 s) and the hand opens. The script was practised
   with a base that solved eq. 1 as written: there the ring abduction jumped to its mirrored optimum at
   the release, and that jump tipped the cube over onto its ring-side face (turned 90 deg about a
   horizontal axis). respilot's HKVM base no longer jumps (continuity), and the cube is put back nearly
   upright (tilted about 8 deg). It scores 0 either way.

Repeating the half-step does not finish the flip: the cube now lies toward the wrist, where the thumb
(which reaches at most about 5 cm from the finger bases at the cube's height) and the curled fingers
cannot pinch or push it; practice runs that re-grasped it there, dragged it back with fingertips on its
top, or tipped it over its finger-side edge left it on its side or dropped it off the palm. Res-GP
scores 0. The script was not adjusted for any baseline.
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
        ring_beside = {"ring_mcp_spread": 11.0, "ring_mcp_flex": 59.0, "ring_pip_flex": 98.0, "ring_dip_flex": 80.0}
        ring_raised = {**ring_beside, "ring_mcp_flex": 81.0}
        middle_ready = {"middle_mcp_spread": 20.0, "middle_mcp_flex": 36.0, "middle_pip_flex": 100.0, "middle_dip_flex": 61.0}
        middle_push = {"middle_mcp_spread": 2.0, "middle_mcp_flex": 55.2, "middle_pip_flex": 100.0, "middle_dip_flex": 45.6}

        def thumb_low(**fingers: float) -> Any:
            """The thumb low at the cube's thumb-side face, from the index side."""
            return pose("thumb_index_side", thumb_cmc_spread=-15.0, thumb_mcp_flex=65.0, thumb_ip_flex=80.0, **fingers)

        def thumb_raised(**fingers: float) -> Any:
            return blend(thumb_low(**fingers), pose("thumb_up", **fingers), 0.65)

        lowered = thumb_low(**ring_beside, **middle_push)
        return OperatorScript.build(
            [
                (0.0, pose("flat"), "open hand"),
                (1.0, pose("thumb_out", **ring_beside), "ring finger beside the cube"),
                (1.0, thumb_low(**ring_beside), "thumb against the cube's thumb-side face"),
                (1.0, thumb_low(**ring_beside), "pinch (ring pedal)"),
                (1.5, thumb_raised(**ring_raised), "lift the cube clear of the palm"),
                (1.0, thumb_raised(**ring_raised, **middle_ready), "middle finger under the cube"),
                (0.8, thumb_raised(**ring_raised, **middle_push), "middle finger pushes the lower edge: the cube tilts"),
                (1.95, lowered, "lower"),
                (0.7, lowered, "hold; release the pinch (pedal)"),
                (0.8, pose("flat"), "open the hand: the cube falls onto its ring-side face"),
                (0.5, pose("flat"), "open"),
            ],
            [(2.3, "ring"), (8.95, "ring")],
            notes=(
                "Thumb-ring pinch across the cube (the ring finger's constraint), lifted by raising the thumb and the ring "
                "finger, tilted in the pinch by the middle finger pushing its lower edge, lowered and released: the cube "
                "falls onto its side, half of the flip."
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
