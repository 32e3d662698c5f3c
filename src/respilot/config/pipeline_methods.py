"""Pipeline methods: a retargeting method plus opt-in pipeline stages, by name (``respilot evaluate fidelity
--methods resgp_intent``, ``respilot teleop --method resgp_intent``).

Settings level only (no solver is imported here, so the command line can list the names cheaply); the
factory (:func:`respilot.factory.intent_for`, :func:`respilot.factory.constraint_for`,
:func:`respilot.factory.retargeting_method`) builds them.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["INTENT_METHODS", "PIPELINE_METHODS", "SELF_COLLISION_MARGIN_M", "PipelineMethod"]

SELF_COLLISION_MARGIN_M = 0.001
"""The clearance [m] a pipeline method's self-collision stage keeps (``ConstraintConfig.self_collision_margin_m``):
the proxies already enclose the links, 1 mm keeps solver tolerances and a 1 mm penetration away."""


class PipelineMethod(NamedTuple):
    """A named pipeline: its retargeting method and the opt-in stages around it.

    Attributes:
        retargeting: the retargeting method (``resgp``).
        intent: the pinch-intent stage engages the fingertip constraints (:mod:`respilot.pipeline.intent`).
        self_collision_margin_m: the projection's self-collision stage and its clearance [m] (None: off).
        intent_fingers: the most fingers the pinch intent engages at once (``PinchIntent.max_intent``).
    """

    retargeting: str
    intent: bool = False
    self_collision_margin_m: float | None = None
    intent_fingers: int = 1


PIPELINE_METHODS: dict[str, PipelineMethod] = {
    "resgp_intent": PipelineMethod("resgp", intent=True, self_collision_margin_m=SELF_COLLISION_MARGIN_M),
    "resgp_grasp": PipelineMethod("resgp", intent=True, self_collision_margin_m=SELF_COLLISION_MARGIN_M, intent_fingers=2),
}
"""Method name -> what it runs. ``resgp_intent``: Res-GP (its HKVM base with continuity and recovery), pinch
intent in place of pedals (one finger at a time), and self-collision avoidance in the projection.
``resgp_grasp``: the same with two fingers at once by intent (a tripod grasp: a finger about as near
the thumb as the engaged one joins it, held where its fingertip sphere touches the thumb's)."""

INTENT_METHODS: dict[str, str] = {name: method.retargeting for name, method in PIPELINE_METHODS.items() if method.intent}
"""Method name -> its retargeting method, for the methods run with the pinch-intent stage."""
