"""The benchmark's human trajectory: seeded, smooth motion through the hand's everyday poses.

A sequence of key poses (open hand, relaxed hand, fist, a pinch of the thumb with each finger,
spread fingers) visited in a seeded order with seeded dwell and transition times, joined by
minimum-jerk interpolation and overlaid with a slow, small (about 2 degrees) seeded wobble, as a
person moving at a natural pace would produce at 100 Hz. Pinch poses are solved on the human model
so that the thumb tip really meets each fingertip. The same seed gives the same frames on every
machine; it is input for ``respilot bench``, not an evaluation of workspace coverage.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from respilot.glove import DIGIT_SLICES, HUMAN_RANGE_RAD, N_GLOVE_ANGLES
from respilot.hands.human import HumanHand

SAMPLE_RATE_HZ = 100.0
_TIP = {"index": 8, "middle": 12, "ring": 16, "pinky": 20}


def _pose_deg(thumb: tuple[float, ...], fingers: dict[str, tuple[float, ...]]) -> NDArray[np.float64]:
    angles = np.zeros(N_GLOVE_ANGLES)
    angles[DIGIT_SLICES["thumb"]] = thumb
    for digit, values in fingers.items():
        angles[DIGIT_SLICES[digit]] = values
    return np.deg2rad(angles)


RELAXED = _pose_deg((10, 5, 15, 10), {d: (0, 20, 25, 15) for d in ("index", "middle", "ring", "pinky")})
OPEN = _pose_deg((15, -10, 0, 0), {d: (0, 0, 5, 0) for d in ("index", "middle", "ring", "pinky")})
FIST = _pose_deg((-5, 30, 50, 45), {d: (0, 85, 95, 60) for d in ("index", "middle", "ring", "pinky")})
SPREAD = _pose_deg(
    (45, -15, 0, 0), {"index": (25, 5, 5, 0), "middle": (5, 5, 5, 0), "ring": (-12, 5, 5, 0), "pinky": (-25, 5, 5, 0)}
)


@lru_cache(maxsize=8)
def pinch_pose(finger: str, hand_length_m: float = 0.19, hand_breadth_m: float = 0.085) -> NDArray[np.float64]:
    """Glove angles of a thumb-``finger`` tip pinch on a hand of this size, other fingers relaxed.

    Solved by least squares on the human model within the human range of motion, regularised toward
    the relaxed hand so the rest of the pose stays natural.
    """
    hand = HumanHand(hand_length_m, hand_breadth_m)
    free = np.r_[np.arange(4), np.arange(DIGIT_SLICES[finger].start, DIGIT_SLICES[finger].stop)]
    lower, upper = HUMAN_RANGE_RAD[free, 0], HUMAN_RANGE_RAD[free, 1]
    base = RELAXED.copy()
    tip = _TIP[finger]

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        angles = base.copy()
        angles[free] = x
        keypoints = hand.keypoints(angles)
        return np.r_[(keypoints[4] - keypoints[tip]) / 0.01, 0.05 * (x - base[free])]

    start = np.clip(base[free] + np.deg2rad(20.0), lower, upper)
    solution = least_squares(residual, start, bounds=(lower, upper), xtol=1e-10, ftol=1e-10)
    pose = base.copy()
    pose[free] = solution.x
    return pose


def _min_jerk(s: NDArray[np.float64]) -> NDArray[np.float64]:
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def benchmark_trajectory(
    n_frames: int = 2000,
    seed: int = 0,
    *,
    hand: HumanHand | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The seeded benchmark trajectory.

    Args:
        n_frames: number of frames (100 Hz).
        seed: random seed of the pose order, timing and wobble.
        hand: the operator's hand (default: 0.19 m x 0.085 m).

    Returns:
        ``(t_s, glove_angles_rad)`` with shapes (n_frames,) and (n_frames, 20).
    """
    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    hand = hand if hand is not None else HumanHand()
    rng = np.random.default_rng(seed)
    size = (hand.hand_length_m, hand.hand_breadth_m)
    pinches = [pinch_pose(finger, *size) for finger in ("index", "middle", "ring")]
    poses = [OPEN, RELAXED, FIST, SPREAD, *pinches]
    names = ["open", "relaxed", "fist", "spread", "pinch_index", "pinch_middle", "pinch_ring"]

    keyframes: list[NDArray[np.float64]] = [OPEN]
    durations: list[int] = []
    holds: list[int] = []
    total = 0
    order = list(range(len(poses)))
    while total < n_frames:
        rng.shuffle(order)
        for index in order:
            if names[index] == "open" and len(keyframes) == 1:
                continue
            transition = int(rng.integers(50, 110))
            hold = int(rng.integers(10, 40))
            if names[index].startswith("pinch") and rng.random() < 0.5:
                # approach the pinch through the relaxed hand, as people do
                keyframes.append(RELAXED)
                durations.append(transition // 2)
                holds.append(0)
                total += transition // 2
            keyframes.append(poses[index])
            durations.append(transition)
            holds.append(hold)
            total += transition + hold

    angles = np.empty((0, N_GLOVE_ANGLES))
    for start, end, duration, hold in zip(keyframes[:-1], keyframes[1:], durations, holds, strict=True):
        s = _min_jerk(np.arange(1, duration + 1) / duration)[:, None]
        segment = start + s * (end - start)
        angles = np.vstack([angles, segment, np.repeat(end[None], hold, axis=0)])
    angles = np.vstack([OPEN[None], angles])[:n_frames]

    t_s = np.arange(n_frames) / SAMPLE_RATE_HZ
    frequencies = rng.uniform(0.2, 1.2, size=(3, N_GLOVE_ANGLES))
    phases = rng.uniform(0, 2 * np.pi, size=(3, N_GLOVE_ANGLES))
    wobble = np.deg2rad(2.0) / 3 * np.sin(2 * np.pi * frequencies[None] * t_s[:, None, None] + phases[None]).sum(axis=1)
    angles = np.clip(angles + wobble, HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1])
    return t_s, angles
