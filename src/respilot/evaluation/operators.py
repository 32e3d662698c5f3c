"""The evaluation's synthetic operators: five hands of the paper's sizes, each with its own habits.

The paper's five operators had hand widths (thumb tip to pinky tip, spread) of 18.0-22.5 cm and
heights (base of the palm to the middle fingertip) of 16.5-18.5 cm. Here height is the model's hand
length, and width is the thumb-tip to pinky-tip distance with the hand spread flat (thumb CMC spread
40 deg, pinky spread -20 deg, other joints 0); each operator's breadth is solved so that its width
is the target. On top of the size, an operator has a personal range of motion and matching error
(:class:`~respilot.calibration.operator.SyntheticOperator`) and motion habits used by the workspace
sweep: pace, how strongly the DIP follows the PIP, tremor, and how far they push toward the ends of
their range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from respilot.calibration.operator import SyntheticOperator
from respilot.glove import GLOVE_CHANNELS, N_GLOVE_ANGLES
from respilot.hands.human import HumanHand

PAPER_HEIGHTS_M = (0.165, 0.170, 0.175, 0.180, 0.185)
PAPER_WIDTHS_M = (0.180, 0.191, 0.2025, 0.214, 0.225)
_SPAN_POSE = np.zeros(N_GLOVE_ANGLES)
_SPAN_POSE[GLOVE_CHANNELS.index("thumb_cmc_spread")] = np.deg2rad(40.0)
_SPAN_POSE[GLOVE_CHANNELS.index("pinky_mcp_spread")] = np.deg2rad(-20.0)


def hand_width_m(hand: HumanHand) -> float:
    """Thumb tip to pinky tip with the hand spread flat [m]."""
    keypoints = hand.keypoints(_SPAN_POSE)
    return float(np.linalg.norm(keypoints[4] - keypoints[20]))


def breadth_for_width(height_m: float, width_m: float) -> float:
    """The hand breadth that gives a hand of this length the target width (clipped to 6-12 cm)."""

    def gap(breadth: float) -> float:
        return hand_width_m(HumanHand(height_m, breadth)) - width_m

    low, high = 0.06, 0.12
    if gap(low) > 0:
        return low
    if gap(high) < 0:
        return high
    return float(brentq(gap, low, high, xtol=1e-6))


@dataclass(frozen=True)
class OperatorProfile:
    """A synthetic operator and their motion habits.

    Attributes:
        operator: hand size, personal range of motion and matching error.
        pace: speed factor of their motion (1 = the sweep's nominal timing).
        dip_coupling: DIP flexion as a fraction of PIP flexion in free motion (about 2/3 in people).
        tremor_deg: amplitude of their physiological tremor and jitter [deg].
        reach: how far toward the ends of their range they push in the sweep (fraction).
        enslaving: how much a neighbouring finger flexes along when one finger is moved on its own
            (people cannot move one finger in isolation: about 0.15-0.45 of the instructed finger's
            flexion reaches its neighbours, less for those farther away; Zatsiorsky, Li & Latash 2000).
        asynchrony: how late (fraction of a transition) a joint may start moving after the first one.
    """

    operator: SyntheticOperator
    pace: float
    dip_coupling: float
    tremor_deg: float
    reach: float
    enslaving: float = 0.25
    asynchrony: float = 0.25

    @property
    def name(self) -> str:
        return self.operator.name

    @property
    def width_m(self) -> float:
        return hand_width_m(self.operator.hand)


def paper_operators(seed: int = 0) -> tuple[OperatorProfile, ...]:
    """Five operators spanning the paper's hand sizes, with seeded personal ranges and habits."""
    rng = np.random.default_rng([seed, 5])
    profiles = []
    # Paired in order: a long hand with a narrow span would need a breadth outside the human range.
    for i, (height, width) in enumerate(zip(PAPER_HEIGHTS_M, PAPER_WIDTHS_M, strict=True)):
        operator = SyntheticOperator(
            name=f"operator-{i}",
            hand_length_m=height,
            hand_breadth_m=breadth_for_width(height, width),
            seed=1000 * seed + i,
        )
        profiles.append(
            OperatorProfile(
                operator=operator,
                pace=float(rng.uniform(0.8, 1.25)),
                dip_coupling=float(rng.uniform(0.55, 0.8)),
                tremor_deg=float(rng.uniform(0.3, 1.0)),
                reach=float(rng.uniform(0.85, 1.0)),
                enslaving=float(rng.uniform(0.15, 0.4)),
                asynchrony=float(rng.uniform(0.15, 0.3)),
            )
        )
    return tuple(profiles)
