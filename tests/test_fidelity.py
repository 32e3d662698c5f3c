"""The fidelity evaluation: each metric on hand-made sequences with known answers, the self-collision proxies
on hand-made configurations, and a short ``evaluate fidelity`` run writing its three files."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from respilot.cli.evaluate_fidelity import register_fidelity
from respilot.errors import ConfigError, InvalidInputError, ModelError
from respilot.evaluation.fidelity_metrics import episodes, human_gaps_m, pinch_metrics, pool, smoothness_metrics
from respilot.hands.collision import SelfCollisionModel
from respilot.hands.robot import RobotHand

RATE_HZ = 100.0


@pytest.fixture(scope="module")
def collision(allegro: RobotHand) -> SelfCollisionModel:
    return SelfCollisionModel(allegro)


def _pinch_sequence() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """100 frames at 100 Hz: the operator pinches index to thumb (10 mm) in frames 20-49, middle and ring stay
    100 mm away. The robot's index tip is 5 mm from the thumb in 20-24, 20 mm in 25-34, 30 mm in 35-49, 60 mm
    elsewhere; the index constraint engages at frame 25 and again, falsely, in 60-69."""
    t_s = np.arange(100) / RATE_HZ
    human = np.full((100, 3), 0.100)
    human[:, 0] = 0.050
    human[20:50, 0] = 0.010
    robot = np.full((100, 3), 0.080)
    robot[:, 0] = 0.060
    robot[20:25, 0], robot[25:35, 0], robot[35:50, 0] = 0.005, 0.020, 0.030
    engaged = np.zeros((100, 3), dtype=bool)
    engaged[25:50, 0] = True
    engaged[60:70, 0] = True
    return t_s, human, robot, engaged


def test_pinch_metrics_of_a_known_pinch() -> None:
    metrics = pinch_metrics(*_pinch_sequence())
    assert metrics["pinch_frames"] == 30 and metrics["pinches"] == 1
    assert metrics["contact"] == pytest.approx(15 / 30)  # 5 + 10 frames with centres <= 25 mm
    assert metrics["overclosed"] == pytest.approx(5 / 30)
    assert metrics["apart_frames"] == 70 + 100 + 100
    assert metrics["false_engagement"] == pytest.approx(10 / 270)
    assert metrics["engagement_delay_ms"] == pytest.approx(50.0)  # frame 20 -> frame 25 at 100 Hz
    assert metrics["per_finger"]["index"]["contact"] == pytest.approx(0.5)
    assert metrics["per_finger"]["middle"]["contact"] is None  # no middle pinch: no share
    assert metrics["median_pinch_gap_mm"] == pytest.approx(25.0)  # 5 x 5 mm, 10 x 20 mm, 15 x 30 mm


def test_pinch_metrics_without_engagement_or_pinches() -> None:
    t_s, human, robot, _ = _pinch_sequence()
    metrics = pinch_metrics(t_s, human, robot, np.zeros_like(human, dtype=bool))
    assert metrics["engagement_delay_ms"] is None and metrics["false_engagement"] == 0.0
    far = pinch_metrics(t_s, np.full_like(human, 0.1), robot, np.zeros_like(human, dtype=bool))
    assert far["contact"] is None and far["overclosed"] is None and far["pinch_frames"] == 0


def test_episodes_and_human_gaps() -> None:
    assert episodes(np.array([0, 1, 1, 0, 1], dtype=bool)) == [(1, 3), (4, 5)]
    assert episodes(np.zeros(4, dtype=bool)) == []
    keypoints = np.zeros((2, 21, 3))
    keypoints[:, 8] = [0.0, 0.0, 0.012]  # index tip 12 mm from the thumb tip (at the origin)
    keypoints[:, 12] = [0.0, 0.03, 0.04]
    gaps = human_gaps_m(keypoints)
    np.testing.assert_allclose(gaps[0], [0.012, 0.05, 0.0])
    with pytest.raises(InvalidInputError, match=r"\(T, 21, 3\)"):
        human_gaps_m(np.zeros((2, 20, 3)))


def test_smoothness_of_a_ramp_a_flip_and_a_parabola() -> None:
    ramp = np.outer(np.arange(50), np.full(16, 0.01))
    smooth = smoothness_metrics(ramp)
    assert smooth["largest_step_rad"] == pytest.approx(0.01) and smooth["flips"] == 0
    assert smooth["jerk_rms"] == pytest.approx(0.0, abs=1e-12)
    flip = np.zeros((100, 16))
    flip[50:, 3] = 0.6  # one joint jumps by 0.6 rad between frames 49 and 50
    metrics = smoothness_metrics(flip)
    assert metrics["flips"] == 1 and metrics["largest_step_rad"] == pytest.approx(0.6)
    # second differences +0.6 (frame 49) and -0.6 (frame 50), zero elsewhere
    assert metrics["jerk_rms"] == pytest.approx(np.sqrt(2 * 0.36 / (98 * 16)))
    parabola = np.outer(0.5 * 0.002 * np.arange(60) ** 2, np.ones(4))  # second difference 0.002 everywhere
    assert smoothness_metrics(parabola)["jerk_rms"] == pytest.approx(0.002)
    with pytest.raises(InvalidInputError, match="q must be"):
        smoothness_metrics(np.zeros(5))


def test_pooling_two_sequences_counts_both() -> None:
    t_s, human, robot, engaged = _pinch_sequence()
    part = {**pinch_metrics(t_s, human, robot, engaged), **smoothness_metrics(np.zeros((100, 16)))}
    part.update(frames=100, self_collision=4, collision_pairs={"a / b": 4}, collision_depths_mm=[2.0, 3.0, 4.0, 5.0])
    pooled = pool([part, part])
    assert pooled["pinch_frames"] == 60 and pooled["contact"] == pytest.approx(0.5)
    assert pooled["false_engagement"] == pytest.approx(10 / 270)
    assert pooled["self_collision"] == 8 and pooled["self_collision_share"] == pytest.approx(0.04)
    assert pooled["collision_pairs"] == {"a / b": 8} and pooled["engagement_delay_ms"] == pytest.approx(50.0)
    assert pooled["median_collision_depth_mm"] == pytest.approx(3.5)
    with pytest.raises(InvalidInputError, match="nothing to pool"):
        pool([])


def _q(**joints: float) -> np.ndarray:
    q = np.zeros(16)
    for name, value in joints.items():
        q[int(name[1:])] = value
    return q


def test_open_hands_do_not_collide(collision: SelfCollisionModel) -> None:
    assert collision.contacts(np.zeros(16)) == []
    assert collision.contacts(_q(q12=0.8, q13=0.3)) == []  # thumb opposed, fingers open
    assert collision.contacts(_q(q0=0.47, q1=1.0, q4=-0.47, q5=1.0)) == []  # flexed, twisted apart
    assert all(d >= -collision.penetration_m for d in collision.distances_m(np.zeros(16)))


def test_crossed_fingers_and_a_finger_into_the_palm_collide(collision: SelfCollisionModel) -> None:
    crossed = collision.contacts(_q(q0=-0.47, q1=1.0, q4=0.47, q5=1.0))  # index and middle flexed toward each other
    assert {contact.groups for contact in crossed} == {("index", "middle")}
    assert max(contact.depth_m for contact in crossed) > 0.01
    palm = collision.contacts(_q(q12=1.396, q13=1.163, q14=1.644, q15=1.719))  # thumb curled into the palm
    assert [(c.groups, c.second) for c in palm] == [(("palm", "thumb"), "link_15.0_tip_0")]
    assert palm[0].depth_m == pytest.approx(0.0213, abs=0.002)


def test_a_pinching_pair_is_exempt_where_it_meets(allegro: RobotHand, collision: SelfCollisionModel) -> None:
    thumb, index = allegro.fingertips["thumb"], allegro.fingertips["index"]
    joints = [12, 13, 14, 15, 0, 1, 2, 3]

    def squeeze(x: np.ndarray) -> list[float]:
        q = np.zeros(16)
        q[joints] = x
        tips = allegro.keypoint_positions(q)
        return [float(np.linalg.norm(tips[thumb] - tips[index])) - 0.010]  # centres 10 mm apart: overclosed

    start = np.array([1.0, 0.5, 0.5, 0.5, 0.0, 0.8, 0.5, 0.3])
    fit = least_squares(squeeze, start, bounds=(allegro.lower_rad[joints], allegro.upper_rad[joints]))
    q = np.zeros(16)
    q[joints] = fit.x
    contacts = collision.contacts(q)
    assert ("link_3.0_tip_0", "link_15.0_tip_0") in {(c.first, c.second) for c in contacts}
    assert all(c.groups == ("index", "thumb") for c in contacts)
    assert collision.contacts(q, pinching={"index"}) == []
    assert collision.contacts(q, pinching={"middle"}) == contacts  # another finger's pinch exempts nothing here


def test_negative_penetration_is_refused(allegro: RobotHand) -> None:
    with pytest.raises(ModelError, match="penetration_m"):
        SelfCollisionModel(allegro, penetration_m=-0.001)


def _run(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    register_fidelity(parser.add_subparsers())
    args = parser.parse_args(["fidelity", *argv])
    return int(args.run(args))


def test_cli_writes_the_table_the_json_and_the_figure(tmp_path: Path) -> None:
    out = tmp_path / "fidelity"
    assert _run("--operators", "1", "--passes", "1", "--methods", "hkvm", "--out", str(out)) == 0
    payload = json.loads((out / "fidelity.json").read_text())
    hkvm = payload["results"]["hkvm"]
    for key in ("contact", "overclosed", "false_engagement", "flips", "jerk_rms", "self_collision", "largest_step_rad"):
        assert key in hkvm
    assert 0.0 < hkvm["contact"] <= 1.0 and hkvm["false_engagement"] == 0.0 and hkvm["engagement_delay_ms"] is None
    assert hkvm["pinch_frames"] > 50 and hkvm["frames"] == payload["sequences"][0]["frames"] > 2000
    assert "delays_ms" not in hkvm and "collision_depths_mm" not in hkvm  # bulky lists stay out of the JSON
    assert hkvm["held_frames"] == 0 and hkvm["self_collision"] <= hkvm["frames"]
    assert hkvm["self_collision"] == 0 or hkvm["median_collision_depth_mm"] > 1.0
    assert "| HKVM |" in (out / "fidelity.md").read_text()
    assert (out / "fidelity.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_on_a_recording_and_its_bad_input(tmp_path: Path, human: object) -> None:
    from respilot.evaluation.operators import paper_operators
    from respilot.evaluation.sweep import workspace_sweep

    profile = paper_operators()[1]
    t_s, angles = workspace_sweep(profile, passes=1)
    keypoints = profile.operator.hand.keypoints(angles)
    first = int(np.flatnonzero(human_gaps_m(keypoints).min(axis=1) < 0.015)[0])  # 4 s around the first pinch
    window = slice(max(first - 100, 0), max(first - 100, 0) + 400)
    recording = tmp_path / "pinches.npz"
    np.savez(recording, t=t_s[window], keypoints=keypoints[window])
    out = tmp_path / "out"
    assert _run("--operators", "0", "--recording", str(recording), "--methods", "dexpilot", "--out", str(out)) == 0
    payload = json.loads((out / "fidelity.json").read_text())
    assert payload["sequences"][0]["name"] == "pinches" and payload["sequences"][0]["frames"] == 400
    dexpilot = payload["results"]["dexpilot"]
    assert dexpilot["pinch_frames"] > 0 and dexpilot["contact"] is not None
    with pytest.raises(ConfigError, match="resgp need each recording's calibration"):
        _run("--operators", "0", "--recording", str(recording), "--methods", "resgp", "--out", str(out))
    with pytest.raises(ConfigError, match="nothing to evaluate"):
        _run("--operators", "0", "--methods", "hkvm", "--out", str(out))
    with pytest.raises(ConfigError, match="--passes"):
        _run("--operators", "1", "--passes", "0", "--methods", "hkvm", "--out", str(out))
