"""Task 4, Wrench: pinch a wrench lying on a table, lift it, then change to a power grasp.

Where it sits in the data path: a task scene for :func:`respilot.sim.run.run_task`. It adds a table and a
wrench to the palm-down hand's MuJoCo spec, gives the scripted operator's keyframes and pedal presses (the
glove side of the loop) and scores the :class:`~respilot.sim.sink.TaskTrace` the simulated hand recorded.

Scene. ``palm_down`` mounting: palm face at world z = 0.1189 m, fingers toward +x, thumb toward +y. There is
no arm, so the hand never moves: the table top (:data:`TABLE_TOP_Z_M`, 22 mm above the world origin, 97 mm
below the palm face) lies where the thumb and middle fingertips (12 mm spheres) rest on it when they pinch
under the middle of the palm, so the whole task is done by the fingers, as in the paper.

The wrench is a 1/4-inch-drive socket ratchet, a rigid body of two primitives (estimates from catalogue
ratchets of this size, 140-155 mm long, 90-130 g):

- handle: a round grip, capsule of radius 7 mm (14 mm diameter) and 105 mm between the cap centres, 50 g;
- head: a cylinder 27 mm across and 15 mm thick (ratchet mechanism and drive square), 55 g;
- overall 144 mm, 105 g, lying flat with handle and head on the table;
- friction 0.4 for chrome-plated steel on the table's laminate (dry steel-on-plastic/wood 0.3-0.5), table 0.4;
  MuJoCo takes the larger coefficient of a pair, so against the rubber fingertips (1.0) and links (0.5) the
  hand's value applies.

Why not the flat 10 mm combination spanner (handle 12 x 4 mm, 40 g) the task is often shown with: measured
here, rigid 12 mm tip spheres cannot side-pinch a flat bar lying on a table. A sphere resting on the table
touches a 4 mm bar at its top corner with the contact normal 42 deg below horizontal (still 20-30 deg for a
9 mm bar): the squeeze of the fingertip constraint drives the tips up over the bar instead of lifting it, at
every approach tried (far, half and near pinches with the index, the middle pinch, and a robot-space vertical
lift commanded directly). Human fingertips pinch a spanner by deforming around its edge, which rigid spheres
cannot do. A round 14 mm grip is touched 17 deg below horizontal, inside the friction cone, so the pinch lifts.

It lies across the hand (long axis along world y, head toward -y) with its centre of mass between the
thumb and middle fingertips (:data:`PINCH_XY_M`), so a two-finger pinch does not tip it.

Detector (from the trace: the wrench's pose, the fingertips and the joint angles; tolerances are the
constants below). Clearance = height of the wrench's lowest point (capsule ends minus radius, points on the
head's rims) above the table top. Final window = the last :data:`FINAL_WINDOW_S` of the run.

- *lifted*: clearance >= :data:`LIFT_CLEARANCE_M` (30 mm).
- *power grasp* at a tick: at least :data:`MIN_WRAPPED_FINGERS` of index/middle/ring are wrapped (curled,
  MCP+PIP+DIP >= :data:`WRAP_FLEXION_RAD`, with the tip centre within :data:`NEAR_M` of the handle's axis:
  touching is 19 mm) and at least three members touch it, counting the thumb (tip within :data:`NEAR_M`), each
  wrapped finger, and the palm (handle's top within :data:`PALM_NEAR_M` of the palm face).
- *held*: over the final window the wrench moves less than :data:`HELD_MOTION_M` and never touches the table
  (clearance > :data:`TABLE_TOUCH_M`).
- 1: held, lifted and in a power grasp over the whole final window; time = the first tick from which it stays
  lifted in a power grasp to the end.
- 0.5: lifted at some point, and at the end either held but not in a power grasp at 30 mm (a pinch, or hanging
  low), or in a power grasp but touching the table; time = the first lifted tick.
- 0: never lifted, or dropped (neither held nor grasped at the end).

Script (authored against Res-GP, watching rendered frames, the fingertips and the wrench's pose): the middle
finger comes down beside the handle's far side while the thumb waits above; the thumb comes down on the near
side; the operator squeezes the handle between them (:data:`~.wrench_script.SQUEEZE_DEG`, 1.5 s) and the middle pedal turns the
thumb-middle constraint on (the 1 cm set point lies inside the grip, so the PD squeezes); the operator lifts the
pinch straight up in seven steps to under the palm, still squeezing (the lift poses were practised on the Res-GP
hand until both tips rose level, see :data:`~.wrench_script.LIFT_POSES_DEG`); index and ring curl round the handle, the pedal is
released and the middle curls too: a four-finger power grasp.

The squeeze is what a person pinching the handle does with their own fingers, and what pinch intent reads
(``resgp_intent`` plays the script without the pedal presses): without it the scripted hand's middle fingertip
stayed 67 mm from the thumb's while the pedal did the squeezing, which no hand-based intent can see. With it
the operator's tips come to 34 mm apart (33-39 mm during the lift: the 14 mm grip plus two finger pads), and the
intent engages at 6.1 s, 0.3 s after the pedal would. It was practised with both
runs: the middle curled 26, 28 or 30 deg further at its knuckle and 10 deg at its last joint, held 1.5 s, scores 1
with the pedals and with intent (28 is used); 26 deg at the knuckle alone too, 30 alone drops the pedal run to 0.5
(the wrench touches the table at the end). Held 1.0 s, 20 and 25 deg left the intent engaging after the lift had
begun (it engages as the gap crosses the close threshold, 38 mm for the default operator): never lifted.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.poses import load_pose_library
from respilot.hands.robot import RobotHand
from respilot.sim.hand_model import Mounting
from respilot.sim.script import OperatorScript
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks.base import Task, TaskScore, add_box, add_free_body, quat_rotate
from respilot.sim.tasks.wrench_script import wrench_script

__all__ = ["TASK", "WrenchTask", "clearance_m", "power_grasp"]

TABLE_TOP_Z_M = 0.022
TABLE_HALF_SIZE_M = (0.12, 0.15, 0.009)
TABLE_CENTRE_XY_M = (0.0, 0.0)
TABLE_FRICTION = 0.4

HANDLE_RADIUS_M = 0.007
HANDLE_HALF_LENGTH_M = 0.0525
HEAD_RADIUS_M = 0.0135
HEAD_HALF_HEIGHT_M = 0.0075
HEAD_OFFSET_M = HANDLE_HALF_LENGTH_M + HEAD_RADIUS_M
"""Head centre along the wrench's axis from the handle's centre [m] (the body origin)."""
HEAD_RAISE_M = HEAD_HALF_HEIGHT_M - HANDLE_RADIUS_M
"""Head centre above the handle's axis [m] (both rest on the table)."""
HANDLE_MASS_KG = 0.050
HEAD_MASS_KG = 0.055
WRENCH_FRICTION = 0.4
WRENCH_YAW_RAD = float(np.deg2rad(-90.0))
COM_OFFSET_M = HEAD_MASS_KG * HEAD_OFFSET_M / (HANDLE_MASS_KG + HEAD_MASS_KG)
PINCH_XY_M = (-0.0145, 0.0)
"""Where the wrench's centre of mass lies at rest: between the thumb and middle tips of the pinch."""
WRENCH_POSITION_M = (
    PINCH_XY_M[0] - COM_OFFSET_M * float(np.cos(WRENCH_YAW_RAD)),
    PINCH_XY_M[1] - COM_OFFSET_M * float(np.sin(WRENCH_YAW_RAD)),
    TABLE_TOP_Z_M + HANDLE_RADIUS_M,
)
"""The handle's centre at rest (the body origin; the body's x axis runs from the handle to the head)."""

