"""What the pose design reads from a hand's URDF and kinematics: fingertip radii, the palm's box, joint roles.

The first step of designing a calibration pose library (:mod:`respilot.calibration.design`): before
any pose is solved, the hand is measured. The fingertip spheres set how far apart two touching tip
keypoints are, the palm's collision box sets where a fingertip would enter the palm and where the thumb
targets lie, and each finger joint is classified as a spread or a flexion joint (with the sign that
flexes toward the palm or spreads toward the thumb) so that joint-space poses can be given as fractions
of each joint's range. Nothing here is specific to one hand.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from respilot.errors import ModelError
from respilot.hands.robot import RobotHand

__all__ = ["MARGIN_RAD", "JointRoles", "PalmBox", "joint_roles", "palm_box", "tip_radii"]

MARGIN_RAD = 0.03
"""Every designed robot angle stays this far inside the joint limits."""

TIP_CENTRE_TOLERANCE_M = 1e-3
_COS_45 = float(np.cos(np.pi / 4))


@dataclass(frozen=True)
class _Shape:
    link: str
    kind: str  # "box" or "sphere"
    placement: pin.SE3  # in the link frame
    size: NDArray[np.float64]  # box: full extents; sphere: (radius,)


@dataclass(frozen=True)
class PalmBox:
    """The box bounding the palm's collision boxes, in the palm frame [m].

    Attributes:
        lower, upper: (3,) corners; ``upper[0]`` is the palm's front face (+x is the palm normal).
    """

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    @property
    def front_x(self) -> float:
        return float(self.upper[0])

    @property
    def width(self) -> float:
        return float(self.upper[1] - self.lower[1])

    @property
    def length(self) -> float:
        return float(self.upper[2] - self.lower[2])

    @property
    def top_centre(self) -> NDArray[np.float64]:
        """The middle of the front face's top edge (toward the fingers): the origin of the thumb targets."""
        return np.array([self.upper[0], 0.5 * (self.lower[1] + self.upper[1]), self.upper[2]])


@dataclass(frozen=True)
class JointRoles:
    """What each finger joint does at the hand's reference posture (every joint at zero, inside its limits).

    Attributes:
        flexion: per non-thumb finger, the flexion joints (declared indices, base to tip).
        spread: per non-thumb finger, the spread joints (declared indices).
        sign: per joint, +1 or -1: the direction that flexes toward the palm (flexion joints) or spreads
            toward the thumb (spread joints); +1 for the thumb's and other joints.
    """

    flexion: dict[str, tuple[int, ...]]
    spread: dict[str, tuple[int, ...]]
    sign: NDArray[np.float64]


def _floats(text: str | None, count: int, what: str, *, default_zero: bool = False) -> NDArray[np.float64]:
    if text is None and default_zero:
        return np.zeros(count)
    try:
        values = np.array([float(v) for v in (text or "").split()])
    except ValueError:
        values = np.zeros(0)
    if values.shape != (count,):
        raise ModelError(f"{what}: expected {count} numbers, got {text!r}")
    return values


def _collision_shapes(hand: RobotHand) -> list[_Shape]:
    """The URDF's box and sphere collision shapes (other shapes and meshes are not read)."""
    urdf = hand.description.urdf_path
    try:
        root = ElementTree.parse(urdf).getroot()
    except (OSError, ElementTree.ParseError) as error:
        raise ModelError(f"URDF {urdf} cannot be read for its collision shapes: {error}") from None
    shapes = []
    for link in root.iter("link"):
        for collision in link.iter("collision"):
            origin = collision.find("origin")
            where = f"{urdf} link {link.get('name')} collision origin"
            xyz = _floats(origin.get("xyz") if origin is not None else None, 3, where, default_zero=True)
            rpy = _floats(origin.get("rpy") if origin is not None else None, 3, where, default_zero=True)
            placement = pin.SE3(pin.rpy.rpyToMatrix(*rpy), xyz)
            geometry = collision.find("geometry")
            box = geometry.find("box") if geometry is not None else None
            sphere = geometry.find("sphere") if geometry is not None else None
            if box is not None:
                shapes.append(_Shape(str(link.get("name")), "box", placement, _floats(box.get("size"), 3, f"{urdf} box")))
            elif sphere is not None:
                radius = _floats(sphere.get("radius"), 1, f"{urdf} sphere")
                shapes.append(_Shape(str(link.get("name")), "sphere", placement, radius))
    return shapes


class _Neutral:
    """Link placements in the palm frame at the URDF's zero posture."""

    def __init__(self, hand: RobotHand) -> None:
        model = hand.pinocchio_model
        self.model = model
        self.data = model.createData()
        pin.framesForwardKinematics(model, self.data, pin.neutral(model))
        palm = self.data.oMf[model.getFrameId(hand.description.palm_frame)]
        self.palm_inverse = palm.inverse()
        self.palm_is_world = bool(np.allclose(palm.homogeneous, np.eye(4), atol=1e-12))
        self.canonical = hand.canonical_from_palm  # a left hand's URDF palm frame mirrored into the right-looking one

    def link(self, name: str) -> tuple[pin.SE3, int] | None:
        """A link's placement in the palm frame and the joint that moves it (0: fixed to the palm)."""
        if not self.model.existFrame(name, pin.FrameType.BODY):
            return None
        frame_id = self.model.getFrameId(name, pin.FrameType.BODY)
        placement = self.data.oMf[frame_id]
        if not self.palm_is_world:
            placement = self.palm_inverse * placement
        return placement, int(self.model.frames[frame_id].parentJoint)

    def point(self, placement: pin.SE3, local: NDArray[np.float64]) -> NDArray[np.float64]:
        """A point fixed in a link, in the canonical palm frame (where the hand's keypoints are)."""
        return np.asarray(self.canonical @ (placement.rotation @ local + placement.translation))


