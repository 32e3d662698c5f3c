"""The pose solver: one hand's pose found by intent (a pinch, a grasp, a thumb target), on the robot or the human.

Third step of designing a pose library (:mod:`respilot.calibration.design`): the builder asks both
hands for the same intent and this module solves it on each with the same rules, SLSQP from three
starts inside the bounds: touching tips (robot: the fingertip spheres in contact; human: pad to pad),
fingertips clear of the palm, the pinch point as near to or as far from the palm as the hand allows,
the pinching links kept a capsule diameter apart on the robot, the pinching finger's spread within
10 deg on the human. The robot side takes its numbers from :class:`~.parameters.DesignParameters`; the
human side is the parametric human hand of the library's nominal size.

The human side does not depend on the robot, so its solutions are kept for the process: designing a
second hand's library solves only the robot side. Tip positions are memoised per configuration because
SLSQP evaluates the cost and every constraint at the same points; that changes no value.
"""

from __future__ import annotations

import abc
import functools
import itertools
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.optimize import minimize

from respilot.calibration.design.geometry import MARGIN_RAD
from respilot.calibration.design.parameters import DesignParameters
from respilot.errors import ModelError
from respilot.glove import DIGIT_SLICES, HUMAN_RANGE_RAD
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand

__all__ = ["HUMAN_HAND", "HumanSide", "RobotSide", "Side", "human_side"]

HUMAN_HAND = HumanHand(0.19, 0.085)
"""The nominal human hand the library's human configurations are designed on (the paper's adult size)."""
HUMAN_TOUCH_M = 0.012  # pad to pad
HUMAN_PALM_FRONT_X = 0.025  # keypoints lie on the bones, about a finger-thickness from the skin
HUMAN_TIPS = {"thumb": 4, "index": 8, "middle": 12, "ring": 16, "pinky": 20}
PINCH_SPREAD_DEG = 10.0
_MEMO_SIZE = 4096
_LINK_STEPS = np.linspace(0.0, 1.0, 5)[:, None]  # five points per link, both ends included

Array = NDArray[np.float64]
Constraint = tuple[str, Callable[[Array], Any]]


