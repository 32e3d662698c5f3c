"""HKVM: objective derivatives, recovery of known poses, warm start, limits, solvers, presets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from respilot.errors import ConfigError, UnknownNameError
from respilot.frames import HandFrame
from respilot.glove import HUMAN_RANGE_RAD
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.optim import SlsqpSolver
from respilot.retarget import DEXPILOT_VECTORS, HKVMConfig, HKVMRetargeter, Status, build_retargeter
from respilot.retarget.hkvm_objective import HKVMObjective
from respilot.retarget.vectors import KeypointVectors

from .test_robot_hand import pincer  # noqa: F401  (fixture)


def middle_range(hand: RobotHand, rng: np.random.Generator, share: float = 0.6) -> np.ndarray:
    centre, half = (hand.lower_rad + hand.upper_rad) / 2, (hand.upper_rad - hand.lower_rad) / 2
    return rng.uniform(centre - share * half, centre + share * half)


def test_gradient_and_hessian_match_finite_differences(allegro: RobotHand, rng: np.random.Generator) -> None:
    objective = HKVMObjective(allegro, KeypointVectors(allegro), beta=1.6, gamma=0.0025)
    for _ in range(5):
        objective.set_human_vectors(rng.normal(scale=0.05, size=(10, 3)))
        q = rng.uniform(allegro.lower_rad, allegro.upper_rad)
        value, gradient, hessian = objective.value_gradient_hessian(q)
        gradient_2 = np.zeros(16)
        assert objective.value_and_gradient(q, gradient_2) == pytest.approx(value, rel=1e-14)
        assert objective.value(q) == pytest.approx(value, rel=1e-14)
        numeric_g, numeric_h = np.zeros(16), np.zeros((16, 16))
        for j in range(16):
            step = np.zeros(16)
            step[j] = 1e-6
            numeric_g[j] = (objective.value(q + step) - objective.value(q - step)) / 2e-6
            plus, minus = np.zeros(16), np.zeros(16)
            objective.value_and_gradient(q + step, plus)
            objective.value_and_gradient(q - step, minus)
            numeric_h[:, j] = (plus - minus) / 2e-6
        assert np.abs(gradient - numeric_g).max() < 1e-6
        np.testing.assert_allclose(gradient_2, gradient, atol=1e-15)
        assert np.abs(hessian - numeric_h).max() < 1e-6
        np.testing.assert_allclose(hessian, hessian.T, atol=1e-15)


def test_cost_is_equation_one(allegro: RobotHand, rng: np.random.Generator) -> None:
    vectors = KeypointVectors(allegro)
    objective = HKVMObjective(allegro, vectors, beta=1.6, gamma=0.0025)
    human = rng.normal(scale=0.05, size=(10, 3))
    objective.set_human_vectors(human)
    q = middle_range(allegro, rng)
    positions = allegro.keypoint_positions(q)
    index = {name: allegro.keypoint_index(name) for name in allegro.keypoint_names}
    expected = (
        sum(
            np.sum((positions[index[b]] - positions[index[a]] - 1.6 * h) ** 2)
            for (a, b), h in zip(DEXPILOT_VECTORS, human, strict=True)
        )
        + 0.0025 * q @ q
    )
    assert objective.value(q) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("solver", ["newton", "slsqp"])
def test_recovers_a_robot_pose_from_its_own_vectors(allegro: RobotHand, rng: np.random.Generator, solver: str) -> None:
    config = HKVMConfig(gamma=0.0, solver=solver, time_budget_ms=None, slsqp=HKVMConfig().slsqp.__class__(ftol_rel=1e-12))
    retargeter = HKVMRetargeter(allegro, config)
    vectors = retargeter.vectors
    tips = [allegro.fingertips[f] for f in ("thumb", "index", "middle", "ring")]
    for _ in range(8):
        q_true = middle_range(allegro, rng)
        positions = allegro.keypoint_positions(q_true)
        human_vectors = vectors.robot(positions) / config.beta
        report = retargeter.solve(human_vectors, allegro.clip(q_true + rng.normal(scale=0.15, size=16)))
        error = np.linalg.norm(allegro.keypoint_positions(report.x)[tips] - positions[tips], axis=1)
        assert error.max() < 1e-3, (solver, error)


def test_warm_start_needs_fewer_evaluations(allegro: RobotHand, human: HumanHand) -> None:
    retargeter = HKVMRetargeter(allegro)
    base = np.deg2rad(np.r_[10, 5, 20, 10, np.tile([0, 30, 30, 20], 4)])
    evaluations_warm, evaluations_cold = [], []
    for k in range(10):
        angles = base + np.deg2rad(0.5 * k)
        vectors = retargeter.vectors.human(human.keypoints(angles))
        warm = retargeter.retarget(HandFrame(0.01 * k, angles))
        cold = retargeter.solve(vectors, retargeter._initial_q)
        if k:
            evaluations_warm.append(warm.n_evals)
            evaluations_cold.append(cold.n_evals)
            assert warm.cost <= cold.value + 1e-9
    assert np.mean(evaluations_warm) < 0.6 * np.mean(evaluations_cold)


def test_newton_matches_the_slsqp_reference(allegro: RobotHand, human: HumanHand, rng: np.random.Generator) -> None:
    retargeter = HKVMRetargeter(allegro, HKVMConfig(time_budget_ms=None))
    reference = SlsqpSolver(allegro.lower_rad, allegro.upper_rad, ftol_rel=1e-12, max_evals=5000)
    angles = rng.uniform(HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1])
    start = middle_range(allegro, rng)
    for _ in range(15):
        angles = np.clip(angles + rng.normal(scale=0.03, size=20), HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1])
        vectors = retargeter.vectors.human(human.keypoints(angles))
        fast = retargeter.solve(vectors, start)
        slow = retargeter.solve(vectors, start, slsqp=reference)
        assert fast.status is Status.CONVERGED
        assert fast.value <= slow.value + 1e-7
        start = fast.x


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    fractions=st.lists(st.floats(-0.2, 1.2), min_size=20, max_size=20),
    solver=st.sampled_from(["newton", "slsqp"]),
)
def test_outputs_are_finite_and_within_limits(allegro: RobotHand, fractions: list[float], solver: str) -> None:
    low, high = HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1]
    angles = low + np.array(fractions) * (high - low)  # up to 20 % outside the human range
    retargeter = HKVMRetargeter(allegro, HKVMConfig(solver=solver))
    for k in range(3):
        result = retargeter.retarget(HandFrame(float(k), angles * (1 - 0.1 * k)))
        assert np.isfinite(result.q).all()
        assert (result.q >= allegro.lower_rad).all() and (result.q <= allegro.upper_rad).all()
        assert np.isfinite(result.cost) and result.n_evals >= 1 and result.time_ms >= 0


def test_angles_only_and_keypoints_give_the_same_answer(allegro: RobotHand, human: HumanHand) -> None:
    angles = np.deg2rad(np.r_[20, 10, 30, 20, np.tile([5, 40, 40, 30], 4)])
    by_angles = HKVMRetargeter(allegro).retarget(HandFrame(0.0, angles))
    by_keypoints = HKVMRetargeter(allegro).retarget(HandFrame(0.0, keypoints_palm_m=human.keypoints(angles)))
    np.testing.assert_allclose(by_angles.q, by_keypoints.q, atol=1e-12)


def test_time_budget_stops_the_solver_safely(allegro: RobotHand) -> None:
    retargeter = HKVMRetargeter(allegro, HKVMConfig(time_budget_ms=1e-9, cold_start_both_solvers=False))
    result = retargeter.retarget(HandFrame(0.0, np.deg2rad(np.r_[20, 10, 30, 20, np.tile([5, 60, 60, 40], 4)])))
    assert result.status is Status.TIMEOUT
    assert result.n_evals == 1
    allegro.check_configuration(result.q)


def test_a_non_finite_objective_holds_the_previous_output(allegro: RobotHand) -> None:
    retargeter = HKVMRetargeter(allegro)
    first = retargeter.retarget(HandFrame(0.0, np.zeros(20)))
    retargeter.objective.set_human_vectors = lambda vectors: HKVMObjective.set_human_vectors(  # type: ignore[method-assign]
        retargeter.objective, np.full_like(vectors, np.nan)
    )
    held = retargeter.retarget(HandFrame(0.01, np.zeros(20)))
    assert held.status is Status.HELD and "not finite" in held.message
    np.testing.assert_array_equal(held.q, first.q)


def test_reset_restarts_from_the_initial_configuration(allegro: RobotHand) -> None:
    retargeter = HKVMRetargeter(allegro)
    frame = HandFrame(0.0, np.deg2rad(np.r_[20, 10, 30, 20, np.tile([5, 60, 60, 40], 4)]))
    first = retargeter.retarget(frame)
    retargeter.retarget(HandFrame(0.01, np.zeros(20)))
    retargeter.reset()
    np.testing.assert_allclose(retargeter.retarget(frame).q, first.q)


def test_presets(tmp_path: Path) -> None:
    config = HKVMConfig.from_preset("hkvm")
    assert (config.beta, config.gamma, config.solver, config.time_budget_ms) == (1.6, 0.0025, "newton", 100.0)
    assert config.vectors == DEXPILOT_VECTORS
    path = tmp_path / "mine.yaml"
    path.write_text("method: hkvm\nbeta: 1.4\nsolver: slsqp\nslsqp: {ftol_rel: 1.0e-8}\ntime_budget_ms: null\n")
    mine = HKVMConfig.from_yaml(path)
    assert (mine.beta, mine.solver, mine.slsqp.ftol_rel, mine.time_budget_ms) == (1.4, "slsqp", 1e-8, None)
    for text, message in [
        ("method: hkvm\nbeta: -1\n", "beta must be positive"),
        ("method: hkvm\nsolver: adam\n", "solver must be one of"),
        ("method: hkvm\nbetta: 1.6\n", r"unknown keys \['betta'\]"),
        ("method: hkvm\nnewton: {max_iters: 3}\n", r"unknown keys \['max_iters'\]"),
        ("method: dexpilot\n", "for method 'dexpilot'"),
        ("method: hkvm\nbeta: [1\n", "not valid YAML"),
    ]:
        path.write_text(text)
        with pytest.raises(ConfigError, match=message):
            HKVMConfig.from_yaml(path)
    with pytest.raises(UnknownNameError, match="unknown preset 'hkvm_fast'"):
        HKVMConfig.from_preset("hkvm_fast")


def test_registry(allegro: RobotHand) -> None:
    assert isinstance(build_retargeter("hkvm", allegro), HKVMRetargeter)
    with pytest.raises(
        UnknownNameError, match="unknown retargeting method 'nonsense'; known: hkvm, joint, ik, dexpilot, nn, gp, resnn, resgp"
    ):
        build_retargeter("nonsense", allegro)


def test_unknown_vector_keypoints_are_named(allegro: RobotHand) -> None:
    with pytest.raises(UnknownNameError, match="unknown keypoint 'pinky_tip'"):
        HKVMRetargeter(allegro, HKVMConfig(vectors=(("wrist", "pinky_tip"),)))
    with pytest.raises(UnknownNameError, match="human counterpart"):
        # 'palm' has a human counterpart here; a description without one must say so
        KeypointVectors(_without_human(allegro), (("palm", "index_tip"),))


def _without_human(hand: RobotHand) -> RobotHand:
    import dataclasses

    description = hand.description
    keypoints = tuple(dataclasses.replace(k, human=None) if k.name == "palm" else k for k in description.keypoints)
    return RobotHand(dataclasses.replace(description, keypoints=keypoints))


def test_hkvm_runs_on_any_hand(pincer: RobotHand) -> None:  # noqa: F811
    config = HKVMConfig(vectors=(("index_tip", "thumb_tip"), ("wrist", "thumb_tip"), ("wrist", "index_tip")), gamma=0.0)
    retargeter = HKVMRetargeter(pincer, config)
    q_true = np.array([0.3, 0.8, 0.5, 0.9])
    target = retargeter.vectors.robot(pincer.keypoint_positions(q_true)) / config.beta
    report = retargeter.solve(target, np.zeros(4))
    assert np.abs(pincer.keypoint_positions(report.x) - pincer.keypoint_positions(q_true)).max() < 1e-4
