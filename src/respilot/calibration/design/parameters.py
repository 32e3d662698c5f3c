"""The hand-specific numbers of a calibration pose design, each derived from the hand or read from a design file.

Second step of designing a pose library (:mod:`respilot.calibration.design`): from the measured hand
(:mod:`.geometry`) this module makes every number the solver and the builder need: the touch distance
of two fingertips, the palm face a fingertip must stay in front of, the links that must not interpenetrate
in a pinch, the relaxed posture of fingers a pose does not label, the joint-space extremes (flat hand,
fist, ...) and the thumb targets. A design file (``<hand>.design.yml``, next to a built-in hand's
description) may give the hand-tuned ones instead: the Allegro's holds the values its library was
designed with, so that it regenerates unchanged.

Derived values: relaxed postures and joint-space extremes are fractions of each joint's range, measured
from the joint's zero (moved 0.03 rad inside the limits where zero lies outside them) toward the limit
that flexes the finger (or spreads it toward the thumb); the thumb's by joint position. Thumb targets
are fractions of the palm's collision box.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from respilot.calibration.design.geometry import (
    MARGIN_RAD,
    JointRoles,
    PalmBox,
    joint_roles,
    palm_box,
    reference_posture,
    tip_radii,
)
from respilot.errors import HandDescriptionError, RespilotError
from respilot.hands.robot import RobotHand

__all__ = ["DESIGN_SUFFIX", "DesignParameters", "builtin_design_file", "design_parameters"]

DESIGN_SUFFIX = ".design.yml"
PALM_CLEARANCE_TIP_RADII = 0.5  # a fingertip's surface stays half a tip radius in front of the palm face
RUBBER_GIVE_M = 0.002  # two pinching links may press this far into each other's capsule proxies

JOINT_POSES = ("flat", "fist", "power_cylinder", "spread", "claw", "hook", "table_top", "hyperextend")
THUMB_TARGETS = ("thumb_palm_base", "thumb_palm_centre", "thumb_out", "thumb_up", "thumb_index_side")

# Fractions for non-thumb fingers: (spread toward the thumb, knuckle, middle, end flexion). Rounded from
# the Allegro's hand-tuned angles; spread fractions are scaled by each finger's spread direction.
_FINGER_FRACTIONS: dict[str, tuple[float, float, float, float]] = {
    "relaxed": (0.0, 0.15, 0.15, 0.1),
    "flat": (0.0, 0.0, 0.0, 0.0),
    "fist": (0.0, 0.95, 0.9, 0.85),
    "power_cylinder": (0.0, 0.5, 0.45, 0.4),
    "spread": (0.95, 0.1, 0.0, 0.0),
    "claw": (0.95, 0.45, 0.4, 0.3),
    "hook": (0.0, 0.0, 0.95, 0.9),
    "table_top": (0.0, 0.95, 0.0, 0.0),
    "hyperextend": (0.0, -0.95, -0.95, -0.95),
}
# The thumb's joints differ too much between hands to classify; fractions by joint position, base first
# (positive toward the upper limit), the last repeated for a longer thumb.
_THUMB_FRACTIONS: dict[str, tuple[float, ...]] = {
    "relaxed": (0.38, 0.31, 0.16, 0.1),
    "flat": (0.0, 0.0, 0.0, 0.0),
    "fist": (0.95, 0.77, 0.54, 0.41),
    "power_cylinder": (0.87, 0.39, 0.32, 0.21),
    "spread": (0.0, 0.0, 0.0, 0.0),
}
# Thumb targets in the palm frame: (x, z) in palm lengths and y in palm widths from the middle of the palm
# box's front top edge (from the Allegro's targets).
_THUMB_TARGET_FRACTIONS: dict[str, tuple[float, float, float]] = {
    "thumb_palm_base": (0.25, -0.09, -0.74),
    "thumb_palm_centre": (0.25, -0.04, -0.47),
    "thumb_out": (0.09, 1.42, -0.63),
    "thumb_up": (1.15, 0.44, -0.53),
    "thumb_index_side": (0.25, 0.53, 0.0),
}
_SPREAD_DIRECTION = {"index": 1.0, "middle": 0.0, "ring": -1.0, "pinky": -1.0}
_DESIGN_KEYS = {"schema", "hand", "title", "tip_radius_m", "palm_box_m", "relaxed_deg", "thumb_targets_m", "joint_poses_deg"}


@dataclass(frozen=True)
class DesignParameters:
    """Everything hand-specific in a pose design (see the module docstring).

    Attributes:
        title: how the library's description names the hand.
        tip_radius_m: per finger with a tip, its fingertip sphere radius.
        palm: the palm's collision box in the palm frame.
        chains: per finger, the joints after which its last links run (the capsule proxies of a pinch).
        spreading: the fingers that spread in the spread pose (a spread joint and a side to spread to).
        relaxed_rad: per finger, the posture it keeps in a pose that does not label it.
        joint_poses_rad: per joint-space pose, per finger, its angles.
        thumb_targets_m: per thumb pose, the thumb tip's target in the palm frame.
        source: where the hand-tuned values came from (a design file) or "derived".
    """

    title: str
    tip_radius_m: dict[str, float]
    palm: PalmBox
    chains: dict[str, tuple[str, ...]]
    spreading: tuple[str, ...]
    relaxed_rad: dict[str, NDArray[np.float64]]
    joint_poses_rad: dict[str, dict[str, NDArray[np.float64]]]
    thumb_targets_m: dict[str, NDArray[np.float64]]
    source: str

    def touch_m(self, a: str, b: str) -> float:
        """Tip keypoint distance of two touching fingertips (keypoints at the sphere centres)."""
        return self.tip_radius_m[a] + self.tip_radius_m[b]

    def palm_x_m(self, finger: str) -> float:
        """The least palm-normal coordinate of a fingertip keypoint clear of the palm."""
        r = self.tip_radius_m[finger]
        return self.palm.front_x + r + PALM_CLEARANCE_TIP_RADII * r

    def link_clearance_m(self, a: str, b: str) -> float:
        """Least distance of two pinching fingers' link proxies: capsules of the tip radius, less the rubber's give."""
        return self.touch_m(a, b) - RUBBER_GIVE_M


def builtin_design_file(hand: RobotHand) -> Path | None:
    """The design file shipped for a built-in hand, if ``hand`` is one (its own URDF, not a copy)."""
    folder = resources.files("respilot.hands").joinpath("data")
    candidate = folder / f"{hand.name}{DESIGN_SUFFIX}"
    urdf = folder / f"{hand.name}.urdf"
    if not (candidate.is_file() and urdf.is_file()):
        return None
    if Path(str(urdf)).resolve() != hand.description.urdf_path.resolve():
        return None
    return Path(str(candidate))


def _fraction_angle(
    j: int, t: float, sign: float, zero: NDArray[np.float64], lower: NDArray[np.float64], upper: NDArray[np.float64]
) -> float:
    toward = sign * t
    limit = upper[j] if toward >= 0 else lower[j]
    return float(zero[j] + abs(t) * (limit - zero[j]))


def _derived_posture(
    hand: RobotHand, roles: JointRoles, pose: str, finger: str, spread_scale: float
) -> NDArray[np.float64] | None:
    joints = hand.fingers[finger]
    zero = reference_posture(hand)
    lower, upper = hand.lower_rad + MARGIN_RAD, hand.upper_rad - MARGIN_RAD
    out = zero[joints].copy()
    if finger == "thumb":
        if pose not in _THUMB_FRACTIONS:
            return None
        table = _THUMB_FRACTIONS[pose]
        for k, j in enumerate(range(joints.start, joints.stop)):
            out[k] = _fraction_angle(j, table[min(k, len(table) - 1)], 1.0, zero, lower, upper)
        return out
    spread, knuckle, middle, end = _FINGER_FRACTIONS[pose]
    flex = roles.flexion.get(finger, ())
    for k, j in enumerate(flex):
        t = knuckle if k == 0 else end if k == len(flex) - 1 else middle
        out[j - joints.start] = _fraction_angle(j, t, roles.sign[j], zero, lower, upper)
    for j in roles.spread.get(finger, ()):
        out[j - joints.start] = _fraction_angle(j, spread * spread_scale, roles.sign[j], zero, lower, upper)
    return out


def _positive(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and 0 < value < float("inf")


def _read_design(path: Path, hand: RobotHand) -> dict[str, Any]:
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as error:
        raise HandDescriptionError(f"design file {path} cannot be read: {error}") from None
    except yaml.YAMLError as error:
        raise HandDescriptionError(f"design file {path} is not valid YAML: {error}") from None
    if not isinstance(raw, dict) or raw.get("schema") != 1:
        raise HandDescriptionError(f"design file {path}: expected a mapping with schema: 1")
    unknown = set(raw) - _DESIGN_KEYS
    if unknown:
        raise HandDescriptionError(f"design file {path}: unknown keys {sorted(unknown)}; allowed: {sorted(_DESIGN_KEYS)}")
    if raw.get("hand", hand.name) != hand.name:
        raise HandDescriptionError(f"design file {path} is for hand {raw['hand']!r}, not {hand.name!r}")
    return raw


def _finger_angles(raw: Any, hand: RobotHand, where: str) -> dict[str, NDArray[np.float64]]:
    """{finger: [deg, ...]} -> radians, checked against the hand's fingers."""
    if not isinstance(raw, dict):
        raise HandDescriptionError(f"{where} must map fingers to lists of angles [deg]")
    out = {}
    for finger, values in raw.items():
        if finger not in hand.fingers:
            raise HandDescriptionError(f"{where} names finger {finger!r}, which {hand.name!r} lacks")
        joints = hand.fingers[finger]
        angles = np.deg2rad(np.asarray(values, dtype=float))
        if angles.shape != (joints.stop - joints.start,):
            raise HandDescriptionError(f"{where}: finger {finger} has {joints.stop - joints.start} joints, got {values!r}")
        out[str(finger)] = angles
    return out


