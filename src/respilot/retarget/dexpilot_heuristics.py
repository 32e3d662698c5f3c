"""DexPilot's heuristics as targets and weights of the shared vector-matching objective (Handa et al. 2019).

- finger->thumb vectors (set S1): while *projected* (the operator pinches that finger with the thumb),
  ``s = 200`` and ``f = eta1 = 1e-4 m``: the robot fingertips are snapped together. Otherwise ``s = 1``,
  ``f = beta d``.
- finger->finger vectors (set S2) whose two fingers are both projected (both pinching the thumb):
  ``s = 400``, ``f = eta2 = 0.03 m``, which keeps the two pinching fingers apart. Otherwise ``s = 1``,
  ``f = beta d``.
- the other vectors (wrist->tip): ``s = 10`` (as a widely used implementation weights them), ``f = beta d``.

Targets are ``f_i rhat_i`` with ``rhat_i = h_i / ||h_i||`` the direction of the operator's vector and
``d_i = ||h_i||`` its length; the weights are the objective's ``w = s``. The projection state of each
finger->thumb vector is kept by :class:`~respilot.retarget.dexpilot.DexPilotRetargeter` (hysteresis).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from respilot.config.vector_matching import DexPilotConfig
from respilot.hands.robot import RobotHand

__all__ = ["DexPilotTargets", "VectorRoles"]

_DEGENERATE_M = 1e-9  # an operator vector shorter than this has no usable direction


class VectorRoles:
    """Which vectors are finger->thumb (S1), finger->finger (S2) and the rest, from keypoint names.

    Attributes:
        s1: indices of the finger->thumb vectors (one endpoint the thumb's tip, the other a fingertip).
        s2: indices of the finger->finger vectors (both endpoints fingertips, neither the thumb's).
        s2_pairs: for each S2 vector, the positions in ``s1`` of its two fingers' finger->thumb vectors
            (-1 where a finger has none; such an S2 vector is never projected).
        other: indices of the remaining vectors (wrist->tip).
    """

    def __init__(self, hand: RobotHand, pairs: tuple[tuple[str, str], ...], thumb: str = "thumb") -> None:
        finger_of = {hand.keypoint_names[k]: finger for finger, k in hand.fingertips.items()}
        s1: list[int] = []
        s1_finger: dict[str, int] = {}
        s2: list[int] = []
        s2_fingers: list[tuple[str, str]] = []
        other: list[int] = []
        for i, (origin, target) in enumerate(pairs):
            a, b = finger_of.get(origin), finger_of.get(target)
            if a is None or b is None:
                other.append(i)
            elif thumb in (a, b):
                finger = b if a == thumb else a
                if finger not in s1_finger:  # the first vector of a finger drives its pinch state
                    s1_finger[finger] = len(s1)
                s1.append(i)
            else:
                s2.append(i)
                s2_fingers.append((a, b))
        self.s1 = np.array(s1, dtype=np.intp)
        self.s2 = np.array(s2, dtype=np.intp)
        self.s2_pairs = np.array([[s1_finger.get(a, -1), s1_finger.get(b, -1)] for a, b in s2_fingers], dtype=np.intp)
        self.s2_pairs = self.s2_pairs.reshape(-1, 2)
        self.other = np.array(other, dtype=np.intp)


class DexPilotTargets:
    """Targets and weights of the DexPilot cost from the operator's vectors and the projection state."""

    def __init__(self, hand: RobotHand, pairs: tuple[tuple[str, str], ...], config: DexPilotConfig) -> None:
        self.config = config
        self.roles = roles = VectorRoles(hand, pairs)
        v = len(pairs)
        self.base_weights = np.ones(v)
        self.base_weights[roles.other] = config.wrist_weight
        self._projected_weights = self.base_weights.copy()
        self._projected_weights[roles.s1] = config.s1_weight
        self._projected_weights[roles.s2] = config.s2_weight
        self._projected_lengths = np.zeros(v)
        self._projected_lengths[roles.s1] = config.eta1_m
        self._projected_lengths[roles.s2] = config.eta2_m
        self._s2_enabled = config.projection and config.collision_avoidance and roles.s2.size > 0
        self._padded = np.zeros(roles.s1.size + 1, dtype=bool)  # last entry stays False (index -1)
        self.targets = np.zeros((v, 3))
        self.weights = self.base_weights.copy()

    def s2_projected(self, s1_projected: NDArray[np.bool_], human_vectors_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(len(S2),) which finger->finger vectors are projected, given the finger->thumb state."""
        roles = self.roles
        if not self._s2_enabled:
            return np.zeros(roles.s2.size, dtype=bool)
        padded = self._padded
        padded[:-1] = s1_projected
        both = padded[roles.s2_pairs[:, 0]] & padded[roles.s2_pairs[:, 1]]
        if self.config.s2_max_human_m is not None and both.any():
            both &= np.linalg.norm(human_vectors_m[roles.s2], axis=1) < self.config.s2_max_human_m
        return both

    def projection_mask(self, s1_projected: NDArray[np.bool_] | None, human_vectors_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(V,) which vectors are projected (S1 by the given state, S2 when both its fingers are)."""
        mask = np.zeros(len(self.base_weights), dtype=bool)
        if s1_projected is None or not self.config.projection or not np.any(s1_projected):
            return mask
        mask[self.roles.s1] = s1_projected
        mask[self.roles.s2] = self.s2_projected(s1_projected, human_vectors_m)
        return mask

    def update(
        self,
        human_vectors_m: NDArray[np.float64],
        s1_projected: NDArray[np.bool_] | None,
        fallback_directions: NDArray[np.float64] | None = None,
    ) -> None:
        """Set :attr:`targets` (V, 3) and :attr:`weights` (V,) for the operator's (V, 3) vectors.

        Args:
            s1_projected: (len(S1),) projection state (None: nothing projected).
            fallback_directions: (V, 3) directions for projected vectors whose operator vector is too short
                to have one (e.g. the robot's current vectors); without them such targets are zero.
        """
        human = np.asarray(human_vectors_m, dtype=np.float64)
        mask = self.projection_mask(s1_projected, human)
        np.multiply(human, self.config.beta, out=self.targets)
        if not mask.any():
            self.weights[:] = self.base_weights
            return
        self.weights[:] = np.where(mask, self._projected_weights, self.base_weights)
        rows = np.flatnonzero(mask)
        directions = human[rows]
        norms = np.sqrt(np.einsum("vc,vc->v", directions, directions))
        short = norms < _DEGENERATE_M
        if short.any():
            if fallback_directions is not None:
                directions[short] = fallback_directions[rows[short]]
                norms[short] = np.linalg.norm(directions[short], axis=1)
            short = norms < _DEGENERATE_M
            directions[short] = 0.0
            norms[short] = 1.0
        self.targets[rows] = directions * (self._projected_lengths[rows] / norms)[:, None]

    @staticmethod
    def has_degenerate(human_vectors_m: NDArray[np.float64]) -> bool:
        """Whether some operator vector is too short to have a direction."""
        return bool((np.linalg.norm(human_vectors_m, axis=1) < _DEGENERATE_M).any())