class Side(abc.ABC):
    """One hand's pose solver: variables, their bounds, tips, touch distance, palm face (see the module docstring)."""

    spread_limited = False
    lower: Array
    upper: Array

    def __init__(self) -> None:
        self._tips: dict[bytes, dict[str, Array]] = {}

    @abc.abstractmethod
    def describe(self) -> str:
        """What to call this hand in an error."""

    @abc.abstractmethod
    def slice(self, finger: str) -> slice:
        """The variables of ``finger`` (robot joints or glove channels)."""

    @abc.abstractmethod
    def finger_base(self, finger: str) -> Array:
        """Where ``finger`` leaves the palm: the origin of its near pinch."""

    @abc.abstractmethod
    def palm_centre(self) -> Array:
        """The point its far pinches are pushed away from."""

    @abc.abstractmethod
    def touch(self, a: str, b: str) -> float:
        """Tip keypoint distance of two touching tips."""

    @abc.abstractmethod
    def palm_x(self, finger: str) -> float:
        """The least palm-normal coordinate of ``finger``'s tip keypoint clear of the palm."""

    @abc.abstractmethod
    def _compute_tips(self, x: Array) -> dict[str, Array]:
        """Tip keypoints of configuration ``x`` (palm frame) by finger."""

    @abc.abstractmethod
    def links_apart(self, pairs: list[tuple[str, str]]) -> Constraint:
        """The constraint that keeps each pair of fingers from passing through each other."""

    def tips(self, x: Array) -> dict[str, Array]:
        key = x.tobytes()
        found = self._tips.get(key)
        if found is None:
            if len(self._tips) >= _MEMO_SIZE:
                self._tips.clear()
            found = self._tips[key] = self._compute_tips(x)
        return found

    def solve(
        self,
        base: Array,
        fingers: list[str],
        cost: Callable[[Array], Any],
        constraints: list[Constraint],
        *,
        spread_deg: float | None = None,
    ) -> Array:
        index = np.concatenate([np.arange(len(self.lower))[self.slice(f)] for f in fingers])
        lower, upper = self.lower.copy(), self.upper.copy()
        if spread_deg is not None and self.spread_limited:
            for f in fingers:
                if f != "thumb":
                    first = self.slice(f).start
                    lower[first] = max(lower[first], -np.deg2rad(spread_deg))
                    upper[first] = min(upper[first], np.deg2rad(spread_deg))

        def full(z: Array) -> Array:
            x = base.copy()
            x[index] = z
            return x

        best = None
        for start_fraction in (0.3, 0.5, 0.7):
            start = np.clip(
                self.lower[index] + start_fraction * (self.upper[index] - self.lower[index]), self.lower[index], self.upper[index]
            )
            result = minimize(
                lambda z: cost(full(z)) + 1e-4 * np.sum((z - base[index]) ** 2),
                start,
                method="SLSQP",
                bounds=list(zip(lower[index], upper[index], strict=True)),
                constraints=[{"type": kind, "fun": (lambda z, g=g: g(full(z)))} for kind, g in constraints],
                options={"maxiter": 500, "ftol": 1e-12},
            )
            feasible = all(
                np.all(g(full(result.x)) >= -1e-6) if kind == "ineq" else np.all(np.abs(g(full(result.x))) < 1e-5)
                for kind, g in constraints
            )
            if feasible and (best is None or result.fun < best[0]):
                best = (result.fun, full(result.x))
        if best is None:
            raise ModelError(f"no feasible solution for {', '.join(fingers)} on {self.describe()}")
        return best[1]

    def clear_of_palm(self, fingers: list[str]) -> Constraint:
        return ("ineq", lambda x: np.array([self.tips(x)[f][0] - self.palm_x(f) for f in fingers]))

    def pinch(self, base: Array, finger: str, where: str, half_target: Array | None = None) -> Array:
        """Thumb and ``finger`` touching, the pinch point ``near`` the finger's base, ``far`` from the palm
        centre, or at ``half_target`` (``half``)."""
        fingers = ["thumb", finger]
        touching: Constraint = (
            "eq",
            lambda x: np.linalg.norm(self.tips(x)["thumb"] - self.tips(x)[finger]) - self.touch("thumb", finger),
        )

        def centre(x: Array) -> Array:
            tips = self.tips(x)
            return 0.5 * (tips["thumb"] + tips[finger])

        origin = self.finger_base(finger)
        constraints = [touching, self.clear_of_palm(fingers)]
        if isinstance(self, RobotSide):
            constraints.append(self.links_apart([("thumb", finger)]))
        if where == "near":
            return self.solve(
                base, fingers, lambda x: np.linalg.norm(centre(x) - origin) ** 2, constraints, spread_deg=PINCH_SPREAD_DEG
            )
        if where == "far":
            palm = self.palm_centre()
            return self.solve(
                base, fingers, lambda x: -np.linalg.norm(centre(x) - palm), constraints, spread_deg=PINCH_SPREAD_DEG
            )
        assert half_target is not None
        return self.solve(
            base, fingers, lambda x: np.sum((centre(x) - half_target) ** 2), constraints, spread_deg=PINCH_SPREAD_DEG
        )

    def pinch_family(self, base: Array, finger: str) -> dict[str, Array]:
        """The near, half and far pinches of ``finger``; ``half`` aims at the midpoint of the other two's pinch points."""
        near = self.pinch(base, finger, "near")
        far = self.pinch(base, finger, "far")
        centre = {k: 0.5 * (self.tips(v)["thumb"] + self.tips(v)[finger]) for k, v in (("near", near), ("far", far))}
        half = self.pinch(base, finger, "half", 0.5 * (centre["near"] + centre["far"]))
        return {"near": near, "half": half, "far": far}

    def thumb_at(self, base: Array, target: Array) -> Array:
        return self.solve(
            base, ["thumb"], lambda x: np.sum((self.tips(x)["thumb"] - target) ** 2), [self.clear_of_palm(["thumb"])]
        )

    def grasp(self, base: Array, fingers: list[str]) -> Array:
        """All of ``fingers`` pinched together with the thumb (tripod / quadpod), near the middle of the workspace."""
        others = [f for f in fingers if f != "thumb"]
        touching: Constraint = (
            "ineq",
            lambda x: np.array(
                [1.5 * self.touch("thumb", f) - np.linalg.norm(self.tips(x)["thumb"] - self.tips(x)[f]) for f in others]
            ),
        )
        pairs = [(a, b) for i, a in enumerate(fingers) for b in fingers[i + 1 :]]
        return self.solve(
            base,
            fingers,
            lambda x: sum(np.linalg.norm(self.tips(x)["thumb"] - self.tips(x)[f]) ** 2 for f in others),
            [touching, self.clear_of_palm(fingers), self.links_apart(pairs)],
        )


