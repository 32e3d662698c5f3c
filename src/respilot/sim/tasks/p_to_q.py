"""P-to-Q (the paper's task 3): a screwdriver lying in the open palm-up hand, brought into a quadpod grasp.

Where it sits in the data path: a task scene of the simulated hand (:mod:`respilot.sim.tasks`). Its
script is played by the synthetic operator into the glove source; the run goes through the full
retargeting pipeline, the constraint projection and the controller to the PD-driven MuJoCo hand;
:meth:`PToQTask.score` reads the recorded :class:`~respilot.sim.sink.TaskTrace`.

The screwdriver is the one of :mod:`respilot.sim.tasks.screwdriver` (shared with ``pivot``): a 6 mm x
100 mm slotted screwdriver, its hexagonal handle 100 mm long, 30 mm across corners and 26 mm across
flats, 60 g, its steel shaft 6 mm x 100 mm, 22 g; 82 g in all, the centre of mass 23 mm inside the
handle; friction 0.5 (handle) and 0.4 (shaft), the rubber fingertips' 1.0 on contact (MuJoCo takes the
larger of a pair). Sizes and masses are estimates from the common workshop size and its materials.

Scene. The hand is mounted ``palm_up`` (palm face at world z = 0.2111 m, fingers toward -x, thumb side
+y) and starts in the ``flat`` posture of the calibration library. The screwdriver lies on a flat of its
handle along the middle finger, shaft toward the fingertips, its butt at the palm's finger edge
(:data:`START_BUTT_M`: x = 0, y = 0): the handle over the knuckles and the middle finger's first link,
the shaft past the fingertips. The palm (95 x 113 mm) is short for a 200 mm tool, so it settles on the
middle finger's knuckle and first two links, its centre of mass over the proximal link.

Detector (:meth:`PToQTask.score`), from the screwdriver's pose and the fingertip positions:

- a tip touches the screwdriver when its sphere is within 3 mm of the handle's flats or the shaft
  (:data:`~respilot.sim.tasks.screwdriver.CONTACT_TOLERANCE_M`: the hexagon's corners stand 2 mm proud of
  the flats; :func:`~respilot.sim.tasks.screwdriver.surface_gap_m` measures the flats with the handle's
  chamfered, flat ends);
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
pose and the four tips' gaps, as an operator practises, and practised again with pinch intent in place of the
pedals. At palm level the Allegro's tips cannot pick the handle up (they reach it only above its widest point and
press it down), and with Res-GP the thumb tip reaches no further toward the wrist than about x = 1-1.5 cm at the
height of a standing handle, so it cannot get behind it; pressing the finger pedals while the fingers stand straight
up folds their tips over its top and throws it off the hand. What works, in six moves (17.5 s):

1. fingers straight up (``table_top``, 1-4 s): the fingers, a lever under the screwdriver, stand it on
   its butt against them;
2. ring curled to the handle's ring side (2 s: ``table_top`` with the ring at spread 15, flexion 40, 75,
   35 deg), then the thumb to its thumb side at about 6 cm above the palm (1.5 s), pinching it against
   the ring; the ring pedal at 9 s squeezes the pinch (the ring tip pulled toward the thumb);
3. the thumb raised (2 s, thumb flexion 35 deg, its interphalangeal joint opened to 10 deg): with the ring
   constraint on, the pinch carries the screwdriver about 2 cm up off the palm;
4. the middle curled at its last two joints (50, 90 deg) and leaned back off the handle's top (0.5 s, knuckle 40
   deg; the ring eases its middle joint to 70 deg), then swung onto the handle's palm-side face at the height of
   the pinch (1 s, knuckle 56 deg). Pushing there it adds no turn about the thumb-ring pinch, which is a hinge
   with the centre of mass almost on it; closing the middle straight onto the handle meets it higher up, where
   the handle leans on the finger, and tips it over;
5. the index curled round (1.5 s: spread -15 deg, toward the middle, and flexion 45, 40, 90 deg) to the handle
   between the thumb and the middle, the thumb's base opening to 32 deg; the index pedal at 14 s and the middle
   pedal at 15 s squeeze both toward the thumb;
6. the quadpod held (2 s).

With pinch intent (``resgp_intent``) no pedal is pressed: the ring engages as the thumb arrives (7.5 s) and the
middle and index press by the operator's own fingers, and no finger is commanded into another (the self-collision
stage of ``resgp_intent`` keeps q_c's links apart). Res-GP scores 1 at 14.52 s with the pedals (22 deg from
upright; in MuJoCo the four tips press with ring 4.5, middle 1.8, thumb 1.5, index 1.3 N, the least over the last
second) and ``resgp_intent`` 1 at 14.37 s (24 deg; thumb 3.4, ring 2.1, index 1.0, middle 0.45 N); see
``docs/simulation.md`` for every method and the start positions. The script was not adjusted for any baseline.

The pedal run's command still crosses the fingers (q_c drives the index about 9 mm into the middle and the middle
about 7.5 mm into the ring: the three constraints pull their tips toward one thumb point and the handle stops them);
the intent run's q_c has no link of one finger in another's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.hands.robot import RobotHand
from respilot.sim.hand_model import Mounting
from respilot.sim.script import OperatorScript, pose
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks.base import Task, TaskScore
from respilot.sim.tasks.screwdriver import (
    COM_OFFSET_M,
    CONTACT_TOLERANCE_M,
    HANDLE_INSCRIBED_RADIUS_M,
    HANDLE_LENGTH_M,
    SCREWDRIVER_MASS_KG,
    TIP_RADIUS_M,
    add_screwdriver,
    handle_vertices_m,
    lowest_point_m,
    quat_z_to,
    screwdriver_axis,
    screwdriver_com_m,
    surface_gap_m,
    tip_gaps_m,
)

__all__ = [  # the screwdriver's names are re-exported for the modules and tests that import them from here
    "COM_OFFSET_M",
    "CONTACT_TOLERANCE_M",
    "FINAL_HOLD_S",
    "HANDLE_INSCRIBED_RADIUS_M",
    "HANDLE_LENGTH_M",
    "PALM_CLEARANCE_M",
    "PALM_FACE_Z_M",
    "SCREWDRIVER_MASS_KG",
    "START_BUTT_M",
    "START_M",
    "TASK",
    "TIP_RADIUS_M",
    "UPRIGHT_TOLERANCE_RAD",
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

# -------------------------------------------------------------------------------------------------- the task
PALM_FACE_Z_M = 0.2111
"""The palm's collision face in the palm-up mounting [m]."""
PALM_REGION_X_M = (-0.017, 0.095)
"""The palm box and the finger bases in world x [m] (the fingers' first links end 17 mm past the palm)."""
PALM_REGION_HALF_Y_M = 0.060
START_AXIS = np.array([-1.0, 0.0, 0.0])
"""The screwdriver points along the fingers (toward world -x) at the start."""
START_BUTT_M = np.array([0.0, 0.0, PALM_FACE_Z_M + HANDLE_INSCRIBED_RADIUS_M + 0.0005])
"""The centre of the butt at the start [m]: at the palm's finger edge, on the middle finger's line, the handle lying on
a flat 0.5 mm above the palm face (it settles onto the middle finger's knuckle and first two links)."""
_START = START_BUTT_M + HANDLE_LENGTH_M * START_AXIS
START_M = (float(_START[0]), float(_START[1]), float(_START[2]))
"""The handle-shaft junction at the start [m]."""

