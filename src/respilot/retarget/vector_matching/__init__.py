"""Keypoint vector matching, shared by HKVM and DexPilot: the vectors, the objective, the solvers, the loop.

One copy of each: :class:`KeypointVectors` (which keypoint pairs are matched), :class:`WeightedVectorObjective`
(the cost with exact gradient and Hessian), :class:`VectorMatchingSolvers` (projected Newton and SLSQP under a
time budget) and :class:`VectorMatchingRetargeter` (warm start, cold start from seeds, safety). A method adds
only how it sets targets and weights per frame.
"""

from respilot.retarget.vector_matching.objective import WeightedVectorObjective
from respilot.retarget.vector_matching.retargeter import VectorMatchingRetargeter
from respilot.retarget.vector_matching.solvers import VectorMatchingSolvers, better_of, cold_start_seeds
from respilot.retarget.vector_matching.vectors import DEXPILOT_VECTORS, KeypointVectors

__all__ = [
    "DEXPILOT_VECTORS",
    "KeypointVectors",
    "VectorMatchingRetargeter",
    "VectorMatchingSolvers",
    "WeightedVectorObjective",
    "better_of",
    "cold_start_seeds",
]