def _tip_radii(raw: dict[str, Any], hand: RobotHand, where: str) -> dict[str, float]:
    given = raw.get("tip_radius_m", {})
    given = dict.fromkeys(hand.fingertips, given) if isinstance(given, (int, float)) else given
    if not isinstance(given, dict) or not all(f in hand.fingertips and _positive(r) for f, r in given.items()):
        raise HandDescriptionError(
            f"design file {where}: tip_radius_m must be a radius [m] or map fingers with tips "
            f"({', '.join(hand.fingertips)}) to radii"
        )
    missing = [f for f in hand.fingertips if f not in given]
    return {**(tip_radii(hand, missing) if missing else {}), **{f: float(r) for f, r in given.items()}}


def _palm_box(raw: dict[str, Any], hand: RobotHand, where: str) -> PalmBox:
    if "palm_box_m" not in raw:
        return palm_box(hand)
    corners = np.asarray(raw["palm_box_m"], dtype=float)
    if corners.shape != (2, 3) or not (corners[0] < corners[1]).all():
        raise HandDescriptionError(f"design file {where}: palm_box_m must be [[x, y, z] lower, [x, y, z] upper]")
    return PalmBox(corners[0], corners[1])


def _joint_poses(
    raw: dict[str, Any], hand: RobotHand, roles: JointRoles, spread_side: dict[str, float], where: str
) -> dict[str, dict[str, NDArray[np.float64]]]:
    given = raw.get("joint_poses_deg", {})
    if not isinstance(given, dict) or set(given) - set(JOINT_POSES):
        raise HandDescriptionError(f"design file {where}: joint_poses_deg must map some of {', '.join(JOINT_POSES)} to fingers")
    poses: dict[str, dict[str, NDArray[np.float64]]] = {}
    for pose in JOINT_POSES:
        if pose in given:
            poses[pose] = _finger_angles(given[pose], hand, f"design file {where}: joint_poses_deg.{pose}")
            continue
        poses[pose] = {}
        for finger in hand.fingers:
            if finger != "thumb" and finger not in roles.flexion:
                continue  # no tip keypoint, so its joints could not be classified: it is not labelled
            posture = _derived_posture(hand, roles, pose, finger, spread_side.get(finger, 0.0))
            if posture is not None:
                poses[pose][finger] = posture
    return poses


