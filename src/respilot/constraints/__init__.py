"""Fingertip constraints (paper eq. 5): the desired configuration projected onto the pinch manifold.

A stage of the real-time pipeline: q_d in, q_c out (then the filter). :class:`ConstraintProjector` holds a
warm start and one NLopt problem per set of constrained fingers; its settings and results are in
:mod:`respilot.constraints.settings`.
"""

from respilot.constraints.projector import ConstraintProjector
from respilot.constraints.settings import THUMB, ConstraintConfig, ConstraintResult

__all__ = ["THUMB", "ConstraintConfig", "ConstraintProjector", "ConstraintResult"]
