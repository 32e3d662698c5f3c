"""IK baseline: derivatives, recovery of robot poses, unreachable targets, limits, warm start, presets."""

from __future__ import annotations

import time
from pathlib import Path

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from respilot.config import HumanHandSize, IKConfig, IKNewtonOptions, config_to_dict, convert_config, load_config
from respilot.errors import ConfigError, UnknownNameError
from respilot.factory import build_retargeter
from respilot.frames import HandFrame, keypoint_index
from respilot.glove import HUMAN_RANGE_RAD
from respilot.hands.human import HumanHand
from respilot.hands.human_poses import FIST, OPEN, RELAXED
from respilot.hands.robot import RobotHand
from respilot.retarget import Status, WarmStartedRetargeter
from respilot.retarget.ik import IKObjective, IKRetargeter

from .test_robot_hand import pincer  # noqa: F401  (fixture)

ORIGIN = (0.0, 0.0, 0.0)  # the human wrist at the palm origin: robot tips can be used as human tips directly
BENT = np.deg2rad(np.r_[20, 10, 30, 20, np.tile([5, 60, 60, 40], 4)])


def middle_range(hand: RobotHand, rng: np.random.Generator, share: float = 0.6) -> np.ndarray:
    centre, half = (hand.lower_rad + hand.upper_rad) / 2, (hand.upper_rad - hand.lower_rad) / 2
    return rng.uniform(centre - share * half, centre + share * half)


def robot_tip_frame(retargeter: IKRetargeter, human: HumanHand, q: np.ndarray, t: float = 0.0) -> HandFrame:
    """A canonical frame whose four fingertips are the robot's tips at ``q`` (the rest: a human pose)."""
    keypoints = human.keypoints(RELAXED).copy()
    tips = retargeter.hand.keypoint_positions(q)[retargeter.objective.tip_rows]
    for human_name, tip in zip(retargeter.human_tip_keypoints, tips, strict=True):
        keypoints[keypoint_index(human_name)] = tip
    return HandFrame(t, keypoints_palm_m=keypoints)  # wrist and MCPs untouched: still canonical


def tip_errors(retargeter: IKRetargeter, q: np.ndarray, tips: np.ndarray) -> np.ndarray:
    return np.linalg.norm(retargeter.hand.keypoint_positions(q)[retargeter.objective.tip_rows] - tips, axis=1)


def tip_error_sq(retargeter: IKRetargeter, q: np.ndarray, tips: np.ndarray) -> float:
    return float(np.sum(tip_errors(retargeter, q, tips) ** 2))


@pytest.mark.parametrize("fingers", [("index", "middle", "ring", "thumb"), ("thumb",)])
def test_gradient_and_hessian_match_finite_differences(
    allegro: RobotHand, rng: np.random.Generator, fingers: tuple[str, ...]
) -> None:
    objective = IKObjective(allegro, fingers, regularization=1e-3)
    m = len(objective.variables)
    for _ in range(4):
        base = rng.uniform(allegro.lower_rad, allegro.upper_rad)
        # far targets: large residuals, so the second-order part of the Hessian matters
        objective.set_problem(rng.normal(scale=0.1, size=(len(fingers), 3)), rng.normal(size=m), base)
        x = base[objective.variables]
        value, gradient, hessian = objective.value_gradient_hessian(x)
        assert objective.value(x) == pytest.approx(value, rel=1e-13)
        numeric_g, numeric_h = np.zeros(m), np.zeros((m, m))
        for j in range(m):
            step = np.zeros(m)
            step[j] = 1e-6
            numeric_g[j] = (objective.value(x + step) - objective.value(x - step)) / 2e-6
            numeric_h[:, j] = (
                objective.value_gradient_hessian(x + step)[1] - objective.value_gradient_hessian(x - step)[1]
            ) / 2e-6
        assert np.abs(gradient - numeric_g).max() < 1e-7
        assert np.abs(hessian - numeric_h).max() < 1e-7
        np.testing.assert_allclose(hessian, hessian.T, atol=1e-15)


