"""DexPilot: its heuristics as targets and weights of the shared objective, derivatives, projection hysteresis,
pinch and separation, limits, the filter, HKVM consistency, presets."""

from __future__ import annotations

from pathlib import Path

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from respilot.config import DexPilotConfig, config_to_dict, convert_config, load_config
from respilot.errors import ConfigError
from respilot.factory import build_retargeter
from respilot.frames import HandFrame
from respilot.glove import HUMAN_RANGE_RAD
from respilot.hands.human import HumanHand
from respilot.hands.human_poses import RELAXED, pinch_pose
from respilot.hands.robot import RobotHand
from respilot.retarget import DEXPILOT_VECTORS, HKVMConfig, HKVMRetargeter, Status
from respilot.retarget.dexpilot import DexPilotRetargeter
from respilot.retarget.dexpilot_heuristics import DexPilotTargets, VectorRoles
from respilot.retarget.vector_matching import WeightedVectorObjective
from tests.numerics import finite_differences

TIP = {"thumb": 4, "index": 8, "middle": 12, "ring": 16}
NO_BUDGET = DexPilotConfig(time_budget_ms=None)  # no test may depend on how fast this machine is


def tip_distance_m(hand: RobotHand, q: np.ndarray, a: str, b: str) -> float:
    positions = hand.keypoint_positions(q)
    return float(np.linalg.norm(positions[hand.keypoint_index(f"{a}_tip")] - positions[hand.keypoint_index(f"{b}_tip")]))


def dexpilot_cost(hand: RobotHand, q: np.ndarray, targets: np.ndarray, weights: np.ndarray, gamma: float) -> float:
    """C(q) = 1/2 sum_i s_i ||r_i(q) - t_i||^2 + gamma ||q||^2, written out."""
    positions = hand.keypoint_positions(q)
    total = 0.0
    for (a, b), target, weight in zip(DEXPILOT_VECTORS, targets, weights, strict=True):
        r = positions[hand.keypoint_index(b)] - positions[hand.keypoint_index(a)]
        total += 0.5 * weight * float(np.sum((r - target) ** 2))
    return total + gamma * float(q @ q)


