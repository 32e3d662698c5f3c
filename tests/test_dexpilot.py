"""DexPilot: objective derivatives, projection hysteresis, pinch and separation, limits, HKVM consistency."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from respilot.bench.trajectory import RELAXED, pinch_pose
from respilot.errors import ConfigError
from respilot.frames import HandFrame
from respilot.glove import HUMAN_RANGE_RAD
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.retarget import DEXPILOT_VECTORS, HKVMRetargeter, Status
from respilot.retarget.dexpilot import DexPilotConfig, DexPilotObjective, DexPilotRetargeter, WeightedVectorObjective
from respilot.retarget.hkvm_objective import HKVMObjective
from respilot.retarget.vectors import KeypointVectors

TIP = {"thumb": 4, "index": 8, "middle": 12, "ring": 16}


def tip_distance_m(hand: RobotHand, q: np.ndarray, a: str, b: str) -> float:
    positions = hand.keypoint_positions(q)
    return float(np.linalg.norm(positions[hand.keypoint_index(f"{a}_tip")] - positions[hand.keypoint_index(f"{b}_tip")]))


def finite_differences(objective: WeightedVectorObjective, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = q.shape[0]
    numeric_g, numeric_h = np.zeros(n), np.zeros((n, n))
    for j in range(n):
        step = np.zeros(n)
        step[j] = 1e-6
        numeric_g[j] = (objective.value(q + step) - objective.value(q - step)) / 2e-6
        plus, minus = np.zeros(n), np.zeros(n)
        objective.value_and_gradient(q + step, plus)
        objective.value_and_gradient(q - step, minus)
        numeric_h[:, j] = (plus - minus) / 2e-6
    return numeric_g, numeric_h


def test_roles_weights_and_targets(allegro: RobotHand) -> None:
    objective = DexPilotObjective(allegro, KeypointVectors(allegro), DexPilotConfig())
    roles = objective.roles
    assert roles.s1.tolist() == [0, 1, 2] and roles.s2.tolist() == [3, 4, 5] and roles.other.tolist() == [6, 7, 8, 9]
    assert roles.s2_pairs.tolist() == [[1, 0], [2, 0], [2, 1]]  # middle->index uses middle's and index's S1
    human = np.random.default_rng(0).normal(scale=0.05, size=(10, 3))
    objective.set_human_vectors(human, np.array([True, True, False]))
    np.testing.assert_array_equal(objective.weights, [200, 200, 1, 400, 1, 1, 10, 10, 10, 10])
    lengths = np.linalg.norm(objective.targets_m, axis=1)
    np.testing.assert_allclose(lengths[[0, 1, 3]], [1e-4, 1e-4, 0.03])
    unit = human / np.linalg.norm(human, axis=1, keepdims=True)
    np.testing.assert_allclose(objective.targets_m[[0, 1, 3]], lengths[[0, 1, 3], None] * unit[[0, 1, 3]])
    np.testing.assert_allclose(objective.targets_m[[2, 4, 5, 6, 7, 8, 9]], 1.6 * human[[2, 4, 5, 6, 7, 8, 9]])
    objective.set_human_vectors(human, None)
    np.testing.assert_array_equal(objective.weights, [1, 1, 1, 1, 1, 1, 10, 10, 10, 10])
    np.testing.assert_allclose(objective.targets_m, 1.6 * human)


def test_gradient_and_hessian_match_finite_differences(allegro: RobotHand, rng: np.random.Generator) -> None:
    objective = DexPilotObjective(allegro, KeypointVectors(allegro), DexPilotConfig())
    for state in ([True, True, True], [True, False, False], [False, False, False]):
        objective.set_human_vectors(rng.normal(scale=0.05, size=(10, 3)), np.array(state))
        q = rng.uniform(allegro.lower_rad, allegro.upper_rad)
        value, gradient, hessian = objective.value_gradient_hessian(q)
        gradient_2 = np.zeros(16)
        assert objective.value_and_gradient(q, gradient_2) == pytest.approx(value, rel=1e-14)
        assert objective.value(q) == pytest.approx(value, rel=1e-14)
        numeric_g, numeric_h = finite_differences(objective, q)
        assert np.abs(gradient - numeric_g).max() < 1e-6
        np.testing.assert_allclose(gradient_2, gradient, atol=1e-13)
        assert np.abs(hessian - numeric_h).max() < 1e-6
        np.testing.assert_allclose(hessian, hessian.T, atol=1e-13)


def test_weighted_objective_with_weight_two_is_hkvm(allegro: RobotHand, rng: np.random.Generator) -> None:
    vectors = KeypointVectors(allegro)
    hkvm = HKVMObjective(allegro, vectors, beta=1.6, gamma=0.0025)
    weighted = WeightedVectorObjective(allegro, vectors, gamma=0.0025)
    human = rng.normal(scale=0.05, size=(10, 3))
    hkvm.set_human_vectors(human)
    weighted.set_targets(1.6 * human, np.full(10, 2.0))
    q = rng.uniform(allegro.lower_rad, allegro.upper_rad)
    value, gradient, hessian = hkvm.value_gradient_hessian(q)
    weighted_value, weighted_gradient, weighted_hessian = weighted.value_gradient_hessian(q)
    assert weighted_value == pytest.approx(value, rel=1e-12)
    np.testing.assert_allclose(weighted_gradient, gradient, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(weighted_hessian, hessian, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("gamma", [0.0, 0.0025])
def test_without_projection_and_wrist_weights_the_cost_is_half_of_hkvm(
    allegro: RobotHand, rng: np.random.Generator, gamma: float
) -> None:
    # DexPilot's vector term carries 1/2 and HKVM's does not, so the regulariser matches at half the gamma.
    config = DexPilotConfig(projection=False, wrist_weight=1.0, gamma=gamma / 2)
    dexpilot = DexPilotRetargeter(allegro, config)
    hkvm = HKVMObjective(allegro, dexpilot.vectors, beta=1.6, gamma=gamma)
    for _ in range(3):
        human = rng.normal(scale=0.05, size=(10, 3))
        human[0] *= 0.01 / np.linalg.norm(human[0])  # a pinch distance: ignored with projection off
        dexpilot.update_projection(human)
        assert not dexpilot.projected.any()
        dexpilot.objective.set_human_vectors(human, dexpilot.projected)
        hkvm.set_human_vectors(human)
        q = rng.uniform(allegro.lower_rad, allegro.upper_rad)
        value, gradient, hessian = dexpilot.objective.value_gradient_hessian(q)
        hkvm_value, hkvm_gradient, hkvm_hessian = hkvm.value_gradient_hessian(q)
        assert value == pytest.approx(hkvm_value / 2, rel=1e-12)
        np.testing.assert_allclose(gradient, hkvm_gradient / 2, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(hessian, hkvm_hessian / 2, rtol=1e-10, atol=1e-13)


def test_projection_hysteresis(allegro: RobotHand) -> None:
    retargeter = DexPilotRetargeter(allegro)
    human = np.tile([0.0, 0.0, 0.08], (10, 1))  # every other vector far from any threshold
    states = []
    for distance in (0.06, 0.025, 0.04, 0.055, 0.04):
        human[0] = [distance, 0.0, 0.0]  # index -> thumb
        states.append(retargeter.update_projection(human).tolist())
    assert states == [
        [False, False, False],
        [True, False, False],  # on below 0.03
        [True, False, False],  # stays on between 0.03 and 0.05
        [False, False, False],  # off above 0.05
        [False, False, False],  # stays off between the thresholds
    ]
    human[1] = [0.01, 0.0, 0.0]
    assert retargeter.update_projection(human).tolist() == [False, True, False]
    retargeter.reset()
    assert not retargeter.projected.any()
    disabled = DexPilotRetargeter(allegro, DexPilotConfig(projection=False))
    assert not disabled.update_projection(human).any()


def test_a_pinch_brings_the_robot_tips_together(allegro: RobotHand, human: HumanHand) -> None:
    angles = pinch_pose("index")
    keypoints = human.keypoints(angles)
    assert np.linalg.norm(keypoints[TIP["thumb"]] - keypoints[TIP["index"]]) < 0.02
    frame = HandFrame(0.0, angles, keypoints)
    dexpilot = DexPilotRetargeter(allegro)
    result = dexpilot.retarget(frame)
    assert result.status is Status.CONVERGED and dexpilot.projected.tolist() == [True, False, False]
    pinched = tip_distance_m(allegro, result.q, "index", "thumb")
    unpinched = tip_distance_m(allegro, HKVMRetargeter(allegro).retarget(frame).q, "index", "thumb")
    # Measured: 4.0 mm (DexPilot) vs 33.6 mm (HKVM); the tip keypoints are the 12 mm spheres' centres,
    # so eta1 = 0.1 mm between centres drives the spheres into each other (24 mm is touching).
    assert pinched < 0.010
    assert unpinched > 3 * pinched


def _two_finger_pinch(human: HumanHand, gap_m: float) -> np.ndarray:
    """Index tip on the thumb tip (the index pinch pose), middle tip moved to ``gap_m`` from the thumb tip."""
    keypoints = human.keypoints(pinch_pose("index")).copy()
    thumb, middle = keypoints[TIP["thumb"]], keypoints[TIP["middle"]]
    keypoints[TIP["middle"]] = thumb + gap_m * (middle - thumb) / np.linalg.norm(middle - thumb)
    return keypoints


def test_two_pinching_fingers_are_kept_apart(allegro: RobotHand, human: HumanHand) -> None:
    start, end = human.keypoints(RELAXED), _two_finger_pinch(human, 0.015)
    distances = {}
    for name, config in (("s2", DexPilotConfig()), ("no_s2", DexPilotConfig(collision_avoidance=False))):
        retargeter = DexPilotRetargeter(allegro, config)
        for k in range(8):  # approach from the relaxed hand
            result = retargeter.retarget(HandFrame(0.01 * k, keypoints_palm_m=start + (end - start) * k / 7))
        assert retargeter.projected.tolist() == [True, True, False]
        distances[name] = tip_distance_m(allegro, result.q, "index", "middle")
    # Measured: 24.0 mm with the S2 term (target eta2 = 30 mm, pulled in by both pinches) vs 1.5 mm without.
    assert distances["s2"] > 0.7 * DexPilotConfig().eta2_m
    assert distances["s2"] > 5 * distances["no_s2"]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    fractions=st.lists(st.floats(-0.2, 1.2), min_size=20, max_size=20),
    pinch=st.sampled_from([None, "index", "middle", "ring"]),
    blend=st.floats(0.0, 1.0),
    solver=st.sampled_from(["newton", "slsqp"]),
    alpha=st.sampled_from([None, 0.5]),
)
def test_outputs_are_finite_and_within_limits(
    allegro: RobotHand, fractions: list[float], pinch: str | None, blend: float, solver: str, alpha: float | None
) -> None:
    low, high = HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1]
    angles = low + np.array(fractions) * (high - low)  # up to 20 % outside the human range
    if pinch is not None:  # toward a pinch, so that the projection switches on in some examples
        angles = np.clip(blend * pinch_pose(pinch) + (1 - blend) * angles, low, high)
    retargeter = DexPilotRetargeter(allegro, DexPilotConfig(solver=solver, filter_alpha=alpha))
    for k in range(3):
        result = retargeter.retarget(HandFrame(float(k), angles * (1 - 0.1 * k)))
        assert np.isfinite(result.q).all()
        assert (result.q >= allegro.lower_rad).all() and (result.q <= allegro.upper_rad).all()
        assert np.isfinite(result.cost) and result.n_evals >= 1 and result.time_ms >= 0


def test_low_pass_filter(allegro: RobotHand) -> None:
    plain = DexPilotRetargeter(allegro)
    filtered = DexPilotRetargeter(allegro, DexPilotConfig(filter_alpha=0.25))
    frames = [HandFrame(0.0, RELAXED), HandFrame(0.01, pinch_pose("middle"))]
    first = plain.retarget(frames[0]).q
    np.testing.assert_allclose(filtered.retarget(frames[0]).q, first)  # the filter starts at the first output
    second = filtered.retarget(frames[1])
    solution = filtered.previous_q  # the warm start is the unfiltered solution
    np.testing.assert_allclose(second.q, first + 0.25 * (solution - first), atol=1e-12)
    assert second.cost == pytest.approx(filtered.objective.value(second.q))


def test_angles_only_and_keypoints_give_the_same_answer(allegro: RobotHand, human: HumanHand) -> None:
    angles = pinch_pose("ring")
    by_angles = DexPilotRetargeter(allegro).retarget(HandFrame(0.0, angles))
    by_keypoints = DexPilotRetargeter(allegro).retarget(HandFrame(0.0, keypoints_palm_m=human.keypoints(angles)))
    np.testing.assert_allclose(by_angles.q, by_keypoints.q, atol=1e-12)


def test_reset_clears_warm_start_and_hysteresis(allegro: RobotHand) -> None:
    retargeter = DexPilotRetargeter(allegro)
    frame = HandFrame(0.0, RELAXED)
    first = retargeter.retarget(frame)
    retargeter.retarget(HandFrame(0.01, pinch_pose("index")))
    assert retargeter.projected.any()
    retargeter.reset()
    assert not retargeter.projected.any()
    np.testing.assert_array_equal(retargeter.previous_q, allegro.clip(np.zeros(16)))
    np.testing.assert_allclose(retargeter.retarget(frame).q, first.q)


def test_a_non_finite_objective_holds_the_previous_output(allegro: RobotHand) -> None:
    retargeter = DexPilotRetargeter(allegro)
    first = retargeter.retarget(HandFrame(0.0, RELAXED))
    original = DexPilotObjective.set_human_vectors
    retargeter.objective.set_human_vectors = lambda vectors, *args, **kwargs: original(  # type: ignore[method-assign]
        retargeter.objective, np.full_like(vectors, np.nan), *args, **kwargs
    )
    held = retargeter.retarget(HandFrame(0.01, RELAXED))
    assert held.status is Status.HELD and "not finite" in held.message
    np.testing.assert_array_equal(held.q, first.q)


def test_presets(tmp_path: Path) -> None:
    config = DexPilotConfig.from_preset("dexpilot")
    assert config == DexPilotConfig()
    assert (config.beta, config.gamma, config.wrist_weight, config.filter_alpha) == (1.6, 0.0025, 10.0, None)
    assert (config.project_on_m, config.project_off_m, config.eta1_m, config.eta2_m) == (0.03, 0.05, 1e-4, 0.03)
    assert (config.s1_weight, config.s2_weight, config.vectors) == (200.0, 400.0, DEXPILOT_VECTORS)
    assert DexPilotConfig.from_dict(config.to_dict()) == config
    path = tmp_path / "mine.yaml"
    path.write_text("method: dexpilot\nfilter_alpha: 0.3\nsolver: slsqp\nprojection: false\n")
    mine = DexPilotConfig.from_yaml(path)
    assert (mine.filter_alpha, mine.solver, mine.projection) == (0.3, "slsqp", False)
    for text, message in [
        ("method: hkvm\n", "for method 'hkvm'"),
        ("method: dexpilot\neta_1: 1\n", r"unknown keys \['eta_1'\]"),
        ("method: dexpilot\nproject_on_m: 0.06\n", "project_off_m"),
        ("method: dexpilot\nfilter_alpha: 1.5\n", "filter_alpha"),
        ("method: dexpilot\nprojection: 1\n", "true or false"),
    ]:
        path.write_text(text)
        with pytest.raises(ConfigError, match=message):
            DexPilotConfig.from_yaml(path)


def test_a_pinch_with_coincident_human_tips_takes_the_robot_direction(allegro: RobotHand, human: HumanHand) -> None:
    retargeter = DexPilotRetargeter(allegro)
    vectors = retargeter.vectors.human(human.keypoints(RELAXED))
    vectors[0] = 0.0  # index tip exactly on the thumb tip: the operator's vector has no direction
    q_init = retargeter.previous_q
    report = retargeter.solve(vectors, q_init, projected=np.array([True, False, False]))
    assert report.status is Status.CONVERGED and np.isfinite(report.x).all()
    robot = retargeter.vectors.robot(allegro.keypoint_positions(q_init))[0]
    np.testing.assert_allclose(retargeter.objective.targets_m[0], 1e-4 * robot / np.linalg.norm(robot))
