"""Settings of the keypoint-vector-matching methods: HKVM (paper eq. 1) and the DexPilot baseline."""

from __future__ import annotations

from typing import TypeVar

import msgspec

from respilot.config.schema import (
    ColdStart,
    Config,
    HumanHandSize,
    MethodConfig,
    NewtonOptions,
    NonNegativeFloat,
    PositiveFloat,
    PositiveInt,
    SlsqpOptions,
    Solver,
)

__all__ = [
    "DEXPILOT_VECTORS",
    "Continuity",
    "DexPilotConfig",
    "HKVMConfig",
    "Recovery",
    "VectorMatchingConfig",
    "without_continuity",
]

DEXPILOT_VECTORS: tuple[tuple[str, str], ...] = (
    ("index_tip", "thumb_tip"),
    ("middle_tip", "thumb_tip"),
    ("ring_tip", "thumb_tip"),
    ("middle_tip", "index_tip"),
    ("ring_tip", "index_tip"),
    ("ring_tip", "middle_tip"),
    ("wrist", "thumb_tip"),
    ("wrist", "index_tip"),
    ("wrist", "middle_tip"),
    ("wrist", "ring_tip"),
)
"""The 10 DexPilot vectors: finger -> thumb, finger -> finger, wrist -> tip (origin, target)."""


class Continuity(Config, frozen=True, kw_only=True):
    """A temporal term ``w ||q - q_prev||^2`` added to the cost of every warm-started solve (opt-in).

    Eq. 1 has mirrored optima (an abduction at either limit with a small flexion of either sign, the
    thumb tucked in or held out); when the basin the warm start tracks vanishes, the plain solve falls
    into the other one in a single frame. With the term, the first-order condition
    ``grad C(q) + 2 w (q - q_prev) = 0`` bounds a frame's step by ``|grad C| / (2 w)``, so the solution
    slides to the surviving optimum over several frames instead of jumping.

    Attributes:
        weight: w [m^2/rad^2]. 0.05: the largest eq.-1 gradient component on the paths between the
            calibration poses' optima and their mirrored-abduction optima (default human model) is
            0.034 m^2/rad, so a frame's step is at most 0.34 rad, below the 0.5 rad of a flip (see
            :mod:`respilot.retarget.vector_matching.continuity`).
    """

    weight: PositiveFloat = 0.05


class Recovery(Config, frozen=True, kw_only=True):
    """Tracking-loss recovery (opt-in): a fresh solve every few frames, and a smooth move to its basin when better.

    Attributes:
        every_frames: frames between fresh solves (from the cold-start seeds, projected Newton, no temporal term).
        margin_rel: the fresh solution is taken when its eq.-1 cost is below ``(1 - margin_rel)`` times the
            tracked one and it lies in another basin (a joint more than 0.05 rad away).
        blend_s: the output moves from the tracked to the fresh solution along a smoothstep over this time
            (from the frames' timestamps, and at most ``ceil(100 Hz x blend_s)`` frames) [s].
    """

    every_frames: PositiveInt = 10
    margin_rel: PositiveFloat = 0.1
    blend_s: PositiveFloat = 0.1

    def __post_init__(self) -> None:
        if self.margin_rel >= 1.0:
            raise ValueError(f"recovery margin_rel must be in (0, 1), got {self.margin_rel}")


