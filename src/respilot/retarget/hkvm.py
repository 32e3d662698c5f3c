"""HKVM: the hand keypoint vector matching base retargeter (paper eq. 1).

    q_o*(q_h) = argmin_q  sum_i ||r_i(q) - beta h_i(q_h)||^2 + gamma ||q||^2,  lower <= q <= upper

with the 10 DexPilot vectors, beta = 1.6, gamma = 0.0025 (the paper's cost, in both shipped presets).
The ``hkvm`` preset solves it by projected Newton with the exact Hessian (about 0.2 ms a frame); the
``hkvm_paper`` preset runs the paper's NLopt SLSQP within its 100 ms budget with no other stopping rule.
It is the shared vector-matching objective with every weight 2 and targets ``beta h``
(:mod:`respilot.retarget.vector_matching`). Warm start at the previous output; the first frame is solved
from the cold-start seeds. In the data path: HandFrame -> HKVM -> q_o* (then a residual, constraints, filter).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from respilot.config.vector_matching import HKVMConfig
from respilot.hands.robot import RobotHand
from respilot.retarget.vector_matching.retargeter import VectorMatchingRetargeter

__all__ = ["HKVMConfig", "HKVMRetargeter"]


class HKVMRetargeter(VectorMatchingRetargeter):
    """HKVM with warm start. ``retarget()`` uses the previous output as the initial guess."""

    name = "hkvm"
    config: HKVMConfig

    def __init__(self, hand: RobotHand, config: HKVMConfig | None = None) -> None:
        super().__init__(hand, config if config is not None else HKVMConfig())

    def _set_targets(self, human_vectors_m: NDArray[np.float64], q_init: NDArray[np.float64]) -> None:
        self.objective.set_scaled_targets(human_vectors_m, self.config.beta)