CONTACT_TIPS = ("thumb", "index", "middle", "ring")
UPRIGHT_TOLERANCE_RAD = np.deg2rad(30.0)
PALM_CLEARANCE_M = 0.002
STILL_SPEED_M_S = 0.02
FINAL_HOLD_S = 1.0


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


def _trailing_run(mask: NDArray[np.bool_]) -> int:
    """How many ticks at the end of ``mask`` are True."""
    mask = np.asarray(mask, dtype=bool)
    return len(mask) if mask.all() else int(np.argmin(mask[::-1]))


class PToQTask(Task):
    """P-to-Q; ``start_offset_m`` moves the screwdriver's start in the palm plane (world x, y [m]: along and across
    the fingers), to check that the result does not hang on where exactly it was put down."""

    name = "p_to_q"
    title = "P-to-Q: screwdriver from the palm to a quadpod grasp"
    mounting = "palm_up"
    objects = ("screwdriver",)

    def __init__(self, start_offset_m: tuple[float, float] = (0.0, 0.0)) -> None:
        self.start_offset_m = (float(start_offset_m[0]), float(start_offset_m[1]))

    def build_scene(self, spec: Any, hand: RobotHand, mount: Mounting) -> None:
        dx, dy = self.start_offset_m
        start = (START_M[0] + dx, START_M[1] + dy, START_M[2])
        add_screwdriver(spec, "screwdriver", start, quat_z_to(START_AXIS))

    def initial_q(self, hand: RobotHand) -> NDArray[np.float64]:
        from respilot.calibration.poses import load_pose_library

        return hand.clip(np.array(load_pose_library(hand=hand).pose("flat").robot_q_rad, dtype=np.float64))

    def script(self) -> OperatorScript:
        flat = pose("flat")
        up = pose("table_top")
        ring = {"ring_mcp_spread": 15.0, "ring_mcp_flex": 40.0, "ring_pip_flex": 75.0, "ring_dip_flex": 35.0}
        ring_on = pose("table_top", **ring)
        thumb_on = pose("table_top", **ring, thumb_cmc_spread=-7.0, thumb_cmc_flex=22.0, thumb_mcp_flex=42.0, thumb_ip_flex=31.0)
        thumb = {"thumb_cmc_spread": -5.0, "thumb_cmc_flex": 35.0, "thumb_mcp_flex": 45.0, "thumb_ip_flex": 10.0}
        lifted = pose("table_top", **ring, **thumb)
        eased = {**ring, "ring_pip_flex": 70.0}
        middle = {"middle_mcp_spread": 4.0, "middle_pip_flex": 50.0, "middle_dip_flex": 90.0}
        middle_back = pose("table_top", **eased, **thumb, **middle, middle_mcp_flex=40.0)
        middle_on = pose("table_top", **eased, **thumb, **middle, middle_mcp_flex=56.0)
        index = {"index_mcp_spread": -15.0, "index_mcp_flex": 45.0, "index_pip_flex": 40.0, "index_dip_flex": 90.0}
        closed = pose("table_top", **eased, **{**thumb, "thumb_cmc_flex": 32.0}, **middle, middle_mcp_flex=56.0, **index)
        return OperatorScript.build(
            [
                (0.0, flat, "open"),
                (1.0, flat, "open"),
                (3.0, up, "fingers straight up: the screwdriver stands on its butt against them"),
                (0.5, up, "hold"),
                (2.0, ring_on, "ring curled to the handle's ring side"),
                (1.5, thumb_on, "thumb to the handle's thumb side: pinched against the ring"),
                (0.5, thumb_on, "hold"),
                (1.0, thumb_on, "ring pedal: the pinch squeezes"),
                (2.0, lifted, "thumb raised: the pinch lifts the screwdriver off the palm"),
                (0.5, middle_back, "middle curled at its last joints, leaned back off the handle's top; ring eased"),
                (1.0, middle_on, "middle onto the handle's palm-side face, at the pinch's height"),
                (1.5, closed, "index curled round to the handle between thumb and middle"),
                (2.0, closed, "index and middle pedals: hold the quadpod"),
            ],
            [(9.0, "ring"), (14.0, "index"), (15.0, "middle")],
            notes="The raised fingers stand the screwdriver up; a thumb-ring pinch (ring constraint) lifts it off the "
            "palm; the middle on its palm side and the index between thumb and middle complete the quadpod.",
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
