"""Synthetic operators: a human hand of a given size that matches calibration poses with personal error.

Used by tests, the demo and ``respilot calibrate --synthetic``. An operator has a hand size, an
individual range of motion (each glove channel reaches a personal fraction of the nominal angle, with a
personal offset) and matching error: a few degrees of fresh error every time they copy a pose. Because
the human model is proportional, the same angles make the same hand shape on any hand size, so a pinch
copied by a small or a large hand is still a pinch, as it is for people.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.poses import PoseLibrary
from respilot.calibration.recording import CalibrationSample, make_samples
from respilot.glove import HUMAN_RANGE_RAD, N_GLOVE_ANGLES
from respilot.hands.human import HumanHand


@dataclass(frozen=True)
class SyntheticOperator:
    """A simulated operator.

    Attributes:
        name: label stored in calibration files.
        hand_length_m, hand_breadth_m: hand size.
        seed: seeds the personal range of motion and every matching error.
        matching_error_deg: standard deviation of the per-pose error [deg].
        range_scale: (lower, upper) bounds of the personal per-channel reach factor.
        offset_deg: standard deviation of the personal per-channel offset [deg].
    """

    name: str = "synthetic-0"
    hand_length_m: float = 0.19
    hand_breadth_m: float = 0.085
    seed: int = 0
    matching_error_deg: float = 3.0
    range_scale: tuple[float, float] = (0.85, 1.05)
    offset_deg: float = 2.0
    hand: HumanHand = field(init=False, repr=False, compare=False)
    reach: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    offset_rad: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "hand", HumanHand(self.hand_length_m, self.hand_breadth_m))
        rng = np.random.default_rng([self.seed, 1])
        object.__setattr__(self, "reach", rng.uniform(*self.range_scale, size=N_GLOVE_ANGLES))
        object.__setattr__(self, "offset_rad", np.deg2rad(rng.normal(scale=self.offset_deg, size=N_GLOVE_ANGLES)))

    def personal(self, nominal_angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """This operator's version of a nominal hand configuration (no matching error)."""
        angles = nominal_angles_rad * self.reach + self.offset_rad
        return np.clip(angles, HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1])

    def match(self, nominal_angles_rad: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
        """One attempt at copying a nominal pose: personal version plus fresh matching error."""
        error = np.deg2rad(rng.normal(scale=self.matching_error_deg, size=N_GLOVE_ANGLES))
        return np.clip(self.personal(nominal_angles_rad) + error, HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1])

    def calibrate(self, library: PoseLibrary, *, attempt: int = 0) -> tuple[CalibrationSample, ...]:
        """Match every pose of ``library`` once (``attempt`` re-seeds the matching errors)."""
        rng = np.random.default_rng([self.seed, 2, attempt])
        angles = np.stack([self.match(pose.human_angles_rad, rng) for pose in library.poses])
        keypoints = self.hand.keypoints(angles)
        return make_samples(library, [p.id for p in library.poses], angles, keypoints)
