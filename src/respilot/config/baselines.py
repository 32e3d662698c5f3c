"""Settings of the geometric baselines: fingertip IK and the joint-space mapping (paper Appendix B)."""

from __future__ import annotations

from typing import Literal

import msgspec

from respilot.config.schema import Config, HumanHandSize, MethodConfig, NewtonOptions, NonNegativeFloat, PositiveFloat

__all__ = ["IKConfig", "IKNewtonOptions", "JointConfig", "JointFingerMap"]


class IKNewtonOptions(NewtonOptions, frozen=True, kw_only=True):
    """Newton stopping rules in the IK cost's units: ``decrease_tol`` 1e-12 m^2 stops below a micrometre of tip error."""

    decrease_tol: NonNegativeFloat = 1e-12
    gradient_tol: NonNegativeFloat = 1e-10


class IKConfig(MethodConfig, tag="ik", frozen=True, kw_only=True):
    """Each robot fingertip placed at the human's fingertip position in the palm frame (orientation ignored).

    Attributes:
        regularization: weight lambda of ``||q_f - q_f_ref||^2`` [m^2/rad^2]; makes the 4-joint / 3-coordinate
            finger problems well posed.
        regularize_toward: ``previous`` (q_ref = the last output: a proximal term, no bias at a held pose)
            or ``zero`` (a constant pull toward the open hand).
        time_budget_ms: per-frame cap [ms] or None.
        newton: stopping rules of the solver.
        separate_solves: one solve per finger (the paper's formulation done literally) instead of all
            fingers in one block-diagonal solve (the same minimisers, one kinematics pass per evaluation).
        human_hand: the human model for frames that carry only glove angles.
        human_origin_m: the human wrist in the robot palm frame [m]; None: at the robot keypoint the hand
            description pairs with the human wrist (palms aligned wrist to wrist).
    """

    regularization: NonNegativeFloat = 1e-4
    regularize_toward: Literal["previous", "zero"] = "previous"
    time_budget_ms: PositiveFloat | None = 100.0
    newton: IKNewtonOptions = IKNewtonOptions()
    separate_solves: bool = False
    human_hand: HumanHandSize = HumanHandSize()
    human_origin_m: tuple[float, float, float] | None = None


class JointFingerMap(Config, frozen=True, kw_only=True):
    """One robot finger's joints paired with glove channels of one digit, base to tip.

    Attributes:
        digit: the glove digit (``thumb``, ``index``, ...).
        channels: the digit's channels (``mcp_spread``, ``mcp_flex``, ...), one per joint of the finger.
        reversed: per channel, map the human range onto the robot range in the opposite direction.
    """

    digit: str
    channels: tuple[str, ...]
    reversed: tuple[bool, ...] | None = None

    def __post_init__(self) -> None:
        if self.reversed is not None and len(self.reversed) != len(self.channels):
            raise ValueError(f"reversed has {len(self.reversed)} entries for {len(self.channels)} channels")


class JointConfig(MethodConfig, tag="joint", frozen=True, kw_only=True):
    """Each human joint linearly rescaled from the operator's recorded range onto its robot joint's range.

    Attributes:
        fingers: per robot finger, the glove channels paired with its joints (preset ``joint``).
    """

    fingers: dict[str, JointFingerMap] = msgspec.field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.fingers:
            raise ValueError("the joint mapping needs at least one finger")
