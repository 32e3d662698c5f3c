"""The benchmark's human trajectory: seeded, smooth motion through the hand's everyday poses.

A sequence of key poses (open hand, relaxed hand, fist, a pinch of the thumb with each finger,
spread fingers) visited in a seeded order with seeded dwell and transition times, joined by
minimum-jerk interpolation and overlaid with a slow, small (about 2 degrees) seeded wobble, as a
person moving at a natural pace would produce at 100 Hz. Pinch poses are solved on the human model
so that the thumb tip really meets each fingertip. The same seed gives the same frames on every
machine; it is input for ``respilot bench``, not an evaluation of workspace coverage.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from respilot.glove import HUMAN_RANGE_RAD, N_GLOVE_ANGLES
from respilot.hands.human import HumanHand
from respilot.hands.human_poses import FIST, OPEN, RELAXED, SPREAD, min_jerk, pinch_pose

__all__ = ["FIST", "OPEN", "RELAXED", "SAMPLE_RATE_HZ", "SPREAD", "benchmark_trajectory", "pinch_pose"]

SAMPLE_RATE_HZ = 100.0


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
        s = min_jerk(np.arange(1, duration + 1) / duration)[:, None]
        segment = start + s * (end - start)
        angles = np.vstack([angles, segment, np.repeat(end[None], hold, axis=0)])
    angles = np.vstack([OPEN[None], angles])[:n_frames]

    t_s = np.arange(n_frames) / SAMPLE_RATE_HZ
    frequencies = rng.uniform(0.2, 1.2, size=(3, N_GLOVE_ANGLES))
    phases = rng.uniform(0, 2 * np.pi, size=(3, N_GLOVE_ANGLES))
    wobble = np.deg2rad(2.0) / 3 * np.sin(2 * np.pi * frequencies[None] * t_s[:, None, None] + phases[None]).sum(axis=1)
    angles = np.clip(angles + wobble, HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1])
    return t_s, angles