def test_recovers_robot_tips_from_a_nearby_start(allegro: RobotHand, human: HumanHand, rng: np.random.Generator) -> None:
    retargeter = IKRetargeter(allegro, IKConfig(time_budget_ms=None, human_origin_m=ORIGIN))
    for _ in range(10):
        q_true = middle_range(allegro, rng)
        frame = robot_tip_frame(retargeter, human, q_true)
        tips = retargeter.human_tips(frame)
        report = retargeter.solve(tips, allegro.clip(q_true + rng.normal(scale=0.05, size=16)))
        assert report.status is Status.CONVERGED
        assert tip_errors(retargeter, report.x, tips).max() < 1e-3
        assert report.value == pytest.approx(np.sum(tip_errors(retargeter, report.x, tips) ** 2), rel=1e-6, abs=1e-15)


def test_a_held_pose_converges_to_the_exact_tips(allegro: RobotHand, human: HumanHand, rng: np.random.Generator) -> None:
    """The regulariser pulls toward the previous output, so repeating a frame removes its bias."""
    retargeter = IKRetargeter(allegro, IKConfig(time_budget_ms=None, human_origin_m=ORIGIN))
    q_true = middle_range(allegro, rng)
    frame = robot_tip_frame(retargeter, human, q_true)
    retargeter.retarget(robot_tip_frame(retargeter, human, allegro.clip(q_true + rng.normal(scale=0.2, size=16))))
    costs = [retargeter.retarget(frame).cost for _ in range(6)]
    assert costs[-1] < 1e-5 * costs[0] + 1e-14
    assert tip_errors(retargeter, retargeter.previous_q, retargeter.human_tips(frame)).max() < 1e-4


def test_unreachable_targets_give_the_closest_tip(allegro: RobotHand, human: HumanHand, rng: np.random.Generator) -> None:
    # the open human hand in the palm frame as is: every fingertip lies beyond the robot's reach
    retargeter = IKRetargeter(allegro, IKConfig(time_budget_ms=None, human_origin_m=ORIGIN))
    frame = HandFrame(0.0, OPEN)
    tips = retargeter.human_tips(frame)
    start = retargeter.retarget(HandFrame(0.0, FIST)).q
    for _ in range(5):  # a held pose: the proximal regulariser's lag dies out
        result = retargeter.retarget(frame)
    allegro.check_configuration(result.q)
    reached = tip_errors(retargeter, result.q, tips)
    assert (reached < tip_errors(retargeter, start, tips) - 1e-3).all()
    assert result.cost == pytest.approx(np.sum(reached**2), rel=1e-9)
    assert reached.min() > 0.02  # really unreachable
    # no sampled configuration of any finger comes closer
    samples = rng.uniform(allegro.lower_rad, allegro.upper_rad, size=(4000, 16))
    sampled = np.array([tip_errors(retargeter, q, tips) for q in samples]).min(axis=0)
    assert (reached <= sampled + 1e-5).all(), (reached, sampled)


def test_separate_solves_agree_with_the_joint_solve(allegro: RobotHand, human: HumanHand) -> None:
    joint = IKRetargeter(allegro, IKConfig(time_budget_ms=None, human_origin_m=ORIGIN))
    separate = IKRetargeter(allegro, IKConfig(time_budget_ms=None, separate_solves=True, human_origin_m=ORIGIN))
    for k in range(8):
        angles = RELAXED + np.deg2rad(6.0 * k) * np.r_[0, 1, 1, 1, np.tile([0, 1, 1, 1], 4)]
        a, b = joint.retarget(HandFrame(0.01 * k, angles)), separate.retarget(HandFrame(0.01 * k, angles))
        assert a.status is Status.CONVERGED and b.status is Status.CONVERGED
        # same minimisers: equal tips; joints equal up to the stopping tolerance along the weakly
        # regularised self-motion of each finger (decrease_tol 1e-12 m^2 at curvature 2e-4 m^2/rad^2)
        tips = joint.human_tips(HandFrame(0.01 * k, angles))
        np.testing.assert_allclose(tip_errors(joint, a.q, tips), tip_errors(joint, b.q, tips), atol=1e-6)
        np.testing.assert_allclose(a.q, b.q, atol=2e-4)
        assert a.cost == pytest.approx(b.cost, rel=1e-5, abs=1e-12)