def _thumb_targets(raw: dict[str, Any], palm: PalmBox, where: str) -> dict[str, NDArray[np.float64]]:
    given = raw.get("thumb_targets_m", {})
    if not isinstance(given, dict) or set(given) - set(THUMB_TARGETS):
        raise HandDescriptionError(
            f"design file {where}: thumb_targets_m must map some of {', '.join(THUMB_TARGETS)} to [x, y, z]"
        )
    targets = {}
    for pose in THUMB_TARGETS:
        if pose in given:
            targets[pose] = np.asarray(given[pose], dtype=float)
            if targets[pose].shape != (3,) or not np.isfinite(targets[pose]).all():
                raise HandDescriptionError(f"design file {where}: thumb_targets_m.{pose} must be [x, y, z] [m]")
        else:
            fx, fy, fz = _THUMB_TARGET_FRACTIONS[pose]
            targets[pose] = palm.top_centre + np.array([fx * palm.length, fy * palm.width, fz * palm.length])
    return targets


def design_parameters(hand: RobotHand, design_file: str | Path | None = None) -> DesignParameters:
    """The design parameters of ``hand``: hand-tuned values from ``design_file`` (default: the built-in hand's
    own, if any), everything else derived from the hand."""
    path = Path(design_file) if design_file is not None else builtin_design_file(hand)
    raw = _read_design(path, hand) if path is not None else {}
    where = str(path) if path is not None else ""
    try:
        palm = _palm_box(raw, hand, where)
        roles = joint_roles(hand)
        spread_side = dict(_SPREAD_DIRECTION, ring=-0.5) if "pinky" in hand.fingers else _SPREAD_DIRECTION
        relaxed = {f: v for f in hand.fingers if (v := _derived_posture(hand, roles, "relaxed", f, 0.0)) is not None}
        relaxed.update(_finger_angles(raw.get("relaxed_deg", {}), hand, f"design file {where}: relaxed_deg"))
        return DesignParameters(
            title=str(raw.get("title", f"robot hand {hand.name}")),
            tip_radius_m=_tip_radii(raw, hand, where),
            palm=palm,
            chains={finger: tuple(joints[-2:]) for finger, joints in hand.description.fingers.items()},
            spreading=tuple(f for f in hand.fingers if f != "thumb" and roles.spread.get(f) and spread_side.get(f, 0.0) != 0.0),
            relaxed_rad=relaxed,
            joint_poses_rad=_joint_poses(raw, hand, roles, spread_side, where),
            thumb_targets_m=_thumb_targets(raw, palm, where),
            source=where or "derived",
        )
    except (TypeError, ValueError) as error:
        if isinstance(error, RespilotError) or path is None:
            raise
        raise HandDescriptionError(f"design file {where}: a value is not a number or list of numbers ({error})") from None
