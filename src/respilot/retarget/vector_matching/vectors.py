"""Keypoint vectors: pairs of keypoints whose difference vectors HKVM and DexPilot match.

A vector "a -> b" is ``p_b - p_a``, on the robot from its named keypoints, on the human from the
corresponding MediaPipe keypoints (declared per robot keypoint in the hand description). The pairs are
given by robot keypoint names, so nothing here is specific to one hand.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from respilot.config.vector_matching import DEXPILOT_VECTORS
from respilot.errors import ConfigError, UnknownNameError
from respilot.frames import keypoint_index
from respilot.hands.robot import RobotHand


class KeypointVectors:
    """A set of keypoint vectors on one robot hand and the matching human ones.

    Attributes:
        pairs: the (origin, target) robot keypoint names.
        incidence: (V, K) matrix with +1 at each vector's target keypoint and -1 at its origin, so that
            ``incidence @ positions`` is the (V, 3) array of robot vectors.
    """

    def __init__(self, hand: RobotHand, pairs: Sequence[tuple[str, str]] = DEXPILOT_VECTORS) -> None:
        if not pairs:
            raise ConfigError("at least one keypoint vector is needed")
        self.pairs = tuple((str(a), str(b)) for a, b in pairs)
        for origin, target in self.pairs:
            if origin == target:
                raise ConfigError(f"keypoint vector {origin} -> {target} has the same origin and target")
        _check_keypoints(hand, self.pairs)
        self.incidence = np.zeros((len(self.pairs), len(hand.keypoint_names)))
        human_origin, human_target = [], []
        for v, (origin, target) in enumerate(self.pairs):
            self.incidence[v, hand.keypoint_index(origin)] -= 1.0
            self.incidence[v, hand.keypoint_index(target)] += 1.0
            human_origin.append(keypoint_index(hand.human_keypoint(origin)))
            human_target.append(keypoint_index(hand.human_keypoint(target)))
        self._human_origin = np.array(human_origin)
        self._human_target = np.array(human_target)

    def __len__(self) -> int:
        return len(self.pairs)

    def human(self, keypoints_palm_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """(V, 3) human vectors [m] from (21, 3) (or (N, 21, 3) -> (N, V, 3)) canonical keypoints."""
        points = np.asarray(keypoints_palm_m)
        return points[..., self._human_target, :] - points[..., self._human_origin, :]

    def robot(self, positions_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """(V, 3) robot vectors [m] from (K, 3) keypoint positions."""
        return self.incidence @ positions_m


class MissingVectorKeypointError(UnknownNameError, ConfigError):
    """Settings whose keypoint vectors name a keypoint the hand does not have (a preset written for another hand)."""

    def __init__(self, kind: str, name: str, known: Sequence[str], message: str | None = None) -> None:
        super().__init__(kind, name, known)
        if message is not None:
            self.args = (message,)


def _check_keypoints(hand: RobotHand, pairs: tuple[tuple[str, str], ...]) -> None:
    """Raise naming the keypoint the hand lacks (the factory adds which preset the vectors came from)."""
    known = hand.keypoint_names
    for name in (name for pair in pairs for name in pair):
        if name not in known:
            raise MissingVectorKeypointError(
                "keypoint",
                name,
                known,
                f"the keypoint vectors use robot keypoint {name!r}, which hand {hand.name!r} lacks (unknown keypoint {name!r}; "
                f"its keypoints: {', '.join(known)}); give settings whose vectors name only these",
            )