def test_angle_only_frames_match_keypoint_frames(allegro: RobotHand) -> None:
    config = IKConfig(human_hand=HumanHandSize(length_m=0.17, breadth_m=0.08), human_origin_m=ORIGIN, time_budget_ms=None)
    by_angles = IKRetargeter(allegro, config).retarget(HandFrame(0.0, BENT))
    by_keypoints = IKRetargeter(allegro, config).retarget(HandFrame(0.0, keypoints_palm_m=HumanHand(0.17, 0.08).keypoints(BENT)))
    assert by_angles.status is Status.CONVERGED
    np.testing.assert_allclose(by_angles.q, by_keypoints.q, atol=1e-12)
    # the settings' hand size is the one used: the default-size hand gives other tips
    default = IKRetargeter(allegro, msgspec.structs.replace(config, human_hand=HumanHandSize())).retarget(HandFrame(0.0, BENT))
    assert np.abs(default.q - by_angles.q).max() > 1e-3
    # keypoints win when a frame has both
    keypoints = HumanHand().keypoints(BENT)
    frame = HandFrame(0.0, BENT, keypoints)
    np.testing.assert_allclose(IKRetargeter(allegro, config).human_tips(frame), keypoints[[8, 12, 16, 4]])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    fractions=st.lists(st.floats(-0.2, 1.2), min_size=20, max_size=20),
    origin_z=st.sampled_from([0.0, -0.095]),
    separate=st.booleans(),
)
def test_outputs_are_finite_within_limits_and_costed_at_the_output(
    allegro: RobotHand, fractions: list[float], origin_z: float, separate: bool
) -> None:
    low, high = HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1]
    angles = low + np.array(fractions) * (high - low)  # up to 20 % outside the human range
    config = IKConfig(human_origin_m=(0.0, 0.0, origin_z), time_budget_ms=None, separate_solves=separate)
    retargeter = IKRetargeter(allegro, config)
    for k in range(3):
        frame = HandFrame(float(k), angles * (1 - 0.2 * k))
        result = retargeter.retarget(frame)
        assert np.isfinite(result.q).all()
        assert (result.q >= allegro.lower_rad).all() and (result.q <= allegro.upper_rad).all()
        # no budget and finite inputs: the solver stops by its own rules, never held, never out of time
        assert result.status in (Status.CONVERGED, Status.MAX_EVALS), result
        # the cost is the summed squared tip error of the output, without the regulariser
        assert result.cost == pytest.approx(tip_error_sq(retargeter, result.q, retargeter.human_tips(frame)), rel=1e-9, abs=1e-15)
        np.testing.assert_array_equal(retargeter.previous_q, result.q)


def test_warm_start_needs_fewer_evaluations(allegro: RobotHand, human: HumanHand) -> None:
    retargeter = IKRetargeter(allegro, IKConfig(human_origin_m=(0.0, 0.0, -0.095), time_budget_ms=None))
    rest = allegro.clip(np.zeros(16))
    base = np.deg2rad(np.r_[10, 5, 20, 10, np.tile([0, 30, 30, 20], 4)])
    warm_evals, cold_evals = [], []
    for k in range(10):
        angles = base + np.deg2rad(0.5 * k)
        warm = retargeter.retarget(HandFrame(0.01 * k, angles))
        cold = retargeter.solve(retargeter.human_tips(HandFrame(0.01 * k, angles)), rest)
        if k:
            warm_evals.append(warm.n_evals)
            cold_evals.append(cold.n_evals)
    assert np.mean(warm_evals) < 0.6 * np.mean(cold_evals)


def test_the_first_frame_equals_a_solve_from_the_rest_configuration(allegro: RobotHand) -> None:
    retargeter = IKRetargeter(allegro, IKConfig(time_budget_ms=None))
    frame = HandFrame(0.0, BENT)
    reference = retargeter.solve(retargeter.human_tips(frame), allegro.clip(np.zeros(16)))
    result = retargeter.retarget(frame)
    np.testing.assert_array_equal(result.q, reference.x)
    assert (result.cost, result.n_evals, result.status) == (reference.value, reference.n_evals, reference.status)
    assert result.residual_ms == 0.0