# ---------------------------------------------------------------------------------------- heuristics
def test_roles_weights_and_targets(allegro: RobotHand) -> None:
    heuristics = DexPilotTargets(allegro, DEXPILOT_VECTORS, DexPilotConfig())
    roles = heuristics.roles
    assert roles.s1.tolist() == [0, 1, 2] and roles.s2.tolist() == [3, 4, 5] and roles.other.tolist() == [6, 7, 8, 9]
    assert roles.s2_pairs.tolist() == [[1, 0], [2, 0], [2, 1]]  # middle->index uses middle's and index's S1
    np.testing.assert_array_equal(heuristics.base_weights, [1, 1, 1, 1, 1, 1, 10, 10, 10, 10])
    human = np.random.default_rng(0).normal(scale=0.05, size=(10, 3))
    state = np.array([True, True, False])
    np.testing.assert_array_equal(heuristics.projection_mask(state, human), [1, 1, 0, 1, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(heuristics.s2_projected(state, human), [True, False, False])
    heuristics.update(human, state)
    np.testing.assert_array_equal(heuristics.weights, [200, 200, 1, 400, 1, 1, 10, 10, 10, 10])
    lengths = np.linalg.norm(heuristics.targets, axis=1)
    np.testing.assert_allclose(lengths[[0, 1, 3]], [1e-4, 1e-4, 0.03])
    unit = human / np.linalg.norm(human, axis=1, keepdims=True)
    np.testing.assert_allclose(heuristics.targets[[0, 1, 3]], lengths[[0, 1, 3], None] * unit[[0, 1, 3]])
    np.testing.assert_allclose(heuristics.targets[[2, 4, 5, 6, 7, 8, 9]], 1.6 * human[[2, 4, 5, 6, 7, 8, 9]])
    heuristics.update(human, None)
    np.testing.assert_array_equal(heuristics.weights, heuristics.base_weights)
    np.testing.assert_allclose(heuristics.targets, 1.6 * human)


def test_s2_needs_collision_avoidance_and_the_human_distance_condition(allegro: RobotHand) -> None:
    human = np.random.default_rng(1).normal(scale=0.05, size=(10, 3))
    both = np.array([True, True, False])
    off = DexPilotTargets(allegro, DEXPILOT_VECTORS, DexPilotConfig(collision_avoidance=False))
    np.testing.assert_array_equal(off.projection_mask(both, human), [1, 1, 0, 0, 0, 0, 0, 0, 0, 0])
    human[3] *= 0.02 / np.linalg.norm(human[3])  # middle -> index 2 cm apart on the operator
    near = DexPilotTargets(allegro, DEXPILOT_VECTORS, DexPilotConfig(s2_max_human_m=0.03))
    far = DexPilotTargets(allegro, DEXPILOT_VECTORS, DexPilotConfig(s2_max_human_m=0.01))
    assert near.s2_projected(both, human).tolist() == [True, False, False]
    assert far.s2_projected(both, human).tolist() == [False, False, False]
    # Roles come from the keypoint names, whatever the vector order.
    roles = VectorRoles(allegro, (("wrist", "index_tip"), ("thumb_tip", "ring_tip"), ("ring_tip", "index_tip")))
    assert (roles.s1.tolist(), roles.s2.tolist(), roles.other.tolist()) == ([1], [2], [0])
    assert roles.s2_pairs.tolist() == [[0, -1]]  # the index has no finger->thumb vector here: never projected


@pytest.mark.parametrize("state", [[True, True, True], [True, False, False], [False, False, False]])
def test_gradient_and_hessian_match_finite_differences(allegro: RobotHand, rng: np.random.Generator, state: list[bool]) -> None:
    retargeter = DexPilotRetargeter(allegro, NO_BUDGET)
    retargeter.set_projected(np.array(state))
    for _ in range(2):
        human = rng.normal(scale=0.05, size=(10, 3))
        q = rng.uniform(allegro.lower_rad, allegro.upper_rad)
        report = retargeter.solve(human, q)  # sets the objective to this frame's targets and weights
        objective = retargeter.objective
        np.testing.assert_array_equal(objective.weights, retargeter.heuristics.weights)
        assert report.value == pytest.approx(dexpilot_cost(allegro, report.x, objective.targets_m, objective.weights, 0.0025))
        value, gradient, hessian = objective.value_gradient_hessian(q)
        assert value == pytest.approx(dexpilot_cost(allegro, q, objective.targets_m, objective.weights, 0.0025), rel=1e-12)
        gradient_2 = np.zeros(16)
        assert objective.value_and_gradient(q, gradient_2) == pytest.approx(value, rel=1e-14)
        numeric_g, numeric_h = finite_differences(objective, q)
        assert np.abs(gradient - numeric_g).max() < 1e-6
        np.testing.assert_allclose(gradient_2, gradient, atol=1e-13)
        assert np.abs(hessian - numeric_h).max() < 1e-6
        np.testing.assert_allclose(hessian, hessian.T, atol=1e-13)


@pytest.mark.parametrize("gamma", [0.0, 0.0025])
def test_without_projection_and_wrist_weights_the_cost_is_half_of_hkvm(
    allegro: RobotHand, rng: np.random.Generator, gamma: float
) -> None:
    # DexPilot's vector term carries 1/2 and HKVM's does not, so the regulariser matches at half the gamma.
    dexpilot = DexPilotRetargeter(
        allegro, DexPilotConfig(projection=False, wrist_weight=1.0, gamma=gamma / 2, time_budget_ms=None)
    )
    hkvm = HKVMRetargeter(allegro, HKVMConfig(gamma=gamma, time_budget_ms=None, continuity=None, recovery=None))
    for _ in range(3):
        human = rng.normal(scale=0.05, size=(10, 3))
        human[0] *= 0.01 / np.linalg.norm(human[0])  # a pinch distance: ignored with projection off
        dexpilot.update_projection(human)
        assert not dexpilot.projected.any()
        q_init = rng.uniform(allegro.lower_rad, allegro.upper_rad)
        dexpilot.solve(human, q_init)
        hkvm.solve(human, q_init)
        q = rng.uniform(allegro.lower_rad, allegro.upper_rad)
        value, gradient, hessian = dexpilot.objective.value_gradient_hessian(q)
        hkvm_value, hkvm_gradient, hkvm_hessian = hkvm.objective.value_gradient_hessian(q)
        assert value == pytest.approx(hkvm_value / 2, rel=1e-12)
        np.testing.assert_allclose(gradient, hkvm_gradient / 2, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(hessian, hkvm_hessian / 2, rtol=1e-10, atol=1e-13)


# ----------------------------------------------------------------------------------- projection state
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


def test_solve_uses_the_current_projection_state_and_leaves_it(allegro: RobotHand, human: HumanHand) -> None:
    retargeter = DexPilotRetargeter(allegro, NO_BUDGET)
    vectors = retargeter.vectors.human(human.keypoints(pinch_pose("index")))  # the operator pinches the index
    q_init = retargeter.previous_q
    plain = retargeter.solve(vectors, q_init)
    assert not retargeter.projected.any()  # solve does not advance the hysteresis
    np.testing.assert_array_equal(retargeter.objective.weights, [1, 1, 1, 1, 1, 1, 10, 10, 10, 10])
    retargeter.set_projected(np.array([True, False, False]))
    pinched = retargeter.solve(vectors, q_init)
    assert retargeter.projected.tolist() == [True, False, False]
    np.testing.assert_array_equal(retargeter.objective.weights, [200, 1, 1, 1, 1, 1, 10, 10, 10, 10])
    assert tip_distance_m(allegro, pinched.x, "index", "thumb") < 0.5 * tip_distance_m(allegro, plain.x, "index", "thumb")
    # retarget() advances the state first: the same as setting it and solving.
    fresh = DexPilotRetargeter(
        allegro,
        msgspec.structs.replace(
            NO_BUDGET, cold_start=msgspec.structs.replace(NO_BUDGET.cold_start, seeds=("rest",), solvers=("newton",))
        ),
    )
    result = fresh.retarget(HandFrame(0.0, pinch_pose("index")))
    assert fresh.projected.tolist() == [True, False, False]
    np.testing.assert_allclose(result.q, pinched.x, atol=1e-12)


def test_a_pinch_brings_the_robot_tips_together(allegro: RobotHand, human: HumanHand) -> None:
    angles = pinch_pose("index")
    keypoints = human.keypoints(angles)
    assert np.linalg.norm(keypoints[TIP["thumb"]] - keypoints[TIP["index"]]) < 0.02
    frame = HandFrame(0.0, angles, keypoints)
    dexpilot = DexPilotRetargeter(allegro, NO_BUDGET)
    result = dexpilot.retarget(frame)
    assert result.status is Status.CONVERGED and dexpilot.projected.tolist() == [True, False, False]
    pinched = tip_distance_m(allegro, result.q, "index", "thumb")
    unpinched = tip_distance_m(
        allegro, HKVMRetargeter(allegro, HKVMConfig(time_budget_ms=None)).retarget(frame).q, "index", "thumb"
    )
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
    for name, config in (("s2", NO_BUDGET), ("no_s2", msgspec.structs.replace(NO_BUDGET, collision_avoidance=False))):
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
    retargeter = DexPilotRetargeter(allegro, DexPilotConfig(solver=solver, filter_alpha=alpha, time_budget_ms=None))
    output = None
    for k in range(3):
        result = retargeter.retarget(HandFrame(float(k), angles * (1 - 0.1 * k)))
        assert np.isfinite(result.q).all()
        assert (result.q >= allegro.lower_rad).all() and (result.q <= allegro.upper_rad).all()
        # no budget and finite inputs: the solver stops by its own rules, never held, never out of time
        assert result.status in (Status.CONVERGED, Status.MAX_EVALS, Status.ROUNDOFF), result
        solution = retargeter.previous_q  # the warm start of the next frame is this frame's solution
        if alpha is None or output is None:  # unfiltered, or the first output: the solution itself, costed there
            np.testing.assert_array_equal(result.q, solution)
            assert result.cost == pytest.approx(retargeter.objective.value(result.q), rel=1e-12)
        else:  # y += alpha (q - y); its cost: see test_a_filtered_output_is_costed_at_the_output
            np.testing.assert_allclose(result.q, allegro.clip(output + alpha * (solution - output)), atol=1e-15)
        output = result.q


def test_low_pass_filter(allegro: RobotHand) -> None:
    plain = DexPilotRetargeter(allegro, NO_BUDGET)
    filtered = DexPilotRetargeter(allegro, msgspec.structs.replace(NO_BUDGET, filter_alpha=0.25))
    frames = [HandFrame(0.0, RELAXED), HandFrame(0.01, pinch_pose("middle"))]
    first = plain.retarget(frames[0]).q
    np.testing.assert_allclose(filtered.retarget(frames[0]).q, first)  # the filter starts at the first output
    second = filtered.retarget(frames[1])
    solution = filtered.previous_q  # the warm start is the unfiltered solution
    assert np.abs(solution - first).max() > 0.05
    np.testing.assert_allclose(second.q, first + 0.25 * (solution - first), atol=1e-12)
    filtered.reset()  # the filter restarts too
    np.testing.assert_allclose(filtered.retarget(frames[0]).q, first)


def test_a_filtered_output_is_costed_at_the_output(allegro: RobotHand) -> None:
    filtered = DexPilotRetargeter(allegro, DexPilotConfig(filter_alpha=0.25, time_budget_ms=None))
    filtered.retarget(HandFrame(0.0, RELAXED))
    second = filtered.retarget(HandFrame(0.01, pinch_pose("middle")))
    assert second.cost == pytest.approx(filtered.objective.value(second.q), rel=1e-12)


def test_angles_only_and_keypoints_give_the_same_answer(allegro: RobotHand, human: HumanHand) -> None:
    angles = pinch_pose("ring")
    by_angles = DexPilotRetargeter(allegro, NO_BUDGET).retarget(HandFrame(0.0, angles))
    by_keypoints = DexPilotRetargeter(allegro, NO_BUDGET).retarget(HandFrame(0.0, keypoints_palm_m=human.keypoints(angles)))
    np.testing.assert_allclose(by_angles.q, by_keypoints.q, atol=1e-12)


def test_reset_clears_warm_start_and_hysteresis(allegro: RobotHand) -> None:
    retargeter = DexPilotRetargeter(allegro, NO_BUDGET)
    frame = HandFrame(0.0, RELAXED)
    first = retargeter.retarget(frame)
    retargeter.retarget(HandFrame(0.01, pinch_pose("index")))
    assert retargeter.projected.any()
    retargeter.reset()
    assert not retargeter.projected.any()
    np.testing.assert_array_equal(retargeter.previous_q, allegro.clip(np.zeros(16)))
    np.testing.assert_allclose(retargeter.retarget(frame).q, first.q)


def test_a_non_finite_objective_holds_the_previous_output(allegro: RobotHand, monkeypatch: pytest.MonkeyPatch) -> None:
    retargeter = DexPilotRetargeter(allegro, NO_BUDGET)
    first = retargeter.retarget(HandFrame(0.0, RELAXED))
    objective = retargeter.objective
    monkeypatch.setattr(
        objective,
        "set_targets",
        lambda targets, weights=None: WeightedVectorObjective.set_targets(objective, np.full_like(targets, np.nan), weights),
    )
    held = retargeter.retarget(HandFrame(0.01, RELAXED))
    assert held.status is Status.HELD and "not finite" in held.message
    np.testing.assert_array_equal(held.q, first.q)
    np.testing.assert_array_equal(retargeter.previous_q, first.q)


def test_a_pinch_with_coincident_human_tips_takes_the_robot_direction(allegro: RobotHand, human: HumanHand) -> None:
    retargeter = DexPilotRetargeter(allegro, NO_BUDGET)
    vectors = retargeter.vectors.human(human.keypoints(RELAXED))
    vectors[0] = 0.0  # index tip exactly on the thumb tip: the operator's vector has no direction
    q_init = retargeter.previous_q
    retargeter.set_projected(np.array([True, False, False]))
    report = retargeter.solve(vectors, q_init)
    assert report.status is Status.CONVERGED and np.isfinite(report.x).all()
    robot = retargeter.vectors.robot(allegro.keypoint_positions(q_init))[0]
    np.testing.assert_allclose(retargeter.objective.targets_m[0], 1e-4 * robot / np.linalg.norm(robot))
    # Without a fallback direction the target of such a vector is zero.
    heuristics = DexPilotTargets(allegro, DEXPILOT_VECTORS, DexPilotConfig())
    heuristics.update(vectors, np.array([True, False, False]))
    np.testing.assert_array_equal(heuristics.targets[0], np.zeros(3))
    assert heuristics.weights[0] == 200.0


def test_solve_from_is_stateless(allegro: RobotHand) -> None:
    retargeter = DexPilotRetargeter(allegro, NO_BUDGET)
    retargeter.retarget(HandFrame(0.0, RELAXED))
    previous, projected = retargeter.previous_q, retargeter.projected
    frame = HandFrame(0.01, pinch_pose("index"))
    q_init = (allegro.lower_rad + allegro.upper_rad) / 2
    result = retargeter.solve_from(frame, q_init)
    reference = retargeter.solve(retargeter.vectors.human(retargeter.human_keypoints(frame)), q_init)
    np.testing.assert_allclose(result.q, reference.x, atol=1e-12)
    assert result.cost == pytest.approx(reference.value, rel=1e-12)
    np.testing.assert_array_equal(retargeter.previous_q, previous)
    np.testing.assert_array_equal(retargeter.projected, projected)


# ------------------------------------------------------------------------------------------- settings
def test_presets(tmp_path: Path, allegro: RobotHand) -> None:
    config = load_config("dexpilot")
    assert config == DexPilotConfig()
    assert (config.beta, config.gamma, config.wrist_weight, config.filter_alpha) == (1.6, 0.0025, 10.0, None)
    assert (config.project_on_m, config.project_off_m, config.eta1_m, config.eta2_m) == (0.03, 0.05, 1e-4, 0.03)
    assert (config.s1_weight, config.s2_weight, config.vectors) == (200.0, 400.0, DEXPILOT_VECTORS)
    assert convert_config(config_to_dict(config)) == config
    built = build_retargeter("dexpilot", allegro)
    assert isinstance(built, DexPilotRetargeter) and built.config == config
    path = tmp_path / "mine.yaml"
    path.write_text("method: dexpilot\nfilter_alpha: 0.3\nsolver: slsqp\nprojection: false\n")
    mine = load_config(path, expect=DexPilotConfig)
    assert mine == DexPilotConfig(filter_alpha=0.3, solver="slsqp", projection=False)
    for text, message in [
        ("method: hkvm\n", "for method 'hkvm', not 'dexpilot'"),
        ("method: dexpilot\neta_1: 1\n", "unknown field `eta_1`"),
        ("method: dexpilot\nproject_on_m: 0.06\n", r"project_off_m \(0.05\) must be >= project_on_m \(0.06\)"),
        ("method: dexpilot\nfilter_alpha: 1.5\n", r"filter_alpha must be in \(0, 1\] or null, got 1.5"),
        ("method: dexpilot\nfilter_alpha: 0\n", r"Expected `float` > 0.0 - at filter_alpha"),
        ("method: dexpilot\nprojection: 1\n", "Expected `bool`, got `int` - at projection"),
        ("method: dexpilot\ns1_weight: -200\n", "at s1_weight"),
    ]:
        path.write_text(text)
        with pytest.raises(ConfigError, match=message):
            load_config(path, expect=DexPilotConfig)
    with pytest.raises(ConfigError, match=r"dexpilot settings: Expected `float` > 0.0 - at wrist_weight"):
        DexPilotRetargeter(allegro, DexPilotConfig(wrist_weight=0.0))
