"""Task 5, Card: slide a card lying on a table over the table's edge, pinch it between thumb and finger, lift it.

Where it sits in the data path: a task scene for :func:`respilot.sim.run.run_task`. It adds a table and a
card to the palm-down hand's MuJoCo spec, gives the scripted operator's keyframes and pedal presses (the glove
side of the loop) and scores the :class:`~respilot.sim.sink.TaskTrace` the simulated hand recorded.

Scene. ``palm_down`` mounting: palm face at world z = 0.1189 m, fingers toward +x, thumb toward +y. There is
no arm, so the hand never moves. The table top (:data:`TABLE_TOP_Z_M`, 50 mm above the world origin, 69 mm
below the palm face) is where the middle fingertip (a 12 mm sphere) rests on a card lying on it; its edge
(:data:`TABLE_EDGE_X_M`) runs across the hand under the middle of the palm, parallel to world y, with the table
on the fingers' side (+x), so the thumb can reach under a card that overhangs the edge.

The card is an ISO/IEC 7810 ID-1 card (credit-card size): 85.6 x 54.0 x 0.76 mm, 5 g (PVC, about 1.4 g/cm^3
x 3.5 cm^3 = 4.9 g), friction 0.35 (PVC on the table's laminate; dry plastic-on-plastic 0.3-0.4), table 0.4;
MuJoCo takes the larger coefficient of a pair, so against the rubber fingertips (1.0) the hand's value applies.
It is a rigid box of the real thickness (at rest on the table it neither sinks nor jitters, see the tests; a rigid
card cannot bend). It lies with its long side along world x, its near edge :data:`CARD_START_GAP_M` inside the
table's edge. MuJoCo's soft contacts let a fingertip pressing on it with about 0.5 N sink 1-2 mm, i.e. through the
card to the table below, so the script presses lightly; thickening the card to 2 mm did not change that (the
compliance comes from the 5 g body's small effective mass), so the real thickness is kept.

Detector (from the trace: the card's pose and the fingertips; tolerances are the constants below). Final
window = the last :data:`FINAL_WINDOW_S` of the run.

- *touching the table* at a tick: a point of the card (corners and edge midpoints of both faces) lies within
  :data:`TABLE_TOUCH_M` of the table's box; *clear*: every such point is at least :data:`CLEAR_M` from it.
- *pinched* at a tick: two digit tips (thumb, index, middle or ring: a thumb-finger pinch or two fingers
  scissoring the card) are on opposite sides of the card's plane, each within :data:`PINCH_GAP_M` of touching its
  face or pressed into it (soft contacts let a squeezed tip sink a few mm), with the tip centres over the card
  (their projections on its plane inside its outline grown by :data:`PINCH_OUTLINE_MARGIN_M`).
- 1: over the final window pinched and clear of the table, and moving less than :data:`HELD_MOTION_M`; time = the
  first tick from which it stays pinched and clear to the end.
- 0.5: over the final window pinched but touching the table (not lifted off), or clear of the table and still but
  not held by a two-sided pinch (held by one fingertip or resting on the links); time = the first tick of the
  window's state.
- 0: otherwise (left on the table, or dropped; "dropped" when at the end it is below the table's bottom face: it
  fell off the edge, and the scene has no floor).

Script (authored against Res-GP, watching rendered frames, the fingertips and the card's pose; the shapes are
:data:`SCRIPT_POSES_DEG`): the thumb parks under the table's edge; the middle fingertip comes down on the card and
draws it toward the wrist until it overhangs the edge; the middle moves above the overhang and presses it onto the
thumb; the middle pedal turns on the thumb-middle constraint (1 cm: it squeezes); thumb and middle rise 40 mm, the
index curling out of the way; hold. What happens on the robot: the card slides until its balance point passes the
edge and tips onto the waiting thumb (the thumb's last link catches it), the middle finger presses it there, and
the lift carries it off the table, tilted about 45 deg, pinched between the thumb's tip (below, pressed about 3 mm
into the face) and the middle finger's distal segment (above: its tip sphere 1.3 mm off the face, within
:data:`PINCH_GAP_M`, the force carried by its last link): thumb tip 0.8 N, middle's last link 0.7 N, the palm
lightly touching (0.15 N); score 1 by the rules above. Without the index curl in the lift the same grasp ends with
the middle's tip 4 mm off the face (0.5): the pinch is that close to the rule's edge. A fingertip pinch of the flat
overhang from below is out of this hand's reach in this scene: with the palm down and the edge under the palm, the
thumb comes from above, so its distal link crosses the card's plane over the overhang (checked in a variant of this
scene with the table top 10 mm lower: of 1500 thumb postures sampled through Res-GP, none puts the tip under a 30
mm overhang without the link through the card).

Other placements (the table and card can be put anywhere around the hand, as an arm would place the wrist; the
mounting itself is chosen by name, ``palm_down``). A search over Res-GP thumb postures and card and table
placements, with MuJoCo's exact geom distances, finds fingertip pinches of an overhanging card only under the
palm: the thumb tip 25-40 mm toward the wrist from the finger bases and 45-85 mm above the world origin, a
finger curled back under the palm on the other face (e.g. thumb tip at (-35, -17, 53) mm below the card, middle
tip on top, the card's long side along y, the table on the ring side with its corner under the finger bases).
Fingers pressing forward (tip lowest) reach the card only 30 mm or more in front of the finger bases, where the
thumb cannot get under it. What is missing is the slide: at that height only the ring finger can sweep the card
30 mm sideways onto such a pinch (spread -14 to 14 deg with its MCP and PIP at 92 deg), and it presses with its
tip only with its DIP hyperextended (-13 deg), which Res-GP does not output in that posture (12 deg or more), so
it presses with its last link, which slides over the card. Commanding the joints directly (no retargeter), that
scene lifts the card 25 mm between the thumb and middle tips, but only 4.5 mm clear of the table (the rule asks
5 mm).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.poses import load_pose_library
from respilot.hands.robot import RobotHand
from respilot.sim.hand_model import Mounting
from respilot.sim.script import OperatorScript, pose, with_channels
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks.base import Task, TaskScore, add_box, add_free_body, quat_rotate

__all__ = ["TASK", "CardTask", "card_points_world_m", "pinched", "table_distance_m"]

TABLE_TOP_Z_M = 0.050
TABLE_EDGE_X_M = -0.015
TABLE_HALF_SIZE_M = (0.10, 0.15, 0.009)
TABLE_FRICTION = 0.4

CARD_HALF_M = (0.0428, 0.027, 0.00038)
CARD_MASS_KG = 0.005
CARD_FRICTION = 0.35
CARD_START_GAP_M = 0.003
CARD_Y_M = 0.0
CARD_POSITION_M = (TABLE_EDGE_X_M + CARD_START_GAP_M + CARD_HALF_M[0], CARD_Y_M, TABLE_TOP_Z_M + CARD_HALF_M[2])

TIP_RADIUS_M = 0.012
TABLE_TOUCH_M = 0.0015
CLEAR_M = 0.005
PINCH_GAP_M = 0.003
PINCH_OUTLINE_MARGIN_M = 0.004
HELD_MOTION_M = 0.01
FINAL_WINDOW_S = 0.5


def _card_points_body() -> NDArray[np.float64]:
    hx, hy, hz = CARD_HALF_M
    outline = [(sx * hx, sy * hy) for sx in (-1, 1) for sy in (-1, 1)] + [(0, hy), (0, -hy), (hx, 0), (-hx, 0)]
    return np.array([(x, y, sz * hz) for x, y in outline for sz in (-1, 1)], dtype=np.float64)


CARD_POINTS_BODY_M = _card_points_body()
"""Corners and edge midpoints of both faces of the card, in its body frame [m]."""


def card_points_world_m(card_pose: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, P, 3) the card's outline points in the world [m] from its pose rows (position, quaternion)."""
    pose_t = np.asarray(card_pose, dtype=np.float64).reshape(-1, 7)
    result: NDArray[np.float64] = quat_rotate(pose_t[:, None, 3:], CARD_POINTS_BODY_M[None]) + pose_t[:, None, :3]
    return result