def palm_box(hand: RobotHand) -> PalmBox:
    """The palm's extent: the bounding box of the collision boxes of every link fixed to the palm."""
    neutral = _Neutral(hand)
    corners = []
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    for shape in _collision_shapes(hand):
        found = neutral.link(shape.link)
        if shape.kind != "box" or found is None or found[1] != 0:
            continue
        link_placement, _ = found
        for sign in signs:
            corner = shape.placement.translation + shape.placement.rotation @ (sign * (0.5 * shape.size))
            corners.append(neutral.point(link_placement, corner))
    if not corners:
        raise ModelError(
            f"URDF {hand.description.urdf_path} gives the palm of {hand.name!r} no collision box (on the links fixed to "
            f"{hand.description.palm_frame!r}); the pose design needs one, or palm_box_m in a design file"
        )
    points = np.array(corners)
    return PalmBox(points.min(axis=0), points.max(axis=0))


def tip_radii(hand: RobotHand, fingers: list[str] | None = None) -> dict[str, float]:
    """Per finger with a tip keypoint (or those of ``fingers``), the radius of the collision sphere centred on it (URDF)."""
    neutral = _Neutral(hand)
    q = hand.from_pinocchio(pin.neutral(hand.pinocchio_model))
    tips = hand.keypoint_positions(q)
    spheres = []
    for shape in _collision_shapes(hand):
        found = neutral.link(shape.link)
        if shape.kind == "sphere" and found is not None:
            spheres.append((neutral.point(found[0], shape.placement.translation), float(shape.size[0])))
    radii = {}
    for finger, k in hand.fingertips.items():
        if fingers is not None and finger not in fingers:
            continue
        near = [r for centre, r in spheres if np.linalg.norm(centre - tips[k]) <= TIP_CENTRE_TOLERANCE_M]
        if not near:
            raise ModelError(
                f"the tip keypoint {hand.keypoint_names[k]!r} of finger {finger} of {hand.name!r} is not at the centre of a "
                f"collision sphere in URDF {hand.description.urdf_path}; the pose design needs each fingertip's radius "
                "(a sphere collision shape centred on the tip keypoint, or tip_radius_m in a design file)"
            )
        radii[finger] = near[0]
    return radii


def reference_posture(hand: RobotHand) -> NDArray[np.float64]:
    """Every joint at zero, moved inside its limits by the margin where zero lies outside them."""
    return np.clip(np.zeros(hand.n_joints), hand.lower_rad + MARGIN_RAD, hand.upper_rad - MARGIN_RAD)


def joint_roles(hand: RobotHand) -> JointRoles:
    """Classify each non-thumb finger joint by its axis at the reference posture.

    A joint whose axis is within 45 deg of the palm's lateral axis (y) flexes the finger; its sign is the
    one that moves the tip toward the palm side (+x). Any other joint spreads it (an abduction about the
    palm normal, or the Allegro's twist about the finger's own axis, which spreads a bent finger); its sign
    is the one that moves the tip toward the thumb (+y) with the finger half flexed, because a twist moves
    a straight finger's tip not at all.
    """
    q0 = reference_posture(hand)
    lower, upper = hand.lower_rad + MARGIN_RAD, hand.upper_rad - MARGIN_RAD
    sign = np.ones(hand.n_joints)
    flexion: dict[str, tuple[int, ...]] = {}
    spread: dict[str, tuple[int, ...]] = {}
    positions = np.empty((len(hand.keypoint_names), 3))
    jacobians = np.zeros((len(hand.keypoint_names), 3, hand.n_joints))
    axes = np.zeros_like(jacobians)
    hand.keypoint_kinematics_into(q0, positions, jacobians, axes)
    bent = q0.copy()
    for finger, joints in hand.fingers.items():
        if finger == "thumb" or finger not in hand.fingertips:
            continue
        k = hand.fingertips[finger]
        flex, other = [], []
        for j in range(joints.start, joints.stop):
            axis = axes[k, :, j]
            norm = float(np.linalg.norm(axis))
            if norm > 0 and abs(axis[1]) / norm >= _COS_45:
                flex.append(j)
                toward_palm = jacobians[k, 0, j]
                sign[j] = 1.0 if (toward_palm if abs(toward_palm) > 1e-9 else axis[1]) >= 0 else -1.0
                bent[j] = q0[j] + 0.5 * ((upper[j] if sign[j] > 0 else lower[j]) - q0[j])
            else:
                other.append(j)
        flexion[finger], spread[finger] = tuple(flex), tuple(other)
    hand.keypoint_kinematics_into(bent, positions, jacobians, axes)
    for finger, joints_ in spread.items():
        for j in joints_:
            toward_thumb = jacobians[hand.fingertips[finger], 1, j]
            sign[j] = -1.0 if toward_thumb < -1e-9 else 1.0
    return JointRoles(flexion, spread, sign)