class RobotSide(Side):
    """The robot hand: its joints 0.03 rad inside their limits, its fingertip spheres, its palm box."""

    def __init__(self, hand: RobotHand, parameters: DesignParameters) -> None:
        super().__init__()
        self.hand, self.parameters = hand, parameters
        self.lower, self.upper = hand.lower_rad + MARGIN_RAD, hand.upper_rad - MARGIN_RAD
        model = hand.pinocchio_model
        self._data = model.createData()
        pin.framesForwardKinematics(model, self._data, pin.neutral(model))
        palm = self._data.oMf[model.getFrameId(hand.description.palm_frame)]
        self._palm_inverse = palm.inverse()
        self._palm_is_world = bool(np.allclose(palm.homogeneous, np.eye(4), atol=1e-12))
        tip_specs = {spec.finger: spec for spec in hand.description.keypoints if spec.finger is not None}
        # Each finger's link proxy runs from the origins of its last two joints to its tip keypoint.
        self._chains: dict[str, tuple[list[int], int, Array]] = {}
        for finger, joints in parameters.chains.items():
            if finger in tip_specs:
                spec = tip_specs[finger]
                self._chains[finger] = (
                    [model.getFrameId(j) for j in joints],
                    model.getFrameId(spec.frame),
                    np.array(spec.offset_m),
                )
        self._links: dict[bytes, dict[str, Array]] = {}

    def describe(self) -> str:
        return f"robot hand {self.hand.name!r}"

    def slice(self, finger: str) -> slice:
        return self.hand.fingers[finger]

    def _palm(self, point: Array) -> Array:
        """A point of the URDF's root frame in the canonical palm frame (mirrored for a left hand)."""
        if not self._palm_is_world:
            point = self._palm_inverse.rotation @ point + self._palm_inverse.translation
        return np.asarray(self.hand.canonical_from_palm @ point)

    def finger_base(self, finger: str) -> Array:
        """Where the finger leaves the palm: its first joint at the URDF's zero posture."""
        model = self.hand.pinocchio_model
        data = model.createData()
        pin.framesForwardKinematics(model, data, self.hand.to_pinocchio(np.zeros(self.hand.n_joints)))
        first = self.hand.joint_names[self.hand.fingers[finger].start]
        return self._palm(data.oMi[model.getJointId(first)].translation.copy())

    def palm_centre(self) -> Array:
        return np.zeros(3)

    def touch(self, a: str, b: str) -> float:
        return self.parameters.touch_m(a, b)

    def palm_x(self, finger: str) -> float:
        return self.parameters.palm_x_m(finger)

    def _compute_tips(self, x: Array) -> dict[str, Array]:
        positions = self.hand.keypoint_positions(x)
        return {f: positions[k] for f, k in self.hand.fingertips.items()}

    def link_points(self, q: Array, finger: str) -> Array:
        """Points along a finger's last links (palm frame), for a capsule collision proxy."""
        key = q.tobytes()
        cached = self._links.get(key)
        if cached is None:
            if len(self._links) >= _MEMO_SIZE:
                self._links.clear()
            model = self.hand.pinocchio_model
            pin.framesForwardKinematics(model, self._data, self.hand.to_pinocchio(q))
            cached = {}
            for f, (joint_frames, tip_frame, offset) in self._chains.items():
                ends = [self._data.oMf[fid].translation for fid in joint_frames]
                tip = self._data.oMf[tip_frame]
                ends.append(tip.translation if not offset.any() else tip.rotation @ offset + tip.translation)
                links = list(itertools.pairwise(ends))
                (a0, b0), rest = links[0], links[1:]
                segments = [a0 + _LINK_STEPS * (b0 - a0)] + [a + _LINK_STEPS[1:] * (b - a) for a, b in rest]
                points = np.vstack(segments)
                if not self._palm_is_world:
                    points = points @ self._palm_inverse.rotation.T + self._palm_inverse.translation
                points = points @ self.hand.canonical_from_palm.T
                cached[f] = points
            self._links[key] = cached
        return cached[finger]

    def links_apart(self, pairs: list[tuple[str, str]]) -> Constraint:
        """The last links of each pair stay a capsule diameter apart (no interpenetration beyond the tip contact)."""

        def gaps(x: Array) -> Array:
            out = []
            for a, b in pairs:
                pa, pb = self.link_points(x, a), self.link_points(x, b)
                out.append(np.linalg.norm(pa[:, None] - pb[None], axis=-1).ravel() - self.parameters.link_clearance_m(a, b))
            return np.concatenate(out)

        return ("ineq", gaps)


