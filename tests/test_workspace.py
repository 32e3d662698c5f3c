"""Algorithm 1 (workspace metric) on hand-computed examples."""

from __future__ import annotations

import numpy as np
import pytest

from respilot.errors import InvalidInputError
from respilot.evaluation.workspace import fingertip_workspace, joint_workspace, occupied_voxels
from respilot.hands.robot import RobotHand


def test_voxel_counting_by_hand() -> None:
    points = np.array([[0.01, 0.01], [0.04, 0.02], [0.06, 0.01], [-0.01, 0.0], [0.051, 0.049]])
    # cells (delta 0.05): (0,0), (0,0), (1,0), (-1,0), (1,0) -> three distinct
    assert occupied_voxels(points, 0.05) == 3
    assert occupied_voxels(np.zeros((0, 4)), 0.05) == 0
    with pytest.raises(InvalidInputError, match="non-finite"):
        occupied_voxels(np.array([[np.nan, 0.0]]), 0.05)


def test_joint_workspace_by_hand(allegro: RobotHand) -> None:
    q = np.tile(allegro.clip(np.zeros(16)), (3, 1))
    q[1, 1] = 0.07  # index joint 1 into the next cell: index visits 2 cells
    q[2, 1] = 0.12  # a third cell
    result = joint_workspace(q, allegro)
    assert result.counts == {"index": 3, "middle": 1, "ring": 1, "thumb": 1}
    assert result.per_finger["index"] == pytest.approx(3 * 0.05**4)
    assert result.total == pytest.approx(6 * 0.05**4)


def test_fingertip_workspace_by_hand(allegro: RobotHand) -> None:
    rest = allegro.clip(np.zeros(16))
    moved = rest.copy()
    moved[3] = 0.6  # bend the index distal joint: only the index tip moves, by several cells
    result = fingertip_workspace(np.stack([rest, rest, moved]), allegro)
    assert result.counts["middle"] == result.counts["ring"] == result.counts["thumb"] == 1
    assert result.counts["index"] == 2
    assert result.total == pytest.approx(5 * 0.5**3)  # five 5 mm cubes of 0.125 cm^3


def test_a_sweep_covers_more_than_a_point(allegro: RobotHand) -> None:
    rng = np.random.default_rng(0)
    q = rng.uniform(allegro.lower_rad, allegro.upper_rad, size=(500, 16))
    point = joint_workspace(q[:1].repeat(500, axis=0), allegro)
    assert point.counts == {"index": 1, "middle": 1, "ring": 1, "thumb": 1}
    assert point.total == pytest.approx(4 * 0.05**4)
    assert joint_workspace(q, allegro).total > 10 * point.total
    with pytest.raises(InvalidInputError, match=r"shape \(N, 16\)"):
        joint_workspace(q[:, :15], allegro)
