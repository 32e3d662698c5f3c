"""Pivot (the paper's task 6): loosen a four-finger grasp until the screwdriver swings round to point down.

Where it sits in the data path: a task scene of the simulated hand (:mod:`respilot.sim.tasks`). Its
script is played by the synthetic operator into the glove source; the run goes through the full
retargeting pipeline, the constraint projection and the controller to the PD-driven MuJoCo hand;
:meth:`PivotTask.score` reads the recorded :class:`~respilot.sim.sink.TaskTrace`.

Scene. The hand is mounted ``palm_down`` (palm face at world z = 0.1189 m, fingers toward +x, thumb
side +y) with nothing under it: a screwdriver swinging round to point down needs about 15 cm below the
grasp, more than the mounting leaves above a table top at z = 0, and a support under a horizontal
screwdriver is in the way of its swing (it rotates down through the space it lay in). So the run starts
with the screwdriver already held horizontally, as the paper's operator holds it before loosening:

- the screwdriver is the one P-to-Q uses (:func:`~respilot.sim.tasks.screwdriver.add_screwdriver`: a 100 mm
  hexagonal handle, 30 mm across corners and 26 mm across flats, 60 g; a 6 mm x 100 mm steel shaft, 22 g;
  82 g in all; friction 0.5 for the handle and 0.4 for the shaft, the fingertips' 1.0 on contact),
  lying along world -y (shaft toward the ring side), its axis at x = 15 mm, z = 35 mm, the butt at
  y = 55 mm, so the centre of mass is 42 mm along the handle from the thumb;
- the start configuration (:data:`START_Q_DEG`) holds it: solved from the hand's kinematics for the thumb
  tip on the handle's -x flat at y = 20 mm and the index, middle and ring tips on its +x flat at y = 35,
  10 and -15 mm, each tip sphere 8 mm into the handle. The set points lie inside the object, as when an
  operator holds it: in the first ticks the contacts push the fingers back and the PD presses with about
  0.2 N m per joint. It is near the hand's ``power_cylinder`` posture (within 7 deg per joint, but the
  ring spread 18 deg toward the middle finger and the thumb's third joint 15 deg more flexed). The held
  screwdriver creeps (about 4 mm/s and 0.06 rad/s: MuJoCo's soft friction under the weight's 35 mN m
  torque about the grasp) until the operator squeezes.

Detector (:meth:`PivotTask.score`), from the screwdriver's pose and the fingertip positions:

- pointing down: the axis (handle to tip) within 25 deg of world down (:data:`DOWN_TOLERANCE_RAD`);
- held: the thumb and at least one other fingertip within 3 mm of the screwdriver
  (:data:`~respilot.sim.tasks.screwdriver.CONTACT_TOLERANCE_M`), and its centre of mass slower than 2 cm/s;
- the final state is reached at the first tick from which, to the end of the run (and at least the last
  1 s), the screwdriver points down and is held; that tick is the completion time;
- score 1 if the final state is reached and the pivot was controlled; 0.5 if it is reached but the pivot
  was not: the axis turned faster than 5 rad/s (:data:`MAX_PIVOT_SPEED_RAD_S`, over 30 ms) at any time
  -- a screwdriver let go and swinging freely about a pinch 35 mm from its butt reaches about 13 rad/s
  -- or the grasp slid more than 25 mm along it (:data:`MAX_SLIP_M`, the thumb's position along the axis,
  start vs end), or the thumb lost it on the way (the screwdriver slipped and was caught);
- 0 when it is not held at the end (dropped) or does not end pointing down.

Script (:meth:`PivotTask.script`). Made the way an operator practises it, with Res-GP, watching rendered
frames and the screwdriver's angle: the operator holds the handle with the thumb and three fingertips
(``power_cylinder``, the 7 cm bottle grasp, three quarters of the way to ``quadpod``: tips 21, 19 and
26 mm from the thumb, as the robot's hold the 26 mm handle), with the index, middle and ring constraints
on from the start (pedals at 0 s: all three tips pulled toward the thumb, a firm four-finger grasp),
relaxes the ring and then the middle finger to the bottle grasp's curl and lets their constraints go
(2.5 and 2.7 s) so that only the thumb-index pinch holds it, watches it swing down about the pinch in
about 3 s, and at 6.5 s closes the middle finger on the hanging handle again (pedal). Until the pinch
intent was tried on it the operator held ``power_cylinder`` itself throughout (55-67 mm tip gaps, not a
pinch), leaning on the pedals for the squeeze; the grasp was closed onto the handle then (the pedal run
still scores 1). The script was not adjusted for any baseline.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.glove import GLOVE_CHANNELS
from respilot.hands.robot import RobotHand
from respilot.sim.hand_model import Mounting
from respilot.sim.script import OperatorScript, blend, pose
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks.base import Task, TaskScore
from respilot.sim.tasks.screwdriver import (
    CONTACT_TOLERANCE_M,
    HANDLE_LENGTH_M,
    add_screwdriver,
    quat_z_to,
    screwdriver_axis,
    screwdriver_com_m,
    tip_gaps_m,
)

__all__ = [
    "DOWN_TOLERANCE_RAD",
    "FINAL_HOLD_S",
    "MAX_PIVOT_SPEED_RAD_S",
    "MAX_SLIP_M",
    "START_M",
    "START_Q_DEG",
    "TASK",
    "PivotTask",
    "pivot_motion",
]

START_Q_DEG = (-6.8, 45.0, 50.2, 38.6, 6.0, 45.4, 50.7, 38.8, 18.2, 49.7, 45.4, 34.4, 74.9, 21.2, 44.8, 25.2)
"""The hand's start configuration [deg, hand joint order]: the four tips pressing the horizontal handle."""
START_M = (0.015, 0.055 - HANDLE_LENGTH_M, 0.035)
"""The screwdriver's handle-shaft junction at the start [m]; the axis points along world -y."""
START_AXIS = np.array([0.0, -1.0, 0.0])