@pytest.mark.parametrize("separate", [False, True])
def test_a_non_finite_objective_holds_the_previous_output(
    allegro: RobotHand, separate: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    retargeter = IKRetargeter(allegro, IKConfig(separate_solves=separate, human_origin_m=ORIGIN, time_budget_ms=None))
    first = retargeter.retarget(HandFrame(0.0, RELAXED))

    def broken(x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        return float("nan"), np.full(x.shape, np.nan), np.full((x.size, x.size), np.nan)

    monkeypatch.setattr(retargeter.objective, "value_gradient_hessian", broken)
    monkeypatch.setattr(retargeter._finger_objectives[0], "value_gradient_hessian", broken)
    frame = HandFrame(0.01, np.zeros(20))
    held = retargeter.retarget(frame)
    assert held.status is Status.HELD and "not finite" in held.message
    if separate:  # only the broken finger holds; the others follow the new frame
        finger = retargeter.hand.fingers[retargeter.fingers[0]]
        np.testing.assert_array_equal(held.q[finger], first.q[finger])
        assert retargeter.fingers[0] in held.message
        assert not np.allclose(held.q, first.q)
    else:
        np.testing.assert_array_equal(held.q, first.q)
    # the cost is still the tip error of what is output
    assert held.cost == pytest.approx(tip_error_sq(retargeter, held.q, retargeter.human_tips(frame)), rel=1e-9)


@pytest.mark.parametrize("separate", [False, True])
def test_a_spent_budget_stops_the_solver_at_its_start(allegro: RobotHand, separate: bool) -> None:
    retargeter = IKRetargeter(allegro, IKConfig(separate_solves=separate))  # 100 ms counted from a second ago
    tips = retargeter.human_tips(HandFrame(0.0, BENT))
    q_init = (allegro.lower_rad + allegro.upper_rad) / 2
    report = retargeter.solve(tips, q_init, start_s=time.perf_counter() - 1.0)
    assert report.status is Status.TIMEOUT and "time budget used up" in report.message
    assert report.n_evals == (len(retargeter.fingers) if separate else 1)
    np.testing.assert_array_equal(report.x, q_init)
    assert report.value == pytest.approx(tip_error_sq(retargeter, q_init, tips), rel=1e-12)
    allegro.check_configuration(report.x)


def test_non_finite_target_tips_hold_the_start(allegro: RobotHand) -> None:
    retargeter = IKRetargeter(allegro, IKConfig(time_budget_ms=None))
    q_init = (allegro.lower_rad + allegro.upper_rad) / 2
    report = retargeter.solve(np.full((4, 3), np.nan), q_init)
    assert report.status is Status.HELD and report.message == "target tips are not finite" and report.n_evals == 0
    np.testing.assert_array_equal(report.x, q_init)


def test_reset_restarts_from_the_initial_configuration(allegro: RobotHand) -> None:
    retargeter = IKRetargeter(allegro, IKConfig(time_budget_ms=None))
    frame = HandFrame(0.0, BENT)
    first = retargeter.retarget(frame)
    retargeter.retarget(HandFrame(0.01, np.zeros(20)))
    retargeter.reset()
    np.testing.assert_array_equal(retargeter.previous_q, allegro.clip(np.zeros(16)))
    np.testing.assert_allclose(retargeter.retarget(frame).q, first.q)


def test_regularize_toward_zero_biases_toward_the_open_hand(allegro: RobotHand) -> None:
    frame = HandFrame(0.0, BENT)
    toward_zero = IKRetargeter(allegro, IKConfig(regularize_toward="zero", regularization=1e-3, time_budget_ms=None))
    toward_previous = IKRetargeter(allegro, IKConfig(regularization=1e-3, time_budget_ms=None))
    for _ in range(5):
        a, b = toward_zero.retarget(frame), toward_previous.retarget(frame)
    assert np.linalg.norm(a.q) < np.linalg.norm(b.q) and a.cost > b.cost


def test_solve_from_is_stateless_and_restart_at_sets_the_warm_start(allegro: RobotHand) -> None:
    retargeter = IKRetargeter(allegro, IKConfig(time_budget_ms=None))
    assert isinstance(retargeter, WarmStartedRetargeter)
    first = retargeter.retarget(HandFrame(0.0, RELAXED))
    frame = HandFrame(0.01, BENT)
    tips = retargeter.human_tips(frame)
    q_init = (allegro.lower_rad + allegro.upper_rad) / 2
    result = retargeter.solve_from(frame, q_init + 10.0)  # clipped into the limits first
    reference = retargeter.solve(tips, allegro.clip(q_init + 10.0))
    np.testing.assert_array_equal(result.q, reference.x)
    assert (result.cost, result.status, result.n_evals) == (reference.value, reference.status, reference.n_evals)
    assert result.cost == pytest.approx(tip_error_sq(retargeter, result.q, tips), rel=1e-9)
    np.testing.assert_array_equal(retargeter.previous_q, first.q)  # untouched
    np.testing.assert_array_equal(retargeter.retarget(frame).q, retargeter.solve(tips, first.q).x)
    retargeter.restart_at(q_init + 10.0)
    np.testing.assert_array_equal(retargeter.previous_q, allegro.clip(q_init + 10.0))
    np.testing.assert_array_equal(retargeter.retarget(frame).q, reference.x)


def test_presets(tmp_path: Path, allegro: RobotHand) -> None:
    config = load_config("ik")
    assert config == IKConfig()
    assert convert_config(config_to_dict(config)) == config
    assert (config.regularization, config.regularize_toward, config.human_origin_m) == (1e-4, "previous", None)
    assert (config.time_budget_ms, config.separate_solves, config.newton) == (100.0, False, IKNewtonOptions())
    assert (config.newton.decrease_tol, config.newton.gradient_tol, config.newton.max_evals) == (1e-12, 1e-10, 30)
    built = build_retargeter("ik", allegro)
    assert isinstance(built, IKRetargeter) and built.config == config
    path = tmp_path / "mine.yaml"
    path.write_text(
        "method: ik\nregularization: 1.0e-5\nnewton: {max_evals: 10}\ntime_budget_ms: null\nhuman_origin_m: [0, 0, -0.095]\n"
    )
    mine = load_config(path, expect=IKConfig)
    assert (mine.regularization, mine.newton, mine.time_budget_ms, mine.human_origin_m) == (
        1e-5,
        IKNewtonOptions(max_evals=10),
        None,
        (0.0, 0.0, -0.095),
    )
    for text, message in [
        ("method: ik\nregularization: -1\n", "Expected `float` >= 0.0 - at regularization"),
        ("method: ik\nregularize_toward: rest\n", "Invalid enum value 'rest' - at regularize_toward"),
        ("method: ik\nregularisation: 1.0e-4\n", "unknown field `regularisation`"),
        ("method: ik\nnewton: {max_iters: 3}\n", "unknown field `max_iters` - at newton"),
        ("method: ik\nhuman_origin_m: [0, 0]\n", "Expected `array` of length 3, got 2 - at human_origin_m"),
        ("method: hkvm\n", "for method 'hkvm', not 'ik'"),
    ]:
        path.write_text(text)
        with pytest.raises(ConfigError, match=message):
            load_config(path, expect=IKConfig)
    with pytest.raises(UnknownNameError, match="unknown preset 'ik_fast'"):
        load_config("ik_fast")
    with pytest.raises(ConfigError, match="ik settings: Expected `float` >= 0.0 - at regularization"):
        IKRetargeter(allegro, IKConfig(regularization=-1.0))


def test_ik_runs_on_any_hand(pincer: RobotHand) -> None:  # noqa: F811
    retargeter = IKRetargeter(pincer, IKConfig(time_budget_ms=None, human_origin_m=ORIGIN))
    assert retargeter.fingers == ("thumb", "index") and retargeter.human_tip_keypoints == ("thumb_tip", "index_tip")
    q_true = np.array([0.3, 0.8, 0.5, 0.9])
    tips = pincer.keypoint_positions(q_true)[retargeter.objective.tip_rows]
    q = np.array([0.2, 0.7, 0.4, 0.8])
    for _ in range(3):
        q = retargeter.solve(tips, q).x
    assert tip_errors(retargeter, q, tips).max() < 1e-4


def test_palms_are_aligned_wrist_to_wrist_by_default(allegro: RobotHand) -> None:
    angles = np.deg2rad(np.r_[10, 5, 20, 10, [0, 30, 30, 20] * 4])
    keypoints = HumanHand().keypoints(angles)
    frame = HandFrame(0.0, angles, keypoints)
    retargeter = IKRetargeter(allegro)
    wrist = allegro.keypoint_positions(allegro.clip(np.zeros(16)))[allegro.keypoint_index("wrist")]
    np.testing.assert_allclose(wrist, [0.0, 0.0, -0.095])
    np.testing.assert_allclose(retargeter.human_tips(frame), keypoints[[8, 12, 16, 4]] + wrist)
