"""Pipeline methods: a retargeting method plus an opt-in pipeline stage, by name (``respilot evaluate fidelity
--methods resgp_intent``, ``respilot teleop --method resgp_intent``).

Settings level only (no solver is imported here, so the command line can list the names cheaply); the
factory (:func:`respilot.factory.intent_for`, :func:`respilot.factory.retargeting_method`) builds them.
"""

from __future__ import annotations

__all__ = ["INTENT_METHODS"]

INTENT_METHODS: dict[str, str] = {"resgp_intent": "resgp"}
"""Method name -> its retargeting method, run with the pinch-intent stage (:mod:`respilot.pipeline.intent`)."""