DOWN_TOLERANCE_RAD = np.deg2rad(25.0)
MAX_PIVOT_SPEED_RAD_S = 5.0
PIVOT_SPEED_WINDOW_S = 0.03
MAX_SLIP_M = 0.025
HELD_MAX_SPEED_M_S = 0.02
FINAL_HOLD_S = 1.0
LOST_GRIP_S = 0.1
"""The thumb off the screwdriver this long on the way counts as having lost it [s]."""


def pivot_motion(trace: TaskTrace) -> dict[str, NDArray[Any]]:
    """Per tick: the angle from world down [rad], the axis's turning speed [rad/s], the centre of mass's speed
    [m/s], whether it is held, the thumb tip's position along the axis [m] and the four tip gaps [m]."""
    poses = np.asarray(trace.object_pose["screwdriver"])
    t = np.asarray(trace.t)
    axis = screwdriver_axis(poses)
    down = np.arccos(np.clip(-axis[:, 2], -1.0, 1.0))
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    lag = max(1, round(PIVOT_SPEED_WINDOW_S / dt))
    turn = np.zeros(len(t))
    if len(t) > lag:
        cos = np.clip(np.sum(axis[lag:] * axis[:-lag], axis=1), -1.0, 1.0)
        turn[lag:] = np.arccos(cos) / (lag * dt)
    com = screwdriver_com_m(poses)
    speed = np.zeros(len(t))
    if len(t) > 1:
        speed[1:] = np.linalg.norm(np.diff(com, axis=0), axis=1) / np.diff(t)
    gaps = tip_gaps_m(poses, trace.fingertips_world)
    touching = gaps <= CONTACT_TOLERANCE_M
    held = touching[:, 0] & touching[:, 1:].any(axis=1)
    thumb = np.asarray(trace.fingertips_world)[:, 2]
    thumb_along = np.sum((thumb - poses[:, :3]) * axis, axis=1)
    return {"down_rad": down, "turn_rad_s": turn, "speed_m_s": speed, "held": held, "thumb_along_m": thumb_along, "gaps_m": gaps}