class HumanSide(Side):
    """The parametric human hand: its range of motion, pad-to-pad touch, keypoints a finger-thickness from the skin."""

    spread_limited = True

    def __init__(self, human: HumanHand) -> None:
        super().__init__()
        self.human = human
        self.lower, self.upper = HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1]
        self._solved: dict[tuple[Any, ...], Any] = {}

    def describe(self) -> str:
        return "the human hand"

    def slice(self, finger: str) -> slice:
        return DIGIT_SLICES[finger]

    def finger_base(self, finger: str) -> Array:
        """Where the digit leaves the palm: its MCP (thumb: CMC) at rest."""
        return self.human.keypoints(np.zeros(20))[HUMAN_TIPS[finger] - 3]

    def palm_centre(self) -> Array:
        return self.human.keypoints(np.zeros(20))[9] * [0, 0, 0.5]

    def touch(self, a: str, b: str) -> float:
        return HUMAN_TOUCH_M

    def palm_x(self, finger: str) -> float:
        return HUMAN_PALM_FRONT_X

    def _compute_tips(self, x: Array) -> dict[str, Array]:
        keypoints = self.human.keypoints(x)
        return {f: keypoints[i] for f, i in HUMAN_TIPS.items()}

    def links_apart(self, pairs: list[tuple[str, str]]) -> Constraint:
        """The tips of each pair stay a pad apart."""
        return ("ineq", lambda x: np.array([np.linalg.norm(self.tips(x)[a] - self.tips(x)[b]) - HUMAN_TOUCH_M for a, b in pairs]))

    def _once(self, key: tuple[Any, ...], solve: Callable[[], Any]) -> Any:
        if key not in self._solved:
            self._solved[key] = solve()
        found = self._solved[key]
        return {k: v.copy() for k, v in found.items()} if isinstance(found, dict) else found.copy()

    def pinch_family(self, base: Array, finger: str) -> dict[str, Array]:
        return self._once(("pinch", finger, base.tobytes()), lambda: super(HumanSide, self).pinch_family(base, finger))

    def grasp(self, base: Array, fingers: list[str]) -> Array:
        return self._once(("grasp", tuple(fingers), base.tobytes()), lambda: super(HumanSide, self).grasp(base, fingers))

    def thumb_at(self, base: Array, target: Array) -> Array:
        key = ("thumb", target.tobytes(), base.tobytes())
        return self._once(key, lambda: super(HumanSide, self).thumb_at(base, target))


@functools.lru_cache(maxsize=4)
def human_side(length_m: float = HUMAN_HAND.hand_length_m, breadth_m: float = HUMAN_HAND.hand_breadth_m) -> HumanSide:
    """The human solver for a hand size, shared by every design in the process (its solutions are kept)."""
    return HumanSide(HumanHand(length_m, breadth_m))