class VectorMatchingConfig(MethodConfig, frozen=True, kw_only=True):
    """What every keypoint-vector-matching method shares.

    Attributes:
        beta: scale from human to robot vectors.
        gamma: weight of the ``||q||^2`` regulariser [m^2/rad^2].
        vectors: (origin, target) robot keypoint names of the matched vectors (the vector is target - origin).
        solver: ``newton`` (projected Newton, exact Hessian) or ``slsqp`` (NLopt LD_SLSQP).
        time_budget_ms: per-frame solver time cap [ms], or None (the paper: 100).
        cold_start: seeds and solvers of the first frame.
        newton, slsqp: the solvers' stopping rules.
        human_hand: the human model for frames that carry only glove angles.
        continuity: the temporal term of the warm-started solves (None: off, eq. 1 as written).
        recovery: periodic fresh solves and a smooth move to a better basin (None: off).
    """

    beta: PositiveFloat = 1.6
    gamma: NonNegativeFloat = 0.0025
    vectors: tuple[tuple[str, str], ...] = DEXPILOT_VECTORS
    solver: Solver = "newton"
    time_budget_ms: PositiveFloat | None = 100.0
    cold_start: ColdStart = ColdStart()
    newton: NewtonOptions = NewtonOptions()
    slsqp: SlsqpOptions = SlsqpOptions()
    human_hand: HumanHandSize = HumanHandSize()
    continuity: Continuity | None = None
    recovery: Recovery | None = None

    def __post_init__(self) -> None:
        if not self.vectors:
            raise ValueError("at least one keypoint vector is needed")
        for origin, target in self.vectors:
            if origin == target:
                raise ValueError(f"keypoint vector {origin} -> {target} has the same origin and target")


_VectorMatching = TypeVar("_VectorMatching", bound=VectorMatchingConfig)


class HKVMConfig(VectorMatchingConfig, tag="hkvm", frozen=True, kw_only=True):
    """HKVM (paper eq. 1): ``sum_i ||r_i(q) - beta h_i||^2 + gamma ||q||^2`` (presets ``hkvm``, ``hkvm_plain``,
    ``hkvm_paper``).

    Unlike the other vector-matching methods, continuity and tracking-loss recovery are on by default here
    (respilot's HKVM does not flip between mirrored optima); ``continuity: null, recovery: null`` (preset
    ``hkvm_plain``) solves eq. 1 as written from the previous output.
    """

    continuity: Continuity | None = Continuity()
    recovery: Recovery | None = Recovery()


def without_continuity(config: _VectorMatching) -> _VectorMatching:
    """``config`` with continuity and recovery off: eq. 1 as written, whose basins a calibration's labels
    describe (the labels, and whether two settings label alike, do not depend on these two run-time settings)."""
    return msgspec.structs.replace(config, continuity=None, recovery=None)


class DexPilotConfig(VectorMatchingConfig, tag="dexpilot", frozen=True, kw_only=True):
    """DexPilot (Handa et al. 2019): HKVM's vectors with pinch projection and collision avoidance.

    ``C(q) = 1/2 sum_i s_i ||r_i(q) - f_i rhat_i||^2 + gamma ||q||^2`` (its vector term carries 1/2, HKVM's
    does not; see :mod:`respilot.retarget.dexpilot`).

    Attributes:
        wrist_weight: s of the vectors that are neither finger->thumb (S1) nor finger->finger (S2).
        projection: enable the pinch projection (S1) and the collision term (S2).
        project_on_m, project_off_m: hysteresis of each finger->thumb vector on the operator's distance.
        eta1_m: robot target length of a projected finger->thumb vector.
        eta2_m: robot target length of a finger->finger vector whose fingers both pinch the thumb.
        s1_weight, s2_weight: s of projected S1 / S2 vectors.
        collision_avoidance: enable the S2 term.
        s2_max_human_m: extra S2 condition on the operator's finger-finger distance (None: none).
        filter_alpha: first-order low-pass filter on the output ``y += alpha (q - y)`` (None: off).
    """

    wrist_weight: PositiveFloat = 10.0
    projection: bool = True
    project_on_m: PositiveFloat = 0.03
    project_off_m: PositiveFloat = 0.05
    eta1_m: PositiveFloat = 1e-4
    eta2_m: PositiveFloat = 0.03
    s1_weight: PositiveFloat = 200.0
    s2_weight: PositiveFloat = 400.0
    collision_avoidance: bool = True
    s2_max_human_m: PositiveFloat | None = None
    filter_alpha: PositiveFloat | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.project_off_m < self.project_on_m:
            raise ValueError(f"project_off_m ({self.project_off_m}) must be >= project_on_m ({self.project_on_m})")
        if self.filter_alpha is not None and self.filter_alpha > 1.0:
            raise ValueError(f"filter_alpha must be in (0, 1] or null, got {self.filter_alpha}")