def table_distance_m(points_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance [m] from points (..., 3) to the table's box (0 inside)."""
    centre = np.array([TABLE_EDGE_X_M + TABLE_HALF_SIZE_M[0], 0.0, TABLE_TOP_Z_M - TABLE_HALF_SIZE_M[2]])
    outside = np.maximum(np.abs(np.asarray(points_m) - centre) - np.asarray(TABLE_HALF_SIZE_M), 0.0)
    result: NDArray[np.float64] = np.linalg.norm(outside, axis=-1)
    return result


def pinched(trace: TaskTrace) -> NDArray[np.bool_]:
    """Per tick: two digit tips (thumb, index, middle, ring) are on opposite faces of the card, touching it, over its
    outline (a thumb-finger pinch, or two fingers scissoring it)."""
    pose_t = np.asarray(trace.object_pose["card"], dtype=np.float64)
    tips = np.asarray(trace.fingertips_world, dtype=np.float64)
    # tip centres in the card's frame: rotate by the inverse quaternion
    inverse = pose_t[:, 3:] * np.array([1.0, -1.0, -1.0, -1.0])
    local = quat_rotate(inverse[:, None, :], tips[:, 2:6] - pose_t[:, None, :3])
    hx, hy, hz = CARD_HALF_M
    over = (np.abs(local[..., 0]) <= hx + PINCH_OUTLINE_MARGIN_M) & (np.abs(local[..., 1]) <= hy + PINCH_OUTLINE_MARGIN_M)
    # touching a face: at most PINCH_GAP_M off it, or pressed into it (MuJoCo's soft contacts let a squeezed tip sink
    # a few mm), with the tip centre still on its own side of the card
    gap_m = np.abs(local[..., 2]) - hz - TIP_RADIUS_M
    touching = over & (gap_m <= PINCH_GAP_M) & (np.abs(local[..., 2]) > hz)
    above = (touching & (local[..., 2] > 0)).any(axis=1)
    below = (touching & (local[..., 2] < 0)).any(axis=1)
    result: NDArray[np.bool_] = np.logical_and(above, below)
    return result


SCRIPT_POSES_DEG: dict[str, dict[str, float]] = {
    "above": {
        "thumb_cmc_spread": -7.5,
        "thumb_cmc_flex": 35.0,
        "thumb_mcp_flex": 51.3,
        "thumb_ip_flex": 36.5,
        "middle_mcp_spread": -8.0,
        "middle_mcp_flex": -8.6,
        "middle_pip_flex": 88.1,
        "middle_dip_flex": 73.2,
    },
    "press": {
        "thumb_cmc_spread": -6.3,
        "thumb_cmc_flex": 33.0,
        "thumb_mcp_flex": 52.5,
        "thumb_ip_flex": 38.0,
        "middle_mcp_spread": -8.0,
        "middle_mcp_flex": -3.7,
        "middle_pip_flex": 84.6,
        "middle_dip_flex": 67.5,
    },
    "slide 1": {
        "thumb_cmc_spread": -7.2,
        "thumb_cmc_flex": 33.5,
        "thumb_mcp_flex": 51.6,
        "thumb_ip_flex": 36.9,
        "middle_mcp_spread": -8.0,
        "middle_mcp_flex": 0.2,
        "middle_pip_flex": 84.8,
        "middle_dip_flex": 69.3,
    },
    "slide 2": {
        "thumb_cmc_spread": -7.7,
        "thumb_cmc_flex": 35.0,
        "thumb_mcp_flex": 50.9,
        "thumb_ip_flex": 36.7,
        "middle_mcp_spread": -8.0,
        "middle_mcp_flex": 5.7,
        "middle_pip_flex": 84.9,
        "middle_dip_flex": 68.6,
    },
    "slide 3": {
        "thumb_cmc_spread": -7.8,
        "thumb_cmc_flex": 35.0,
        "thumb_mcp_flex": 50.7,
        "thumb_ip_flex": 36.6,
        "middle_mcp_spread": -8.0,
        "middle_mcp_flex": 11.2,
        "middle_pip_flex": 84.8,
        "middle_dip_flex": 67.8,
    },
    "slide 4": {
        "thumb_cmc_spread": -7.9,
        "thumb_cmc_flex": 35.0,
        "thumb_mcp_flex": 50.6,
        "thumb_ip_flex": 36.5,
        "middle_mcp_spread": -8.0,
        "middle_mcp_flex": 17.0,
        "middle_pip_flex": 84.3,
        "middle_dip_flex": 66.8,
    },
    "lift off": {
        "thumb_cmc_spread": -8.2,
        "thumb_cmc_flex": 35.0,
        "thumb_mcp_flex": 49.7,
        "thumb_ip_flex": 38.0,
        "middle_mcp_spread": 35.0,
        "middle_mcp_flex": 42.7,
        "middle_pip_flex": 100.0,
        "middle_dip_flex": 53.6,
    },
    "over the overhang": {
        "thumb_cmc_spread": -8.2,
        "thumb_cmc_flex": 35.0,
        "thumb_mcp_flex": 50.1,
        "thumb_ip_flex": 36.0,
        "middle_mcp_spread": 35.0,
        "middle_mcp_flex": 55.3,
        "middle_pip_flex": 89.3,
        "middle_dip_flex": 51.7,
    },
    "pinch": {
        "thumb_cmc_spread": -8.5,
        "thumb_cmc_flex": 35.0,
        "thumb_mcp_flex": 50.4,
        "thumb_ip_flex": 33.7,
        "middle_mcp_spread": 35.0,
        "middle_mcp_flex": 49.6,
        "middle_pip_flex": 82.2,
        "middle_dip_flex": 61.4,
    },
    "lift 1": {
        "thumb_cmc_spread": -12.3,
        "thumb_cmc_flex": 35.0,
        "thumb_mcp_flex": 42.8,
        "thumb_ip_flex": 32.1,
        "middle_mcp_spread": 35.0,
        "middle_mcp_flex": 50.2,
        "middle_pip_flex": 85.3,
        "middle_dip_flex": 60.1,
    },
    "lift 2": {
        "thumb_cmc_spread": -14.6,
        "thumb_cmc_flex": 24.5,
        "thumb_mcp_flex": 45.1,
        "thumb_ip_flex": 31.1,
        "middle_mcp_spread": -8.0,
        "middle_mcp_flex": 46.5,
        "middle_pip_flex": 84.9,
        "middle_dip_flex": 62.5,
    },
    "lift 3": {
        "thumb_cmc_spread": -6.2,
        "thumb_cmc_flex": 16.2,
        "thumb_mcp_flex": 58.4,
        "thumb_ip_flex": 80.0,
        "middle_mcp_spread": -8.0,
        "middle_mcp_flex": 53.8,
        "middle_pip_flex": 89.1,
        "middle_dip_flex": 58.1,
        "index_mcp_spread": -10.0,
        "index_mcp_flex": 90.0,
        "index_pip_flex": 70.0,
        "index_dip_flex": 40.0,
    },
    "lift 4": {
        "thumb_cmc_spread": 3.0,
        "thumb_cmc_flex": 3.9,
        "thumb_mcp_flex": 79.9,
        "thumb_ip_flex": 80.0,
        "middle_mcp_spread": -8.0,
        "middle_mcp_flex": 90.0,
        "middle_pip_flex": 90.4,
        "middle_dip_flex": 60.5,
        "index_mcp_spread": -10.0,
        "index_mcp_flex": 90.0,
        "index_pip_flex": 70.0,
        "index_dip_flex": 40.0,
    },
}
"""The script's hand shapes: thumb and middle glove channels [deg] set on calibration pose ``pinch_middle_far``,
practised on the Res-GP hand (solved, per shape, for the glove angles whose Res-GP output puts the two tips where
the operator wants them). Thumb: parked under the table's edge (tip 35 mm toward the wrist from the palm's finger
line, 17 mm below the table top) until the pinch. Middle tip: ``above`` 28 mm over the card's far half; ``press``
on the card; ``slide 1``-``slide 4`` drawn 40 mm toward the wrist; ``lift off`` and ``over the overhang`` up and
back above the thumb; ``pinch`` down on the overhang 25 mm above the thumb; ``lift 1``-``lift 4`` thumb and
middle raised 10-40 mm, with the index curled out of the way in ``lift 3`` and ``lift 4`` (tried with the index
spread at -20, -10 or 0 deg with its MCP at 90 deg, and at -10 deg with 80 deg: each scores 1)."""


class CardTask(Task):
    name = "card"
    title = "Card: slide it over the table's edge, pinch it, lift it off"
    mounting = "palm_down"
    objects = ("card",)
    settle_s = 0.5

    def build_scene(self, spec: Any, hand: RobotHand, mount: Mounting) -> None:
        table = spec.worldbody.add_body(
            name="table", pos=[TABLE_EDGE_X_M + TABLE_HALF_SIZE_M[0], 0.0, TABLE_TOP_Z_M - TABLE_HALF_SIZE_M[2]]
        )
        add_box(table, TABLE_HALF_SIZE_M, friction=TABLE_FRICTION, rgba=(0.55, 0.45, 0.35, 1.0), name="table_top")
        card = add_free_body(spec, "card", CARD_POSITION_M)
        add_box(card, CARD_HALF_M, mass_kg=CARD_MASS_KG, friction=CARD_FRICTION, rgba=(0.2, 0.45, 0.8, 1.0), name="card_box")

    def initial_q(self, hand: RobotHand) -> NDArray[np.float64]:
        library = load_pose_library(hand=hand)
        return hand.clip(np.asarray(library.pose("flat").robot_q_rad, dtype=np.float64))

    def script(self) -> OperatorScript:
        base = pose("pinch_middle_far")
        shape = {name: with_channels(base, channels) for name, channels in SCRIPT_POSES_DEG.items()}
        steps = [
            (0.0, pose("flat"), "open hand"),
            (2.0, shape["above"], "middle over the card, thumb under the table's edge"),
            (1.0, shape["press"], "middle presses on the card"),
            (0.8, shape["slide 1"], "slide the card toward the edge"),
            (0.8, shape["slide 2"], "slide"),
            (0.8, shape["slide 3"], "slide"),
            (0.8, shape["slide 4"], "slide: the card overhangs the edge"),
            (0.8, shape["lift off"], "middle lifts off"),
            (1.2, shape["over the overhang"], "middle over the overhang, above the thumb"),
            (1.0, shape["pinch"], "middle down on the overhang"),
            (0.5, shape["pinch"], "squeeze"),
            (0.8, shape["lift 1"], "lift"),
            (0.8, shape["lift 2"], "lift"),
            (0.8, shape["lift 3"], "lift"),
            (0.8, shape["lift 4"], "lift"),
            (2.0, shape["lift 4"], "hold"),
        ]
        pedal = [(9.9, "middle")]
        notes = (
            "Middle fingertip drags the card 40 mm toward the wrist until it overhangs the table's edge, thumb parked "
            "under the overhang; middle moves above the thumb; middle pedal on (the constraint pinches the card "
            "between the two tips); thumb and middle raised 40 mm, index curled out of the way; hold. Authored against "
            "Res-GP."
        )
        return OperatorScript.build(steps, pedal, notes=notes, tail_s=1.0)

    def score(self, trace: TaskTrace) -> TaskScore:
        t = np.asarray(trace.t, dtype=np.float64)
        pose_t = np.asarray(trace.object_pose["card"], dtype=np.float64)
        distance = table_distance_m(card_points_world_m(pose_t)).min(axis=1)
        touching = distance <= TABLE_TOUCH_M
        clear = distance >= CLEAR_M
        pinch = pinched(trace)
        final = t >= t[-1] - FINAL_WINDOW_S
        motion_m = float(np.linalg.norm(pose_t[final, :3] - pose_t[final][-1, :3], axis=1).max())
        still = motion_m <= HELD_MOTION_M
        gap_mm = 1000 * float(distance[-1])

        def since(ok: NDArray[np.bool_]) -> float:
            start = 0 if ok.all() else int(len(ok) - np.argmin(ok[::-1]))
            return float(t[min(start, len(t) - 1)])

        below_m = TABLE_TOP_Z_M - float(pose_t[-1, 2])
        if below_m > 2.0 * TABLE_HALF_SIZE_M[2]:  # under the table's bottom face: it fell off (the scene has no floor)
            return TaskScore(0.0, None, f"dropped: it fell off the table ({1000 * below_m:.0f} mm below its top at the end)")
        if bool((pinch & clear)[final].all()) and still:
            return TaskScore(1.0, since(pinch & clear), f"pinched and lifted off, {gap_mm:.0f} mm clear of the table")
        if bool(pinch[final].all()) and bool(touching[final].any()):
            return TaskScore(0.5, since(pinch), "pinched, but still touching the table")
        if bool(clear[final].all()) and still:
            return TaskScore(0.5, since(clear), f"off the table ({gap_mm:.0f} mm clear) but not held by a two-sided pinch")
        return TaskScore(0.0, None, f"not picked up ({gap_mm:.0f} mm from the table at the end)")


TASK = CardTask()
