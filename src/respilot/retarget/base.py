"""The retargeter contract: a `HandFrame` in, a `RetargetResult` out.

Every retargeter (HKVM here; Joint, IK, DexPilot, the learned and residual ones later) is a
:class:`Retargeter`: it holds the state that time needs (warm start), and whatever its solver does,
the configuration it returns is finite and inside the hand's joint limits. Why a result is what it is
travels with it in :attr:`RetargetResult.status`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from respilot.errors import MissingInputError
from respilot.frames import HandFrame
from respilot.hands.robot import RobotHand
from respilot.optim.report import Status

__all__ = ["RetargetResult", "Retargeter", "Status", "glove_angles_of", "require_glove_angles"]


class RetargetResult(NamedTuple):
    """One retargeted frame.

    Attributes:
        q: (n,) robot configuration [rad] in the hand's declared joint order; finite, within limits.
        status: how the solve ended.
        cost: objective value at ``q`` (method-specific units; NaN when the method has none).
        n_evals: objective evaluations used.
        time_ms: wall time of the retarget call [ms].
        message: detail for a non-converged status ("" otherwise).
    """

    q: NDArray[np.float64]
    status: Status
    cost: float
    n_evals: int
    time_ms: float
    message: str = ""


class Retargeter(ABC):
    """Maps operator frames to robot configurations, one frame at a time."""

    name: ClassVar[str]
    """Method name as used by ``respilot retarget --method``."""
    needs_glove_angles: ClassVar[bool] = False
    """True for methods that read glove angles (computed from keypoints when a frame has none)."""

    def __init__(self, hand: RobotHand) -> None:
        self.hand = hand

    @abstractmethod
    def retarget(self, frame: HandFrame) -> RetargetResult:
        """Retarget one frame (uses and updates the warm-start state)."""

    @abstractmethod
    def reset(self) -> None:
        """Forget the history: the next frame starts as the first one did."""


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
