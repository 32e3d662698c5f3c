"""Pinch intent (respilot.pipeline.intent): hysteresis, per-operator thresholds, explicit toggles winning,
smooth engagement of q_c, and the resgp_intent method end to end."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from respilot.calibration.fit import calibrate
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import load_pose_library
from respilot.errors import InvalidInputError, UnknownNameError
from respilot.evaluation.fidelity import FidelitySequence, evaluate_fidelity
from respilot.evaluation.fidelity_metrics import human_gaps_m
from respilot.evaluation.operators import paper_operators
from respilot.evaluation.sweep import workspace_sweep
from respilot.factory import build_pipeline, build_retargeter, intent_for, pipeline_recipe
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.io.toggles import ToggleEvent
from respilot.pipeline.intent import FingerThresholds, PinchIntent, finger_width_m, tip_gaps_m

BAND = FingerThresholds(close_m=0.030, open_m=0.040)


def _keypoints(index_gap_m: float) -> np.ndarray:
    """An open model hand with the thumb tip ``index_gap_m`` beyond the index tip along the finger (a tip pinch)
    and the middle and ring tips moved far away."""
    points = HumanHand().keypoints(np.zeros(20)).copy()
    axis = points[8] - points[6]
    points[4] = points[8] + index_gap_m * axis / np.linalg.norm(axis)
    points[12] += (0.0, 0.0, 0.2)
    points[16] += (0.0, 0.0, 0.2)
    return points


def _run(intent: PinchIntent, gaps_mm: Sequence[float], presses: dict[int, str] | None = None) -> list[bool]:
    """The index's engagement per frame over a hand-made gap sequence at 100 Hz (presses: frame -> finger)."""
    engaged = []
    for k, gap in enumerate(gaps_mm):
        events = [ToggleEvent(0.01 * k, presses[k], "scripted")] if presses and k in presses else []
        active, _ = intent.update(HandFrame(0.01 * k, None, _keypoints(1e-3 * gap)), events)
        engaged.append("index" in active)
    return engaged


def _switches(engaged: list[bool]) -> int:
    return int(np.count_nonzero(np.diff(np.array(engaged, dtype=int))))


def test_hysteresis_engages_once_and_releases_once_without_chatter() -> None:
    intent = PinchIntent({"index": BAND})
    closing = list(np.linspace(60, 8, 27))
    noisy_hold = [8 + 24 * (k % 2) for k in range(20)]  # 8 / 32 mm every other frame: inside the band, stays on
    opening = list(np.linspace(33, 61, 15))
    engaged = _run(intent, closing + noisy_hold + opening)
    assert _switches(engaged) == 2
    first_on = engaged.index(True)
    assert closing[first_on] < 30 <= closing[first_on - 1]  # below the close threshold, not before
    assert all(engaged[len(closing) : len(closing) + len(noisy_hold)])
    off = len(engaged) - engaged[::-1].index(True)  # first frame released
    assert (closing + noisy_hold + opening)[off] > 40 >= (closing + noisy_hold + opening)[off - 1]

    intent.reset()
    chatter = [31 - 2 * (k % 2) for k in range(30)]  # 31 / 29 mm around the close threshold: one engagement, kept
    assert _switches(_run(intent, chatter)) == 1

    intent.reset()
    assert not any(_run(intent, list(np.linspace(5, 28, 20))))  # opening from a touch: never engaged
    intent.reset()
    assert _run(intent, [20.0] * 10) == [False] + [True] * 9  # still below the threshold: engaged once its rate is known


def test_a_side_pinch_is_not_a_tip_pinch() -> None:
    intent = PinchIntent({"index": BAND})
    points = _keypoints(0.05)
    points[4] = points[6] + (0.0, 0.0, 0.003)  # the thumb on the index's PIP joint: tip 20+ mm away, PIP 3 mm
    for k in range(5):
        assert intent.update(HandFrame(0.01 * k, None, points))[0] == frozenset()


def test_thresholds_from_the_calibration_pinch_poses(human: HumanHand) -> None:
    library = load_pose_library()
    operator = SyntheticOperator("intent", hand_length_m=human.hand_length_m, hand_breadth_m=human.hand_breadth_m, seed=3)
    samples = operator.calibrate(library)
    intent = PinchIntent.from_samples(samples, human)
    keypoints = {s.pose_id: s.keypoints_palm_m for s in samples if s.keypoints_palm_m is not None}
    assert len(keypoints) == len(samples)
    width = finger_width_m(list(keypoints.values()))
    assert 0.012 < width < 0.030  # a human finger's width
    for finger in ("index", "middle", "ring"):
        gaps = [tip_gaps_m(k)[finger] for pose, k in keypoints.items() if pose.startswith(f"pinch_{finger}")]
        assert len(gaps) == 3  # near, half, far
        band = intent.thresholds[finger]
        assert band.close_m == pytest.approx(max(gaps) + width / 2) and band.open_m == pytest.approx(max(gaps) + width)
        assert 0.015 < band.close_m < band.open_m < 0.060
    default = PinchIntent.default()
    band = default.thresholds["index"]
    assert band.close_m == pytest.approx(0.020 + finger_width_m([HumanHand().keypoints(np.zeros(20))]) / 2)
    with pytest.raises(InvalidInputError, match="close < open"):
        FingerThresholds(0.04, 0.03)
    with pytest.raises(UnknownNameError):
        PinchIntent({"pinky": BAND})
    with pytest.raises(InvalidInputError, match="blend_frames"):
        PinchIntent({"index": BAND}, blend_frames=0)
    with pytest.raises(InvalidInputError, match="finite"):
        default.update(HandFrame(0.0, None, np.full((21, 3), np.nan)))