class PivotTask(Task):
    name = "pivot"
    title = "Pivot: loosen a four-finger grasp until the screwdriver points down"
    mounting = "palm_down"
    objects = ("screwdriver",)

    def build_scene(self, spec: Any, hand: RobotHand, mount: Mounting) -> None:
        add_screwdriver(spec, "screwdriver", START_M, quat_z_to(START_AXIS))

    def initial_q(self, hand: RobotHand) -> NDArray[np.float64]:
        return hand.clip(np.deg2rad(np.array(START_Q_DEG, dtype=np.float64)))

    def script(self) -> OperatorScript:
        bottle = pose("power_cylinder")
        grasp = blend(bottle, pose("quadpod"), 0.75)  # the tips closed on the 26 mm handle (21, 19, 26 mm from the thumb)

        def relaxed(*fingers: str) -> NDArray[np.float64]:
            """The grasp with these fingers back in the bottle grasp's curl (off the handle)."""
            angles = grasp.copy()
            for finger in fingers:
                index = [i for i, name in enumerate(GLOVE_CHANNELS) if name.startswith(f"{finger}_")]
                angles[index] = bottle[index]
            return angles

        return OperatorScript.build(
            [
                (0.0, grasp, "hold the screwdriver with the thumb and three fingertips"),
                (2.25, grasp, "hold"),
                (0.4, relaxed("ring"), "ring lets go"),
                (0.25, relaxed("ring", "middle"), "middle lets go: it swings down about the thumb-index pinch"),
                (3.4, relaxed("ring", "middle"), "swinging"),
                (0.4, relaxed("ring"), "middle closed on the hanging handle again"),
                (2.8, relaxed("ring"), "hold"),
            ],
            [(0.0, "index"), (0.0, "middle"), (0.0, "ring"), (2.5, "ring"), (2.7, "middle"), (6.5, "middle")],
            notes="Held by the thumb and three fingertips with constraints on index, middle and ring; ring and middle "
            "relaxed and released so the screwdriver pivots about the thumb-index pinch; the middle closed on it again "
            "once it hangs down.",
        )

    def score(self, trace: TaskTrace) -> TaskScore:
        t = np.asarray(trace.t)
        m = pivot_motion(trace)
        final = (m["down_rad"] <= DOWN_TOLERANCE_RAD) & m["held"] & (m["speed_m_s"] < HELD_MAX_SPEED_M_S)
        end_deg = float(np.rad2deg(m["down_rad"][-1]))
        if not m["held"][-1]:
            return TaskScore(0.0, None, f"dropped: not held at the end ({end_deg:.0f} deg from down)")
        if not final[-1]:
            return TaskScore(0.0, None, f"held at the end but {end_deg:.0f} deg from down (tolerance 25 deg) or still moving")
        start = len(t) - int(np.argmin(final[::-1])) if not final.all() else 0
        if t[-1] - t[start] < FINAL_HOLD_S - 1e-9:
            return TaskScore(0.0, None, f"pointing down and held only for the last {t[-1] - t[start]:.2f} s")
        time_s = float(t[start])
        peak = float(m["turn_rad_s"].max())
        slip = abs(float(np.median(m["thumb_along_m"][-30:]) - np.median(m["thumb_along_m"][:30])))
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
        lost = _longest_run(m["gaps_m"][:, 0] > CONTACT_TOLERANCE_M) * dt
        if peak > MAX_PIVOT_SPEED_RAD_S:
            return TaskScore(0.5, time_s, f"points down and held, but it swung at {peak:.1f} rad/s (uncontrolled, limit 5)")
        if slip > MAX_SLIP_M:
            return TaskScore(0.5, time_s, f"points down and held, but the grasp slid {1000 * slip:.0f} mm along it (limit 25)")
        if lost >= LOST_GRIP_S:
            return TaskScore(0.5, time_s, f"points down and held, but the thumb lost it for {lost:.2f} s on the way")
        return TaskScore(1.0, time_s, f"points down ({end_deg:.0f} deg), held; pivot at up to {peak:.1f} rad/s")


def _longest_run(mask: NDArray[np.bool_]) -> int:
    """The longest run of True in ``mask`` [ticks]."""
    best = run = 0
    for value in np.asarray(mask, dtype=bool):
        run = run + 1 if value else 0
        best = max(best, run)
    return best


TASK = PivotTask()
