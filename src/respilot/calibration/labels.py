"""The base configuration of each calibration pose: what the residual is learnt against.

Res-GP's residual at a pose is ``V(label) - V(base configuration at that pose)``. The base is warm-started
along the operator's motion, and its cost has several local minima, so the configuration it reaches at a
pose can depend on where the motion came from. ``reached`` labelling (the default) runs the base into
each pose the ways an operator gets there: a cold start (the pose as the first frame) and minimum-jerk
paths of the operator's glove angles from an open hand and from a fist; it keeps the lowest-cost
configuration, the basin any of these motions can settle in (with anchoring, the run-time base is kept
there). ``cold`` labelling takes one cold start per pose, as the paper describes.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.recording import CalibrationSample
from respilot.config.learned import BaseConfig
from respilot.config.vector_matching import DexPilotConfig, HKVMConfig, without_continuity
from respilot.frames import INDEX_MCP, MIDDLE_MCP, RING_MCP, HandFrame
from respilot.glove import N_GLOVE_ANGLES
from respilot.hands.human import HumanHand
from respilot.hands.human_poses import FIST, OPEN, min_jerk_path
from respilot.hands.robot import RobotHand
from respilot.retarget.base import Retargeter, RetargetResult
from respilot.retarget.bases import build_base

__all__ = ["PATH_FRAMES", "BaseLabels", "base_labels", "labelling_base", "operator_hand"]

PATH_FRAMES = 50
"""Frames of each labelling path (0.5 s at 100 Hz; a warm start needs only that the steps are small)."""
_PATH_RATE_HZ = 100.0
_PATH_STARTS = {"open": OPEN, "fist": FIST}


class BaseLabels(NamedTuple):
    """Attributes:
    q_rad: (m, n) the base configuration of each sample.
    origin: per sample, which run gave it (``cold``, ``open``, ``fist``).
    spread_rad: per sample, the largest joint difference between the runs (0 with ``cold`` labelling):
        how much the base's answer at that pose depends on the path to it.
    """

    q_rad: NDArray[np.float64]
    origin: tuple[str, ...]
    spread_rad: NDArray[np.float64]


def operator_hand(keypoints_palm_m: NDArray[np.float64]) -> HumanHand:
    """A parametric hand of the operator's size, from one frame of their keypoints: the wrist to middle
    MCP distance sets the length, the index to ring MCP distance the breadth (neither depends on the pose)."""
    reference = HumanHand()
    model = reference.keypoints(np.zeros(N_GLOVE_ANGLES))
    length = np.linalg.norm(keypoints_palm_m[MIDDLE_MCP]) / np.linalg.norm(model[MIDDLE_MCP]) * reference.hand_length_m
    breadth = np.linalg.norm(keypoints_palm_m[INDEX_MCP] - keypoints_palm_m[RING_MCP]) / np.linalg.norm(
        model[INDEX_MCP] - model[RING_MCP]
    )
    return HumanHand(float(length), float(breadth * reference.hand_breadth_m))


def _reach(base: Retargeter, sample: CalibrationSample, start: NDArray[np.float64] | None) -> RetargetResult:
    base.reset()
    if start is not None:
        path = min_jerk_path(start, sample.glove_angles_rad, PATH_FRAMES)[:-1]
        # The path's keypoints come from a hand of the operator's size when the sample has keypoints,
        # so the last step (to the recorded keypoints) is as small as the others.
        hand = None if sample.keypoints_palm_m is None else operator_hand(sample.keypoints_palm_m)
        keypoints = None if hand is None else hand.keypoints(path)
        for k, angles in enumerate(path):
            base.retarget(HandFrame(k / _PATH_RATE_HZ, angles, None if keypoints is None else keypoints[k]))
    result = base.retarget(sample.frame(timestamp_s=(PATH_FRAMES - 1) / _PATH_RATE_HZ))
    base.reset()
    return result


def labelling_base(config: BaseConfig, hand: RobotHand) -> Retargeter:
    """The base that labels the poses: ``config``'s, with a vector-matching base's continuity and recovery off
    (labels are the basins of eq. 1 as written; the run-time base keeps to them through the anchors)."""
    return build_base(without_continuity(config) if isinstance(config, (HKVMConfig, DexPilotConfig)) else config, hand)


def base_labels(samples: tuple[CalibrationSample, ...], base: Retargeter, mode: str = "reached") -> BaseLabels:
    """The base configuration of every sample (``mode``: ``reached`` or ``cold``, see the module docstring).

    The base is reset before and after each run, so the labels do not depend on the order of the poses.
    """
    out = np.empty((len(samples), base.hand.n_joints))
    origin, spread = [], np.zeros(len(samples))
    for i, sample in enumerate(samples):
        runs = {"cold": _reach(base, sample, None)}
        if mode == "reached":
            runs.update({name: _reach(base, sample, start) for name, start in _PATH_STARTS.items()})
        elif mode != "cold":
            raise ValueError(f"labelling mode must be 'reached' or 'cold', got {mode!r}")
        costs = {name: (result.cost if np.isfinite(result.cost) else np.inf) for name, result in runs.items()}
        best = min(costs, key=costs.__getitem__)  # ties: the first (cold) run
        out[i] = runs[best].q
        origin.append(best)
        configurations = np.stack([result.q for result in runs.values()])
        spread[i] = float(np.abs(configurations - configurations[0]).max())
    return BaseLabels(out, tuple(origin), spread)