def test_explicit_toggles_win_and_hold_the_constraint_open() -> None:
    intent = PinchIntent({"index": BAND})
    gaps = [60.0] * 3 + [10.0] * 10 + [60.0] * 5 + [10.0] * 5
    engaged = _run(intent, gaps, presses={5: "index"})  # intent engaged at frame 3; the press opens it
    assert engaged[3:5] == [True, True] and not any(engaged[5:13])  # held open although the hand still pinches
    assert all(engaged[18:])  # the hand opened past the open threshold: intent engages on the next pinch

    intent.reset()
    engaged = _run(intent, [10.0] * 12, presses={2: "index", 6: "index"})
    assert engaged[:2] == [False, True] and not any(engaged[2:6]) and all(engaged[6:])  # pressed again: engaged
    assert intent.states()["index"] == "pedal"

    intent.reset()
    engaged = _run(intent, [60.0] * 10, presses={2: "index", 7: "index"})  # a press engages an open hand
    assert engaged == [False] * 2 + [True] * 5 + [False] * 3
    _, reason = intent.update(HandFrame(1.0, None, _keypoints(0.06)), [ToggleEvent(1.0, "index", "pedal")])
    assert reason == "index: pedal 60 mm"


def _window(hand: RobotHand) -> tuple[list[HandFrame], int]:
    """2 s of a synthetic operator's sweep around its first index pinch."""
    profile = paper_operators()[0]
    t_s, angles = workspace_sweep(profile, passes=1)
    keypoints = profile.operator.hand.keypoints(angles)
    first = int(np.flatnonzero(human_gaps_m(keypoints)[:, 0] < 0.015)[0])
    start = max(first - 60, 0)
    frames = [HandFrame(float(t_s[k]), angles[k], keypoints[k]) for k in range(start, start + 200)]
    return frames, first - start


def test_engagement_is_smoother_than_a_pedal_press(allegro: RobotHand) -> None:
    frames, _ = _window(allegro)
    with_intent = build_pipeline(build_retargeter("hkvm", allegro), intent=PinchIntent.default())
    results = [with_intent.compute_desired_q(frame) for frame in frames]
    on = next(k for k, r in enumerate(results) if "index" in r.constrained)
    assert results[on].intent.startswith("index: intent")
    pedal = build_pipeline(build_retargeter("hkvm", allegro))
    pressed = [
        pedal.compute_desired_q(frame, [ToggleEvent(frame.timestamp_s, "index", "pedal")] if k == on else [])
        for k, frame in enumerate(frames)
    ]
    assert "index" in pressed[on].constrained

    def largest_step(rows: list[np.ndarray]) -> float:
        q = np.stack(rows)
        return float(np.abs(np.diff(q[on - 1 : on + 8], axis=0)).max())

    intent_step = largest_step([r.q_c for r in results])
    pedal_step = largest_step([r.q_c for r in pressed])
    q_d_step = largest_step([r.q_d for r in results])
    assert intent_step < 0.5 * pedal_step  # the cross-fade spreads the projection's correction over 4 frames
    assert intent_step < q_d_step + pedal_step / 4 + 0.02
    tips = [allegro.fingertips["thumb"], allegro.fingertips["index"]]
    gap = np.linalg.norm(np.diff(allegro.keypoint_positions(results[on + 4].q_c)[tips], axis=0))
    assert gap == pytest.approx(0.01, abs=1e-4)  # the blend is over: the paper's 1 cm


@pytest.fixture(scope="module")
def calibration(allegro: RobotHand) -> Calibration:
    library = load_pose_library(hand=allegro)
    operator = paper_operators()[0].operator
    return calibrate(operator.calibrate(library), allegro, library, operator={"name": "p"}, direct_gp=False)


def test_resgp_intent_end_to_end(allegro: RobotHand, calibration: Calibration) -> None:
    frames, first = _window(allegro)
    evaluation = evaluate_fidelity(
        [FidelitySequence("window", frames, calibration)], allegro, methods=("resgp", "resgp_intent"), keep_traces=0
    )
    intent, plain = evaluation["results"]["resgp_intent"], evaluation["results"]["resgp"]
    assert intent["pinch_frames"] > 5 and intent["engaged_pinches"] == intent["pinches"] >= 1
    assert intent["contact"] >= 0.9 > plain["contact"]
    assert intent["false_engagement"] == 0.0 and intent["engagement_delay_ms"] <= 50.0
    built = pipeline_recipe("resgp_intent", allegro, calibration=calibration)()
    assert isinstance(built.intent, PinchIntent)
    assert built.intent.thresholds == intent_for("resgp_intent", calibration).thresholds  # type: ignore[union-attr]
    assert intent_for("resgp", calibration) is None and build_pipeline(build_retargeter("hkvm", allegro)).intent is None
    built.compute_desired_q(frames[first - 1])
    result = built.compute_desired_q(frames[first])
    assert "index" in result.constrained and "index: intent" in result.intent


def test_the_fidelity_command_accepts_resgp_intent() -> None:
    import argparse

    from respilot.cli.evaluate_fidelity import register_fidelity

    parser = argparse.ArgumentParser()
    register_fidelity(parser.add_subparsers())
    args = parser.parse_args(["fidelity", "--methods", "hkvm", "resgp", "resgp_intent", "--out", "unused"])
    assert args.methods == ["hkvm", "resgp", "resgp_intent"]
