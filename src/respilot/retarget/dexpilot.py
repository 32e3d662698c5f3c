"""DexPilot: keypoint vector matching with pinch projection and collision avoidance (Handa et al. 2019).

    C(q) = 1/2 sum_i s_i ||r_i(q) - f_i rhat_i||^2 + gamma ||q||^2,   lower <= q <= upper

with the 10 HKVM / DexPilot vectors; the heuristics that choose ``s_i`` and ``f_i`` are in
:mod:`respilot.retarget.dexpilot_heuristics`, the objective and solvers are HKVM's
(:mod:`respilot.retarget.vector_matching`). The paper gives no projection threshold; as a widely used
implementation, each finger->thumb vector latches on when the operator's distance drops below 0.03 m
and off when it rises above 0.05 m (hysteresis, kept here per vector). ``beta = 1.6`` and
``gamma = 0.0025`` are HKVM's.

Note the regulariser: DexPilot's vector term carries a factor 1/2 that HKVM's (paper eq. 1) does not, so
with the same gamma the ``||q||^2`` pull is twice as strong relative to unit-weight vectors as in HKVM
(the wrist weight of 10 more than compensates for those vectors). With all weights 1, no projection and
``gamma_dexpilot = gamma_hkvm / 2`` the cost is exactly half of HKVM's.

The optional first-order low-pass filter on the output (``filter_alpha``) is off in the ``dexpilot``
preset: respilot's pipeline filters downstream, and filtering twice would add lag. The warm start is
the previous *solution*, not the filtered output (as in that implementation).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from respilot.config.vector_matching import DexPilotConfig
from respilot.hands.robot import RobotHand
from respilot.retarget.dexpilot_heuristics import DexPilotTargets, VectorRoles
from respilot.retarget.vector_matching.retargeter import VectorMatchingRetargeter

__all__ = ["DexPilotConfig", "DexPilotRetargeter", "VectorRoles"]


class DexPilotRetargeter(VectorMatchingRetargeter):
    """DexPilot with warm start and per-vector pinch hysteresis.

    ``retarget()`` updates the projection state of each finger->thumb vector from the operator's
    distances, solves from the previous solution and (optionally) low-pass filters the output.
    """

    name = "dexpilot"
    config: DexPilotConfig

    def __init__(self, hand: RobotHand, config: DexPilotConfig | None = None) -> None:
        super().__init__(hand, config if config is not None else DexPilotConfig())
        self.heuristics = DexPilotTargets(hand, self.vectors.pairs, self.config)
        self.objective.set_weights(self.heuristics.base_weights)
        self._projected = np.zeros(self.heuristics.roles.s1.size, dtype=bool)

    # ------------------------------------------------------------------------------------------ state
    def reset(self) -> None:
        super().reset()
        self._projected[:] = False

    @property
    def projected(self) -> NDArray[np.bool_]:
        """(len(S1),) current projection state of the finger->thumb vectors, in vector order."""
        return self._projected.copy()

    def set_projected(self, projected: NDArray[np.bool_]) -> None:
        """Set the projection state (a stateless reference solve with another state, e.g. a benchmark)."""
        self._projected[:] = np.asarray(projected, dtype=bool)

    def update_projection(self, human_vectors_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Advance the hysteresis of each finger->thumb vector with the operator's (V, 3) vectors."""
        if not self.config.projection:
            self._projected[:] = False
            return self.projected
        distances = np.linalg.norm(np.asarray(human_vectors_m)[self.heuristics.roles.s1], axis=1)
        self._projected[distances < self.config.project_on_m] = True
        self._projected[distances > self.config.project_off_m] = False
        return self.projected

    # ------------------------------------------------------------------------------------- the hooks
    def _advance(self, human_vectors_m: NDArray[np.float64]) -> None:
        self.update_projection(human_vectors_m)

    def _set_targets(self, human_vectors_m: NDArray[np.float64], q_init: NDArray[np.float64]) -> None:
        fallback = None
        if self._projected.any() and DexPilotTargets.has_degenerate(human_vectors_m):
            fallback = self.vectors.robot(self.hand.keypoint_positions(self.hand.clip(q_init)))
        self.heuristics.update(human_vectors_m, self._projected, fallback)
        self.objective.set_targets(self.heuristics.targets, self.heuristics.weights)

    def _output(self, solution: NDArray[np.float64], first: bool) -> NDArray[np.float64]:
        alpha = self.config.filter_alpha
        if alpha is None or first:
            return solution
        return self.hand.clip(self._last_output + alpha * (solution - self._last_output))
