"""Pinch intent (respilot.pipeline.intent): hysteresis, per-operator thresholds, explicit toggles winning,
smooth engagement of q_c, and the resgp_intent method end to end."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from respilot.calibration.fit import calibrate
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import load_pose_library
from respilot.errors import InvalidInputError, UnknownNameError
from respilot.evaluation.fidelity import FidelitySequence, evaluate_fidelity, with_frame_rate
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


def pinch_keypoints(index_gap_m: float) -> np.ndarray:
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
        active, _ = intent.update(HandFrame(0.01 * k, None, pinch_keypoints(1e-3 * gap)), events)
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
    points = pinch_keypoints(0.05)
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
    with pytest.raises(InvalidInputError, match="blend_s"):
        PinchIntent({"index": BAND}, blend_s=0.0)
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
    _, reason = intent.update(HandFrame(1.0, None, pinch_keypoints(0.06)), [ToggleEvent(1.0, "index", "pedal")])
    assert reason == "index: pedal 60 mm"


def _two_fingers(index_gap_m: float, middle_gap_m: float) -> np.ndarray:
    """A model hand whose thumb tip is ``index_gap_m`` from the index tip and ``middle_gap_m`` from the middle tip,
    both tip pinches (the thumb beyond the tips, on the far side from the PIPs); the ring far away."""
    points = HumanHand().keypoints(np.zeros(20)).copy()
    thumb = points[8] + np.array([0.0, 0.0, 0.3])  # far above the tips; then the tips are moved to the wanted gaps
    points[4] = thumb
    for tip, pip, gap in ((8, 6, index_gap_m), (12, 10, middle_gap_m)):
        toward = (points[tip] - thumb) / np.linalg.norm(points[tip] - thumb)
        shift = thumb + gap * toward - points[tip]
        points[tip] += shift
        points[pip] += shift + 0.05 * toward  # the PIP behind the tip, seen from the thumb
    points[16] += (0.0, 0.0, -0.2)
    return points


def test_intent_engages_one_finger_at_a_time_and_follows_a_change_of_finger() -> None:
    intent = PinchIntent({"index": BAND, "middle": BAND})
    gaps = [(0.06, 0.06)] * 3 + [(0.02, 0.025)] * 5 + [(0.035, 0.012)] * 5 + [(0.012, 0.012)] * 3 + [(0.06, 0.06)] * 3
    active = []
    for k, (index, middle) in enumerate(gaps):
        engaged, _ = intent.update(HandFrame(0.01 * k, None, _two_fingers(index, middle)))
        active.append(tuple(sorted(engaged)))
    assert active[3:8] == [("index",)] * 5  # both below the close threshold: the nearer one alone
    # the index opens into its band (35 mm: above close, below open) as the middle closes: the middle takes over
    assert active[8:13] == [("middle",)] * 5
    assert active[13:16] == [("middle",)] * 3  # the engaged finger still pinches: no switch back and forth
    assert active[16:] == [()] * 3
    assert PinchIntent({"index": BAND, "middle": BAND}, max_intent=2).update(HandFrame(0.0, None, _two_fingers(0.02, 0.02)))
    both = PinchIntent({"index": BAND, "middle": BAND}, max_intent=2)
    for k in range(3):
        engaged, _ = both.update(HandFrame(0.01 * k, None, _two_fingers(0.02, 0.025)))
    assert engaged == {"index", "middle"}
    with pytest.raises(InvalidInputError, match="max_intent"):
        PinchIntent({"index": BAND}, max_intent=0)


def test_with_more_fingers_a_finger_about_as_near_joins_and_a_hovering_one_does_not() -> None:
    grasp = PinchIntent({"index": BAND, "middle": BAND}, max_intent=3)
    for k in range(3):  # both tips 15-18 mm from the thumb: a tripod round something small
        engaged, _ = grasp.update(HandFrame(0.01 * k, None, _two_fingers(0.015, 0.018)))
    assert engaged == {"index", "middle"} and grasp.engaged_order() == ("index", "middle")
    # the first pinches at d, the joined finger is held touching the thumb's tip; both from where the robot tips are
    gaps = {"index": 0.05, "middle": 0.06}
    ramp = [grasp.hold_distances_m(0.010, {"index": 0.024, "middle": 0.024}, gaps.__getitem__) for _ in range(5)]
    assert ramp[0] == pytest.approx({"index": 0.040, "middle": 0.051})  # a quarter of the way
    assert ramp[3] == ramp[4] == pytest.approx({"index": 0.010, "middle": 0.024})  # there after four frames
    hover = PinchIntent({"index": BAND, "middle": BAND}, max_intent=3)
    for k in range(3):  # the index pinches at 10 mm, the middle hovers at 28 mm (below its close threshold)
        engaged, _ = hover.update(HandFrame(0.01 * k, None, _two_fingers(0.010, 0.028)))
    assert engaged == {"index"}
    assert hover.hold_distances_m(0.010, {"index": 0.024}, {"index": 0.010}.__getitem__) == {"index": 0.010}
    for k in range(3, 6):  # the index opens past its open threshold: the middle, pinching now, is the first
        engaged, _ = hover.update(HandFrame(0.01 * k, None, _two_fingers(0.045, 0.012)))
    assert engaged == {"middle"} and hover.engaged_order() == ("middle",)


def test_a_grasp_pipeline_holds_the_joined_finger_beside_the_pinch(allegro: RobotHand) -> None:
    from respilot.constraints import ConstraintConfig
    from respilot.hands.collision import SelfCollisionModel

    intent = PinchIntent({"index": BAND, "middle": BAND}, max_intent=3)
    config = ConstraintConfig(self_collision_margin_m=0.001)
    pipeline = build_pipeline(build_retargeter("hkvm", allegro), constraint=config, intent=intent)
    results = [pipeline.compute_desired_q(HandFrame(0.01 * k, None, _two_fingers(0.015, 0.018))) for k in range(10)]
    assert results[-1].constrained == {"index", "middle"}
    tips = allegro.keypoint_positions(results[-1].q_c)[[allegro.fingertips[f] for f in ("thumb", "index", "middle")]]
    np.testing.assert_allclose(np.linalg.norm(tips[1:] - tips[0], axis=1), [0.010, 0.024], atol=1e-4)
    assert SelfCollisionModel(allegro).contacts(results[-1].q_c, results[-1].constrained) == []
    steps = np.abs(np.diff(np.stack([r.q_c for r in results]), axis=0)).max(axis=1)
    assert steps.max() < 0.5  # engaged together, faded in


def test_a_release_fades_and_a_faded_configuration_in_the_way_is_moved_apart() -> None:
    intent = PinchIntent({"index": BAND}, blend_s=0.04)
    lower, upper, q_d = np.full(2, -1.0), np.full(2, 1.0), np.zeros(2)
    target = np.array([0.8, 0.0])  # the projection's answer while the index is engaged
    for k in range(3):
        intent.update(HandFrame(0.01 * k, None, pinch_keypoints(0.01)))
        np.testing.assert_array_equal(intent.fade.apply(q_d, target, lower, upper), target)  # engaging: no joint-space fade
    intent.update(HandFrame(0.03, None, pinch_keypoints(0.06)))  # opened past the open threshold: released

    def clear(q: np.ndarray) -> np.ndarray:  # a 'link' in the way: q[1] >= 0.1 while 0.3 < q[0] < 0.7
        return np.array([q[0], max(q[1], 0.1)]) if 0.3 < q[0] < 0.7 else q

    path = [intent.fade.apply(q_d, q_d.copy(), lower, upper, clear) for _ in range(4)]
    np.testing.assert_allclose(path[0], [0.6, 0.1])  # a quarter of the way back to q_c = q_d, moved apart
    np.testing.assert_allclose(path[1], [0.4, 0.1])  # a third of the rest from there, still in the way: moved
    np.testing.assert_allclose(path[2], [0.2, 0.05])  # half the rest, clear
    np.testing.assert_allclose(path[3], q_d)  # ... and the fade ends at q_c on time
    assert max(np.abs(np.diff(np.stack([target, *path]), axis=0)).max(axis=1)) <= 0.2 + 1e-12  # no step beyond the fade's


def test_the_end_of_a_detour_fades_out_and_waits_beside_the_obstacle() -> None:
    intent = PinchIntent({"index": BAND}, blend_s=0.04)
    lower, upper, q_d = np.full(2, -1.0), np.full(2, 1.0), np.zeros(2)
    held = np.array([0.4, 0.0])  # the projection held a finger aside (a detour) ...
    np.testing.assert_array_equal(intent.fade.apply(q_d, held, lower, upper, detour=True), held)
    np.testing.assert_allclose(intent.fade.apply(q_d, q_d, lower, upper), [0.3, 0.0])  # ... and let go: a quarter back

    def clear(q: np.ndarray) -> np.ndarray:  # the straight way back is blocked below 0.25 for 40 more frames (0.4 s)
        blocked[0] -= 1
        return np.array([max(q[0], 0.25), 0.0]) if blocked[0] >= 0 else q

    blocked = [40]
    path = [intent.fade.apply(q_d, q_d, lower, upper, clear) for _ in range(44)]
    x = [float(q[0]) for q in path]
    assert x[:40] == pytest.approx([0.25] * 40)  # waits beside the obstacle, however long, without counting down ...
    assert x[40] == pytest.approx(0.25 * 2 / 3) and x[41] == pytest.approx(0.25 / 3) and x[42] == 0.0  # ... then fades on
    assert max(abs(b - a) for a, b in itertools.pairwise([0.3, *x])) < 0.1  # no step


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


def test_resgp_grasp_is_resgp_intent_with_two_fingers(calibration: Calibration) -> None:
    from respilot.factory import constraint_for, retargeting_method

    grasp, single = intent_for("resgp_grasp", calibration), intent_for("resgp_intent", calibration)
    assert grasp is not None and single is not None
    assert (grasp.max_intent, single.max_intent) == (2, 1) and grasp.thresholds == single.thresholds
    assert constraint_for("resgp_grasp") == constraint_for("resgp_intent")  # the same self-collision stage
    assert retargeting_method("resgp_grasp") == "resgp"
    assert PinchIntent.default(max_intent=2).max_intent == 2  # without a calibration too


def test_the_fidelity_command_accepts_resgp_intent() -> None:
    import argparse

    from respilot.cli.evaluate_fidelity import register_fidelity

    parser = argparse.ArgumentParser()
    register_fidelity(parser.add_subparsers())
    args = parser.parse_args(["fidelity", "--methods", "hkvm", "resgp", "resgp_intent", "resgp_grasp", "--out", "unused"])
    assert args.methods == ["hkvm", "resgp", "resgp_intent", "resgp_grasp"]


def test_teleop_from_a_recording_tells_the_intent(
    tmp_path: Path, allegro: RobotHand, calibration: Calibration, capsys: pytest.CaptureFixture[str]
) -> None:
    from respilot.calibration.file import save_calibration
    from respilot.cli import main

    frames, _ = _window(allegro)
    session, calibration_file = tmp_path / "pinch.npz", tmp_path / "op.json"
    np.savez(
        session,
        t=np.array([f.timestamp_s for f in frames]),
        glove_angles=np.stack([f.glove_angles_rad for f in frames]),
        keypoints=np.stack([f.keypoints_palm_m for f in frames]),
    )
    save_calibration(calibration, calibration_file)
    argv = ["teleop", "--recording", str(session), "--out", str(tmp_path / "q.npz"), "--method", "resgp_intent"]
    assert main([*argv, "--calibration", str(calibration_file)]) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if "intent:" in line]  # status lines: stderr
    assert lines and "intent: index engaged (intent" in lines[0], lines
    assert any("intent: index released" in line for line in lines[1:]), lines  # the window's pinch opens again


def test_an_engagement_takes_as_long_at_a_cameras_rate(allegro: RobotHand) -> None:
    """The ramp to d lasts 40 ms by the timestamps: at 30 frames/s the fingertips touch one frame after the engaging
    frame (frame-counted, the 4 frames took 133 ms, most of a short pinch), at 100 Hz three."""
    frames, _ = _window(allegro)
    tips = [allegro.fingertips["thumb"], allegro.fingertips["index"]]
    for rate_hz, frames_to_d in ((30.0, 1), (100.0, 3)):
        sampled = with_frame_rate(FidelitySequence("window", frames), rate_hz).frames
        pipeline = build_pipeline(build_retargeter("hkvm", allegro), intent=PinchIntent.default())
        results = [pipeline.compute_desired_q(frame) for frame in sampled]
        on = next(k for k, r in enumerate(results) if "index" in r.constrained)
        gaps = [float(np.linalg.norm(np.diff(allegro.keypoint_positions(r.q_c)[tips], axis=0))) for r in results]
        assert gaps[on + frames_to_d - 1] > 0.0102  # still on the way ...
        assert gaps[on + frames_to_d] == pytest.approx(0.01, abs=1e-4)  # ... and at the paper's 1 cm 40 ms on