LIFT_CLEARANCE_M = 0.03
TABLE_TOUCH_M = 0.001
HELD_MOTION_M = 0.01
FINAL_WINDOW_S = 0.5
WRAP_FLEXION_RAD = 2.0
NEAR_M = 0.026
PALM_NEAR_M = 0.008
PALM_FACE_Z_M = 0.1189
MIN_WRAPPED_FINGERS = 2


def _rim_points() -> NDArray[np.float64]:
    angles = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    ring = np.stack([HEAD_OFFSET_M + HEAD_RADIUS_M * np.cos(angles), HEAD_RADIUS_M * np.sin(angles)], axis=1)
    return np.concatenate(
        [np.column_stack([ring, np.full(16, HEAD_RAISE_M + dz)]) for dz in (-HEAD_HALF_HEIGHT_M, HEAD_HALF_HEIGHT_M)]
    )


HEAD_RIM_BODY_M = _rim_points()
"""Points on the head's two rims in the wrench's body frame [m]."""


def _yaw_quat(yaw_rad: float) -> tuple[float, float, float, float]:
    return (float(np.cos(yaw_rad / 2)), 0.0, 0.0, float(np.sin(yaw_rad / 2)))


def _handle_ends_m(pose_t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    axis = quat_rotate(pose_t[:, 3:], np.array([1.0, 0.0, 0.0]))
    return pose_t[:, :3] - HANDLE_HALF_LENGTH_M * axis, pose_t[:, :3] + HANDLE_HALF_LENGTH_M * axis


def clearance_m(object_pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """Height [m] of the wrench's lowest point above the table top, per tick (pose rows: position, quaternion)."""
    pose_t = np.asarray(object_pose, dtype=np.float64).reshape(-1, 7)
    a, b = _handle_ends_m(pose_t)
    handle_low = np.minimum(a[:, 2], b[:, 2]) - HANDLE_RADIUS_M
    rims = quat_rotate(pose_t[:, None, 3:], HEAD_RIM_BODY_M[None, :, :]) + pose_t[:, None, :3]
    result: NDArray[np.float64] = np.minimum(handle_low, rims[..., 2].min(axis=1)) - TABLE_TOP_Z_M
    return result


def _segment_distance_m(points: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance [m] from points (T, 3) to segments a-b (T, 3)."""
    ab = b - a
    s = np.clip(np.sum((points - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-12), 0.0, 1.0)
    result: NDArray[np.float64] = np.linalg.norm(points - (a + s[:, None] * ab), axis=-1)
    return result


def grasp_members(trace: TaskTrace, object_name: str = "wrench") -> dict[str, NDArray[np.bool_]]:
    """Per tick: which tips are near the handle (``<finger>_near``), which fingers wrap it, whether the palm touches."""
    pose_t = np.asarray(trace.object_pose[object_name], dtype=np.float64)
    a, b = _handle_ends_m(pose_t)
    tips = np.asarray(trace.fingertips_world, dtype=np.float64)
    q = np.asarray(trace.q_sim, dtype=np.float64)
    out: dict[str, NDArray[np.bool_]] = {}
    for k, name in enumerate(("thumb", "index", "middle", "ring")):
        out[f"{name}_near"] = _segment_distance_m(tips[:, 2 + k], a, b) <= NEAR_M
    for k, name in enumerate(("index", "middle", "ring")):
        flexion = q[:, 4 * k + 1] + q[:, 4 * k + 2] + q[:, 4 * k + 3]
        out[f"{name}_wrapped"] = out[f"{name}_near"] & (flexion >= WRAP_FLEXION_RAD)
    top_z = np.maximum(a[:, 2], b[:, 2]) + HANDLE_RADIUS_M
    out["palm"] = (PALM_FACE_Z_M - top_z) <= PALM_NEAR_M
    return out


def power_grasp(trace: TaskTrace, object_name: str = "wrench") -> NDArray[np.bool_]:
    """Per tick: the wrench is in a power grasp (see the module docstring)."""
    members = grasp_members(trace, object_name)
    wrapped = sum(members[f"{f}_wrapped"].astype(int) for f in ("index", "middle", "ring"))
    touching = wrapped + members["thumb_near"].astype(int) + members["palm"].astype(int)
    result: NDArray[np.bool_] = (wrapped >= MIN_WRAPPED_FINGERS) & (touching >= 3)
    return result


class WrenchTask(Task):
    name = "wrench"
    title = "Wrench: pinch it off the table, lift, change to a power grasp"
    mounting = "palm_down"
    objects = ("wrench",)
    settle_s = 0.5

    def build_scene(self, spec: Any, hand: RobotHand, mount: Mounting) -> None:
        import mujoco

        table = spec.worldbody.add_body(name="table", pos=[*TABLE_CENTRE_XY_M, TABLE_TOP_Z_M - TABLE_HALF_SIZE_M[2]])
        add_box(table, TABLE_HALF_SIZE_M, friction=TABLE_FRICTION, rgba=(0.55, 0.45, 0.35, 1.0), name="table_top")
        body = add_free_body(spec, "wrench", WRENCH_POSITION_M, quat_wxyz=_yaw_quat(WRENCH_YAW_RAD))
        steel = [0.72, 0.74, 0.78, 1.0]
        friction = [WRENCH_FRICTION, 0.005, 1e-4]
        half_turn = float(np.sqrt(0.5))
        body.add_geom(
            name="wrench_handle",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[HANDLE_RADIUS_M, HANDLE_HALF_LENGTH_M, 0.0],
            quat=[half_turn, 0.0, half_turn, 0.0],  # the capsule's axis (z) along the body's x
            mass=HANDLE_MASS_KG,
            friction=friction,
            condim=4,
            rgba=steel,
        )
        body.add_geom(
            name="wrench_head",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[HEAD_RADIUS_M, HEAD_HALF_HEIGHT_M, 0.0],
            pos=[HEAD_OFFSET_M, 0.0, HEAD_RAISE_M],
            mass=HEAD_MASS_KG,
            friction=friction,
            condim=4,
            rgba=steel,
        )

    def initial_q(self, hand: RobotHand) -> NDArray[np.float64]:
        library = load_pose_library(hand=hand)
        return hand.clip(np.asarray(library.pose("flat").robot_q_rad, dtype=np.float64))

    def script(self) -> OperatorScript:
        return wrench_script()

    def score(self, trace: TaskTrace) -> TaskScore:
        t = np.asarray(trace.t, dtype=np.float64)
        pose_t = np.asarray(trace.object_pose["wrench"], dtype=np.float64)
        clearance = clearance_m(pose_t)
        lifted = clearance >= LIFT_CLEARANCE_M
        if not lifted.any():
            return TaskScore(
                0.0, None, f"never lifted: highest clearance {1000 * clearance.max():.0f} mm < {1000 * LIFT_CLEARANCE_M:.0f} mm"
            )
        final = t >= t[-1] - FINAL_WINDOW_S
        motion_m = float(np.linalg.norm(pose_t[final, :3] - pose_t[final][-1, :3], axis=1).max())
        grasp = power_grasp(trace)
        off_table = bool((clearance[final] > TABLE_TOUCH_M).all())
        held = off_table and motion_m <= HELD_MOTION_M
        grasped = bool(grasp[final].all())
        first_lift_s = float(t[np.argmax(lifted)])
        end_mm = 1000 * float(clearance[-1])
        if held and grasped and bool(lifted[final].all()):
            ok = lifted & grasp
            start = 0 if ok.all() else int(len(ok) - np.argmin(ok[::-1]))
            return TaskScore(1.0, float(t[start]), f"lifted and held in a power grasp, {end_mm:.0f} mm above the table")
        if grasped and not off_table:
            return TaskScore(0.5, first_lift_s, "lifted, in a power grasp at the end but touching the table")
        if held:
            what = "in a power grasp but low" if grasped else "held but not in a power grasp"
            return TaskScore(0.5, first_lift_s, f"lifted; at the end {what} ({end_mm:.0f} mm above the table)")
        return TaskScore(0.0, None, f"lifted, then dropped or not held ({end_mm:.0f} mm above the table at the end)")


TASK = WrenchTask()
