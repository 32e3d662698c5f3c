"""Self-collision of a robot hand configuration: the collision proxies the fidelity evaluation scores and the
projection keeps apart (after the pipeline's q_c).

The proxies are the hand URDF's own collision geometry, checked by Pinocchio with its collision library
(coal): for the Allegro hand a box per link (palm included) and a 12 mm sphere at each fingertip,
centred on the tip keypoint. Only proxies of different groups are paired (a group is a finger or the
palm): a finger's links always touch each other at their joints. Two kinds of pairs are left out as
structural: the palm with a finger's root link (mounted on it), and any pair whose proxies already
overlap in the open hand (q = 0; on the Allegro hand the thumb's rotary base against the palm box).

A frame is in self-collision when some checked pair interpenetrates by more than ``penetration_m``
(default 1 mm, above the proxies' grazing contacts). The fingers of an active pinch are exempt from
each other where they are meant to meet (:func:`pinch_exempt`): the distal link and tip proxies of the
thumb and the pinching finger (touching there is the point of a pinch), and those of two fingers that
pinch together.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from respilot.errors import ModelError
from respilot.hands.robot import RobotHand

PALM = "palm"
DEFAULT_PENETRATION_M = 0.001


@dataclass(frozen=True)
class Contact:
    """One interpenetrating pair: the proxies' names, their groups and the depth [m] (positive)."""

    first: str
    second: str
    groups: tuple[str, str]
    depth_m: float


class SelfCollisionModel:
    """The hand's collision proxies and the pairs to check.

    Args:
        hand: the robot hand (its URDF must carry collision geometry).
        penetration_m: interpenetration depth above which a pair counts as colliding.

    Raises:
        ModelError: the URDF has no collision geometry, or none on two different groups.
    """

    def __init__(self, hand: RobotHand, *, penetration_m: float = DEFAULT_PENETRATION_M) -> None:
        if not penetration_m >= 0.0:
            raise ModelError(f"penetration_m must be non-negative, got {penetration_m}")
        self.hand = hand
        self.penetration_m = float(penetration_m)
        self._model = hand.pinocchio_model
        self._data = self._model.createData()
        urdf = str(hand.description.urdf_path)
        geometry = pin.buildGeomFromUrdf(self._model, urdf, pin.COLLISION)
        finger_of_joint = {joint: finger for finger, joints in hand.description.fingers.items() for joint in joints}
        last_joint = {joints[-1] for joints in hand.description.fingers.values()}
        root_joint = {joint for joints in hand.description.fingers.values() for joint in joints[:2]}
        self.names: list[str] = []
        self.groups: list[str] = []
        distal: list[bool] = []
        rooted: list[bool] = []
        for item in geometry.geometryObjects:
            joint = self._model.names[item.parentJoint]
            self.names.append(item.name)
            self.groups.append(PALM if item.parentJoint == 0 else finger_of_joint.get(joint, joint))
            distal.append(joint in last_joint)
            rooted.append(joint in root_joint)
        candidates = [
            (a, b)
            for a in range(len(self.names))
            for b in range(a + 1, len(self.names))
            if self.groups[a] != self.groups[b]
            and not (self.groups[a] == PALM and rooted[b])
            and not (self.groups[b] == PALM and rooted[a])
        ]
        if not candidates:
            raise ModelError(f"URDF {urdf} has no collision geometry on two different fingers or the palm")
        for a, b in candidates:
            geometry.addCollisionPair(pin.CollisionPair(a, b))
        self._geometry = geometry
        self._geometry_data = pin.GeometryData(geometry)
        open_hand = self.distances_m(np.zeros(hand.n_joints))
        keep = [k for k, distance in enumerate(open_hand) if distance >= -self.penetration_m]
        geometry.removeAllCollisionPairs()
        self.pairs: list[tuple[int, int]] = [candidates[k] for k in keep]
        self.excluded_open: list[tuple[str, str]] = [
            (self.names[candidates[k][0]], self.names[candidates[k][1]]) for k in range(len(candidates)) if k not in keep
        ]
        for a, b in self.pairs:
            geometry.addCollisionPair(pin.CollisionPair(a, b))
        self._geometry_data = pin.GeometryData(geometry)
        self._distal = distal

    @property
    def geometry(self) -> pin.GeometryModel:
        """The proxies as a Pinocchio geometry model, with the checked pairs as its collision pairs (same order)."""
        return self._geometry

    @property
    def fingertip_radii_m(self) -> dict[str, float]:
        """Per finger, the radius [m] of the sphere proxy on its last link (the fingertip; 0.012 on the Allegro
        hand), for the fingers that have one."""
        radii: dict[str, float] = {}
        for item, group, distal in zip(self._geometry.geometryObjects, self.groups, self._distal, strict=True):
            radius = getattr(item.geometry, "radius", None)
            if distal and type(item.geometry).__name__ == "Sphere" and radius is not None:
                radii[group] = max(radii.get(group, 0.0), float(radius))
        return radii

    @property
    def distal(self) -> tuple[bool, ...]:
        """Per proxy: whether it sits on a finger's last link (the distal link or its tip)."""
        return tuple(self._distal)

    def distances_m(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n_pairs,) signed distances of the checked pairs at ``q`` (declared joint order) [m]; negative: overlap."""
        pin.computeDistances(self._model, self._data, self._geometry, self._geometry_data, self.hand.to_pinocchio(q))
        return np.array([result.min_distance for result in self._geometry_data.distanceResults])

    def contacts(self, q: NDArray[np.float64], pinching: Collection[str] = ()) -> list[Contact]:
        """The pairs interpenetrating deeper than ``penetration_m`` at ``q``, except where the thumb meets a
        finger in ``pinching`` (their distal link and tip proxies)."""
        found = []
        for (a, b), distance in zip(self.pairs, self.distances_m(q), strict=True):
            if distance >= -self.penetration_m or self._exempt(a, b, pinching):
                continue
            found.append(Contact(self.names[a], self.names[b], (self.groups[a], self.groups[b]), float(-distance)))
        return found

    def _exempt(self, a: int, b: int, pinching: Collection[str]) -> bool:
        return pinch_exempt(self._distal[a] and self._distal[b], self.groups[a], self.groups[b], pinching)


def pinch_exempt(distal: bool, first: str, second: str, pinching: Collection[str]) -> bool:
    """Whether two proxies (of groups ``first`` and ``second``, ``distal``: both a distal link or tip) may
    touch while the fingers ``pinching`` pinch: the thumb and a pinching finger meet there, and so do two
    fingers pinching together (each held at the pinch distance from the thumb's tip, their tips meet at
    the object: on the Allegro hand two tips 10 mm from the thumb's are at most 20 mm apart, closer than
    the 24 mm their spheres need)."""
    if not distal:
        return False
    if "thumb" in (first, second):
        return first in pinching or second in pinching
    return first in pinching and second in pinching
