"""``evaluate fidelity --frame-rate-hz``: the synthetic operators' sweeps resampled to another input rate (a camera's
30 frames/s, a glove's 120), by linear interpolation in time (respilot.evaluation.fidelity.with_frame_rate)."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from respilot.errors import ConfigError, InvalidInputError
from respilot.evaluation.fidelity import FidelitySequence, operator_sequence, with_frame_rate, with_tracking_noise
from respilot.evaluation.operators import paper_operators
from respilot.frames import HandFrame
from respilot.hands.robot import RobotHand


@pytest.fixture(scope="module")
def sweep(allegro: RobotHand) -> FidelitySequence:
    sequence = operator_sequence(paper_operators()[0], allegro, passes=1, calibrate=False)
    return dataclasses.replace(sequence, frames=sequence.frames[:601])  # 6 s at 100 Hz


def test_a_sweep_resampled_at_a_cameras_rate(sweep: FidelitySequence) -> None:
    camera = with_frame_rate(sweep, 30.0)
    t = np.array([f.timestamp_s for f in camera.frames])
    assert len(t) == 181 and camera.frame_rate_hz == 30.0  # 0 ... 6 s
    np.testing.assert_allclose(np.diff(t), 1 / 30, atol=1e-12)
    for k in (0, 3, 180):  # at 0.1 s, 0.2 s, ...: exactly the 100 Hz frames there
        original = sweep.frames[round(100 * t[k])]
        np.testing.assert_allclose(camera.frames[k].glove_angles_rad, original.glove_angles_rad, atol=1e-12)
        np.testing.assert_allclose(camera.frames[k].keypoints_palm_m, original.keypoints_palm_m, atol=1e-12)
    a, b = sweep.frames[3], sweep.frames[4]  # 1/30 s lies a third of the way from 30 to 40 ms
    np.testing.assert_allclose(camera.frames[1].keypoints_palm_m, (2 * a.keypoints_palm_m + b.keypoints_palm_m) / 3, atol=1e-12)
    glove = with_frame_rate(sweep, 120.0)
    assert len(glove.frames) == 721


def test_bad_resampling_is_refused(sweep: FidelitySequence) -> None:
    for bad in (5.0, 2000.0, float("nan")):
        with pytest.raises(InvalidInputError, match="frame rate"):
            with_frame_rate(sweep, bad)
    with pytest.raises(InvalidInputError, match="before adding tracking noise"):
        with_frame_rate(with_tracking_noise(sweep, 0.002), 30.0)
    stalled = dataclasses.replace(sweep, frames=[sweep.frames[0], sweep.frames[0]])
    with pytest.raises(InvalidInputError, match="increasing timestamps"):
        with_frame_rate(stalled, 30.0)
    keypoints_only = [HandFrame.from_keypoints(f.keypoints_palm_m, f.timestamp_s) for f in sweep.frames[:10]]
    with pytest.raises(InvalidInputError, match="glove angles"):
        with_frame_rate(dataclasses.replace(sweep, frames=keypoints_only), 30.0)


def test_the_cli_takes_the_frame_rate(tmp_path: Path, allegro: RobotHand, fidelity_cli: Callable[[list[str]], int]) -> None:
    out = tmp_path / "camera"
    argv = ["--operators", "1", "--passes", "1", "--methods", "hkvm", "--frame-rate-hz", "30", "--out", str(out)]
    assert fidelity_cli(argv) == 0
    payload = json.loads((out / "fidelity.json").read_text())
    entry = payload["sequences"][0]
    full = operator_sequence(paper_operators()[0], allegro, passes=1, calibrate=False)
    assert entry["frame_rate_hz"] == 30.0 and entry["frames"] == len(with_frame_rate(full, 30.0).frames)
    assert 0.29 < entry["frames"] / len(full.frames) < 0.31
    assert "sampled at 30 frames/s" in (out / "fidelity.md").read_text()
    for bad in ("5", "5000", "nan"):
        with pytest.raises(ConfigError, match="--frame-rate-hz"):
            fidelity_cli(["--operators", "1", "--frame-rate-hz", bad, "--out", str(out)])
