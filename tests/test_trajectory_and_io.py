"""The benchmark trajectory, atomic writes and the progress bar."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from respilot.bench import trajectory
from respilot.bench.trajectory import benchmark_trajectory
from respilot.glove import HUMAN_RANGE_RAD
from respilot.hands import human_poses
from respilot.hands.human import HumanHand
from respilot.hands.human_poses import FIST, OPEN, RELAXED, SPREAD, min_jerk, min_jerk_path, pinch_pose
from respilot.io.atomic import write_atomic, write_text_atomic
from respilot.progress import Progress


def test_trajectory_is_seeded_smooth_and_human() -> None:
    t, angles = benchmark_trajectory(2000, seed=0)
    _, angles_again = benchmark_trajectory(2000, seed=0)
    np.testing.assert_array_equal(angles, angles_again)
    assert not np.array_equal(angles, benchmark_trajectory(2000, seed=1)[1])
    assert angles.shape == (2000, 20) and t.shape == (2000,)
    np.testing.assert_allclose(np.diff(t), 0.01)
    assert (angles >= HUMAN_RANGE_RAD[:, 0] - 1e-12).all() and (angles <= HUMAN_RANGE_RAD[:, 1] + 1e-12).all()
    assert np.abs(np.diff(angles, axis=0)).max() < np.deg2rad(5.0)  # no jumps between 100 Hz frames


def test_trajectory_visits_every_pose() -> None:
    _, angles = benchmark_trajectory(2000, seed=0)
    keypoints = HumanHand().keypoints(angles)
    for tip in (8, 12, 16):
        assert np.linalg.norm(keypoints[:, 4] - keypoints[:, tip], axis=1).min() < 0.01  # a real pinch
    for pose in (OPEN, FIST, SPREAD):
        assert np.abs(angles - pose).max(axis=1).min() < np.deg2rad(5.0)


def test_the_trajectory_module_re_exports_the_human_poses() -> None:
    for name in ("OPEN", "FIST", "RELAXED", "SPREAD", "pinch_pose"):
        assert getattr(trajectory, name) is getattr(human_poses, name), name
    np.testing.assert_allclose(np.rad2deg(OPEN[:8]), [15, -10, 0, 0, 0, 0, 5, 0])
    np.testing.assert_allclose(np.rad2deg(FIST[4:8]), [0, 85, 95, 60])
    np.testing.assert_allclose(np.rad2deg(RELAXED[:4]), [10, 5, 15, 10])
    with pytest.raises(ValueError, match="n_frames must be >= 1, got 0"):
        benchmark_trajectory(0)


def test_min_jerk_profile_by_hand() -> None:
    s = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    # s^3 (10 - 15 s + 6 s^2): 0, 0.103515625, 0.5, 0.896484375, 1
    np.testing.assert_allclose(min_jerk(s), [0.0, 0.103515625, 0.5, 0.896484375, 1.0], rtol=0, atol=1e-15)
    # it starts and ends at rest: zero velocity and acceleration at both ends
    h = 1e-4
    for end in (0.0, 1.0):
        velocity = (min_jerk(np.array(end + h)) - min_jerk(np.array(end - h))) / (2 * h)
        acceleration = (min_jerk(np.array(end + h)) - 2 * min_jerk(np.array(end)) + min_jerk(np.array(end - h))) / h**2
        assert abs(velocity) < 1e-6 and abs(acceleration) < 1e-3
    assert (np.diff(min_jerk(np.linspace(0.0, 1.0, 101))) > 0).all()


def test_min_jerk_path_between_two_poses() -> None:
    path = min_jerk_path(OPEN, FIST, 10)
    assert path.shape == (10, 20)
    # the last frame is the end pose (to rounding: start + 1.0 * (end - start)), the first is one step on
    np.testing.assert_allclose(path[-1], FIST, rtol=0, atol=1e-15)
    np.testing.assert_allclose(path[4], (OPEN + FIST) / 2, atol=1e-15)  # frame 5 of 10: halfway, by symmetry
    np.testing.assert_allclose(path[0], OPEN + min_jerk(np.array(0.1)) * (FIST - OPEN), atol=1e-15)
    progress = (path - OPEN)[:, 5] / (FIST - OPEN)[5]  # index MCP flexion, 0 -> 85 deg
    assert (np.diff(progress) > 0).all()
    pinch = pinch_pose("index")
    np.testing.assert_allclose(min_jerk_path(pinch, pinch, 3), np.tile(pinch, (3, 1)))


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path: Path) -> None:
    path = tmp_path / "out" / "file.txt"
    write_text_atomic(path, "old")

    def broken(file: io.BufferedWriter) -> None:
        file.write(b"half")
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError):
        write_atomic(path, broken)
    assert path.read_text() == "old"
    assert [p.name for p in path.parent.iterdir()] == ["file.txt"]


def test_atomic_write_gives_ordinary_file_modes(tmp_path: Path) -> None:
    import os

    old = os.umask(0o022)
    try:
        fresh = tmp_path / "report.md"
        write_text_atomic(fresh, "a")
        assert fresh.stat().st_mode & 0o777 == 0o644  # not mkstemp's 0600: others can read the report
        os.umask(0o077)
        private = tmp_path / "private.md"
        write_text_atomic(private, "b")
        assert private.stat().st_mode & 0o777 == 0o600
        fresh.chmod(0o640)
        write_text_atomic(fresh, "c")  # replacing a file keeps its mode
        assert fresh.stat().st_mode & 0o777 == 0o640 and fresh.read_text() == "c"
    finally:
        os.umask(old)


def test_progress_prints_deciles_off_a_terminal() -> None:
    stream = io.StringIO()
    with Progress(50, "job", stream=stream) as bar:
        for _ in range(50):
            bar.update()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 11 and lines[-1].startswith("job [") and "50/50" in lines[-1]
    quiet = io.StringIO()
    with Progress(50, "job", stream=quiet, enabled=False) as bar:
        bar.update(50)
    assert quiet.getvalue() == ""
