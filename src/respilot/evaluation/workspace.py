"""The reachable-workspace metric of the paper (Algorithm 1, Appendix B).

For each robot finger f, the retargeted joint trajectory q[f] is voxelised into hypercubes of side
delta (0.05 rad) and the occupied volume |X| delta^|f| summed over the fingers (rad^4 for the
Allegro); the fingertip workspace does the same with each fingertip's position in the palm frame and
cubes of 5 mm (reported in cm^3). Pure functions of a trajectory: the evaluation runs every
retargeter over a workspace sweep and compares these numbers.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.hands.robot import RobotHand

JOINT_DELTA_RAD = 0.05
FINGERTIP_DELTA_M = 0.005


class Workspace(NamedTuple):
    """Attributes: ``total`` and ``per_finger`` volumes, and the voxel ``counts`` per finger."""

    total: float
    per_finger: dict[str, float]
    counts: dict[str, int]


def occupied_voxels(points: NDArray[np.float64], delta: float) -> int:
    """Number of distinct cells floor(points / delta) visited by an (N, d) trajectory (Algorithm 1's |X|)."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2:
        raise InvalidInputError(f"a trajectory must have shape (N, d), got {points.shape}")
    if not np.isfinite(points).all():
        raise InvalidInputError("the trajectory contains non-finite values")
    if not delta > 0:
        raise InvalidInputError(f"the voxel size must be positive, got {delta}")
    if points.shape[0] == 0:
        return 0
    cells = np.floor(points / delta).astype(np.int64)
    return int(np.unique(cells, axis=0).shape[0])


def joint_workspace(q: NDArray[np.float64], hand: RobotHand, *, delta_rad: float = JOINT_DELTA_RAD) -> Workspace:
    """Joint workspace of a (N, n) robot trajectory: sum over fingers of |X_f| delta^|f| [rad^|f|]."""
    q = _trajectory(q, hand)
    counts = {finger: occupied_voxels(q[:, joints], delta_rad) for finger, joints in hand.fingers.items()}
    per_finger = {finger: counts[finger] * delta_rad ** (joints.stop - joints.start) for finger, joints in hand.fingers.items()}
    return Workspace(float(sum(per_finger.values())), per_finger, counts)


def fingertip_positions(q: NDArray[np.float64], hand: RobotHand) -> dict[str, NDArray[np.float64]]:
    """(N, 3) palm-frame fingertip positions [m] of each finger along a (N, n) trajectory."""
    q = _trajectory(q, hand)
    positions = np.empty((q.shape[0], len(hand.keypoint_names), 3))
    for i, configuration in enumerate(q):
        hand.keypoint_positions_into(configuration, positions[i])
    return {finger: positions[:, index] for finger, index in hand.fingertips.items()}


def fingertip_workspace(q: NDArray[np.float64], hand: RobotHand, *, delta_m: float = FINGERTIP_DELTA_M) -> Workspace:
    """Fingertip workspace of a (N, n) robot trajectory: sum over fingers of |X_f| delta^3, in cm^3."""
    tips = fingertip_positions(q, hand)
    counts = {finger: occupied_voxels(points, delta_m) for finger, points in tips.items()}
    cube_cm3 = (delta_m * 100.0) ** 3
    per_finger = {finger: count * cube_cm3 for finger, count in counts.items()}
    return Workspace(float(sum(per_finger.values())), per_finger, counts)


def _trajectory(q: object, hand: RobotHand) -> NDArray[np.float64]:
    array = np.asarray(q, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != hand.n_joints:
        raise InvalidInputError(f"a robot trajectory must have shape (N, {hand.n_joints}), got {array.shape}")
    if not np.isfinite(array).all():
        raise InvalidInputError("the robot trajectory contains non-finite values")
    return array
