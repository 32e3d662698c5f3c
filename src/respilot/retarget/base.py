"""The retargeter contract: a `HandFrame` in, a `RetargetResult` out.

Every retargeter (the bases Joint, IK, HKVM, DexPilot; the learned GP and NN; any base plus a residual)
is a :class:`Retargeter`: it holds the state that time needs (warm start), and whatever its solver does,
the configuration it returns is finite and inside the hand's joint limits. Why a result is what it is
travels with it in :attr:`RetargetResult.status`, and how long each part took in its timings, so the
pipeline reads base and residual times through this contract and never looks at the type.

Optimisation-based bases are also :class:`WarmStartedRetargeter`: they can solve a frame from a given
configuration without touching their state and be restarted at a configuration. That is what lets a
residual retargeter keep its base in the basin the calibration labelled (:mod:`respilot.retarget.anchors`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from respilot.errors import MissingInputError
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.optim.report import Status

__all__ = ["RetargetResult", "Retargeter", "Status", "WarmStartedRetargeter", "glove_angles_of", "require_glove_angles"]


class RetargetResult(NamedTuple):
    """One retargeted frame.

    Attributes:
        q: (n,) robot configuration [rad] in the hand's declared joint order; finite, within limits.
        status: how the solve ended.
        cost: objective value at ``q`` (method-specific units; NaN when the method has none).
        n_evals: objective evaluations used.
        time_ms: wall time of the retarget call [ms].
        message: detail for a non-converged status ("" otherwise).
        residual_ms: the part of ``time_ms`` spent on a learned residual (reading the operator's angles,
            evaluating the model, composing the rows); the rest is the base's. 0 for a plain base.
    """

    q: NDArray[np.float64]
    status: Status
    cost: float
    n_evals: int
    time_ms: float
    message: str = ""
    residual_ms: float = 0.0


class Retargeter(ABC):
    """Maps operator frames to robot configurations, one frame at a time.

    Attributes:
        hand: the robot hand.
        config: the method's settings (a :mod:`respilot.config` struct).
    """

    name: str
    """Method name as used by ``respilot retarget --method`` (a class attribute; residual and learned
    retargeters set it per instance from their model)."""
    needs_glove_angles: ClassVar[bool] = False
    """True for methods that read glove angles (computed from keypoints when a frame has none)."""
    human_hand: HumanHand = HumanHand()
    """The parametric human hand that stands in for keypoints where a frame carries only glove angles."""

    def __init__(self, hand: RobotHand, config: Any = None) -> None:
        self.hand = hand
        self.config = config

    @abstractmethod
    def retarget(self, frame: HandFrame) -> RetargetResult:
        """Retarget one frame (uses and updates the warm-start state)."""

    @abstractmethod
    def reset(self) -> None:
        """Forget the history: the next frame starts as the first one did."""


class WarmStartedRetargeter(Retargeter):
    """A retargeter that solves an optimisation warm-started at its previous output."""

    @property
    @abstractmethod
    def previous_q(self) -> NDArray[np.float64]:
        """(n,) the warm start of the next frame (a copy)."""

    @abstractmethod
    def solve_from(self, frame: HandFrame, q_init: NDArray[np.float64]) -> RetargetResult:
        """Solve ``frame`` from ``q_init`` without touching the state; the cost is comparable with
        :meth:`retarget`'s for the same frame."""

    @abstractmethod
    def restart_at(self, q: NDArray[np.float64]) -> None:
        """Make ``q`` (clipped into the limits) the warm start of the next frame."""


def require_glove_angles(frame: HandFrame, method: str) -> NDArray[np.float64]:
    """The frame's glove angles, or a MissingInputError saying that ``method`` needs them."""
    if frame.glove_angles_rad is None:
        raise MissingInputError(
            f"retargeting method {method!r} needs glove angles, but the frame at t={frame.timestamp_s:g} s carries only keypoints"
        )
    return frame.glove_angles_rad


def glove_angles_of(frame: HandFrame) -> NDArray[np.float64]:
    """The frame's glove angles, computed from its keypoints by the inverse human model if it has none."""
    if frame.glove_angles_rad is not None:
        return frame.glove_angles_rad
    from respilot.hands.human_inverse import glove_angles_from_keypoints

    assert frame.keypoints_palm_m is not None  # a HandFrame always carries one of the two
    return glove_angles_from_keypoints(frame.keypoints_palm_m, canonical=True)
