"""HKVM: the shared vector-matching objective, recovery of known poses, warm and cold start, the warm-started
contract, limits, time budget, solvers, presets and the factory."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from respilot.config import (
    ColdStart,
    DexPilotConfig,
    HKVMConfig,
    HumanHandSize,
    NewtonOptions,
    SlsqpOptions,
    config_to_dict,
    convert_config,
    load_config,
)
from respilot.errors import ConfigError, UnknownNameError
from respilot.factory import build_retargeter
from respilot.frames import HandFrame
from respilot.glove import HUMAN_RANGE_RAD
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.optim import SlsqpSolver, SolveReport
from respilot.retarget import DEXPILOT_VECTORS, HKVMRetargeter, KeypointVectors, Status, WarmStartedRetargeter
from respilot.retarget.vector_matching import WeightedVectorObjective, better_of, cold_start_seeds
from tests.numerics import finite_differences

from .test_robot_hand import pincer  # noqa: F401  (fixture)


def plain_hkvm(**settings: Any) -> HKVMConfig:
    """HKVM settings solving eq. 1 as written (no temporal term, no fresh solves): what these tests check."""
    return HKVMConfig(continuity=None, recovery=None, **settings)


NO_BUDGET = plain_hkvm(time_budget_ms=None)  # no test may depend on how fast this machine is
BENT = np.deg2rad(np.r_[20, 10, 30, 20, np.tile([5, 60, 60, 40], 4)])


def middle_range(hand: RobotHand, rng: np.random.Generator, share: float = 0.6) -> np.ndarray:
    centre, half = (hand.lower_rad + hand.upper_rad) / 2, (hand.upper_rad - hand.lower_rad) / 2
    return rng.uniform(centre - share * half, centre + share * half)


def equation_one(hand: RobotHand, q: np.ndarray, human: np.ndarray, beta: float, gamma: float) -> float:
    """Paper eq. 1 written out: sum_i ||(p_b - p_a)(q) - beta h_i||^2 + gamma ||q||^2."""
    positions = hand.keypoint_positions(q)
    index = {name: hand.keypoint_index(name) for name in hand.keypoint_names}
    vectors = sum(
        float(np.sum((positions[index[b]] - positions[index[a]] - beta * h) ** 2))
        for (a, b), h in zip(DEXPILOT_VECTORS, human, strict=True)
    )
    return vectors + gamma * float(q @ q)


def fields(report: SolveReport) -> tuple[object, ...]:
    """A report as plain values (its x as a list), comparable with ==."""
    return (report.x.tolist(), report.value, report.status, report.n_evals, report.message)


# ------------------------------------------------------------------------------------------- objective
@pytest.mark.parametrize("weighting", ["hkvm", "random"])
def test_gradient_and_hessian_match_finite_differences(allegro: RobotHand, rng: np.random.Generator, weighting: str) -> None:
    objective = WeightedVectorObjective(allegro, KeypointVectors(allegro), gamma=0.0025)
    for _ in range(5):
        if weighting == "hkvm":
            objective.set_scaled_targets(rng.normal(scale=0.05, size=(10, 3)), 1.6)
        else:
            objective.set_targets(rng.normal(scale=0.08, size=(10, 3)), rng.uniform(0.0, 50.0, size=10))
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


def test_hkvm_is_the_shared_objective_with_weights_two_and_equation_one(allegro: RobotHand, rng: np.random.Generator) -> None:
    retargeter = HKVMRetargeter(allegro, NO_BUDGET)
    objective = retargeter.objective
    assert isinstance(objective, WeightedVectorObjective)
    np.testing.assert_array_equal(objective.weights, np.full(10, 2.0))
    assert objective.gamma == 0.0025
    human = rng.normal(scale=0.05, size=(10, 3))
    report = retargeter.solve(human, middle_range(allegro, rng))
    np.testing.assert_array_equal(objective.targets_m, 1.6 * human)  # the solve set t = beta h, weights unchanged
    np.testing.assert_array_equal(objective.weights, np.full(10, 2.0))
    assert report.value == pytest.approx(equation_one(allegro, report.x, human, 1.6, 0.0025), rel=1e-12)
    for _ in range(3):
        q = middle_range(allegro, rng)
        assert objective.value(q) == pytest.approx(equation_one(allegro, q, human, 1.6, 0.0025), rel=1e-12)
    # Other settings reach the objective.
    other = HKVMRetargeter(allegro, plain_hkvm(beta=1.2, gamma=0.01, time_budget_ms=None))
    other.solve(human, report.x)
    q = middle_range(allegro, rng)
    assert other.objective.value(q) == pytest.approx(equation_one(allegro, q, human, 1.2, 0.01), rel=1e-12)


def test_the_objective_rejects_targets_and_weights_of_the_wrong_shape(allegro: RobotHand) -> None:
    objective = WeightedVectorObjective(allegro, KeypointVectors(allegro), gamma=0.0)
    with pytest.raises(ValueError, match=r"expected targets of shape \(10, 3\), got \(9, 3\)"):
        objective.set_targets(np.zeros((9, 3)))
    with pytest.raises(ValueError, match=r"expected weights of shape \(10,\), got \(3,\)"):
        objective.set_weights(np.ones(3))
    with pytest.raises(ValueError, match="read-only"):
        objective.targets_m[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        objective.weights[0] = 1.0


# --------------------------------------------------------------------------------------------- solving
@pytest.mark.parametrize("solver", ["newton", "slsqp"])
def test_recovers_a_robot_pose_from_its_own_vectors(allegro: RobotHand, rng: np.random.Generator, solver: str) -> None:
    config = plain_hkvm(gamma=0.0, solver=solver, time_budget_ms=None, slsqp=SlsqpOptions(ftol_rel=1e-12))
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
        assert report.value < 1e-8  # gamma = 0: the robot's own vectors are matched exactly


def test_warm_start_needs_fewer_evaluations(allegro: RobotHand, human: HumanHand) -> None:
    retargeter = HKVMRetargeter(allegro, NO_BUDGET)
    rest = cold_start_seeds(allegro, ("rest",))[0]
    base = np.deg2rad(np.r_[10, 5, 20, 10, np.tile([0, 30, 30, 20], 4)])
    evaluations_warm, evaluations_cold = [], []
    for k in range(10):
        angles = base + np.deg2rad(0.5 * k)
        vectors = retargeter.vectors.human(human.keypoints(angles))
        warm = retargeter.retarget(HandFrame(0.01 * k, angles))
        cold = retargeter.solve(vectors, rest)
        assert warm.status is Status.CONVERGED
        if k:
            evaluations_warm.append(warm.n_evals)
            evaluations_cold.append(cold.n_evals)
            assert warm.cost <= cold.value + 1e-9
    assert np.mean(evaluations_warm) < 0.6 * np.mean(evaluations_cold)


def test_the_cold_start_keeps_the_lowest_cost_over_seeds_and_solvers(allegro: RobotHand) -> None:
    # A frame whose cost has distinct minima: from the rest seed SLSQP ends 6 % lower than Newton, 0.94 rad away.
    angles = np.random.default_rng(3).uniform(HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1])
    frame = HandFrame(0.0, angles)
    assert NO_BUDGET.cold_start == ColdStart(seeds=("rest", "mid"), solvers=("newton", "slsqp"))
    retargeter = HKVMRetargeter(allegro, NO_BUDGET)
    vectors = retargeter.vectors.human(retargeter.human_keypoints(frame))
    rest, mid = cold_start_seeds(allegro, ("rest", "mid"))
    np.testing.assert_array_equal(rest, allegro.clip(np.zeros(16)))
    np.testing.assert_array_equal(mid, (allegro.lower_rad + allegro.upper_rad) / 2)
    references = [retargeter.solve(vectors, seed, solver=solver) for seed in (rest, mid) for solver in ("newton", "slsqp")]
    best = min(references, key=lambda report: report.value)
    assert best.value < 0.99 * references[0].value  # the configured solver from rest alone would miss it
    result = retargeter.retarget(frame)
    np.testing.assert_allclose(result.q, allegro.clip(best.x), atol=1e-12)
    assert result.cost == pytest.approx(best.value, rel=1e-12)
    assert result.n_evals == sum(report.n_evals for report in references)
    assert result.status is Status.CONVERGED and result.residual_ms == 0.0
    # One seed and one solver: exactly that solve.
    single = HKVMRetargeter(
        allegro, msgspec.structs.replace(NO_BUDGET, cold_start=ColdStart(seeds=("rest",), solvers=("newton",)))
    )
    first = single.retarget(frame)
    np.testing.assert_allclose(first.q, allegro.clip(references[0].x), atol=1e-12)
    assert first.n_evals == references[0].n_evals


def test_better_of_keeps_the_lower_cost_and_counts_both_solves() -> None:
    low = SolveReport(np.zeros(2), 1.0, Status.CONVERGED, 5)
    high = SolveReport(np.ones(2), 2.0, Status.MAX_EVALS, 7, "stopped after 7 evaluations")
    assert fields(better_of(low, high)) == fields(low._replace(n_evals=12))
    assert fields(better_of(high, low)) == fields(low._replace(n_evals=12))
    held = SolveReport(np.ones(2), 0.5, Status.HELD, 3, "NLopt failed")
    assert fields(better_of(low, held)) == fields(low._replace(n_evals=8))


def test_a_held_solve_never_wins_the_cold_start(allegro: RobotHand, monkeypatch: pytest.MonkeyPatch) -> None:
    good = SolveReport(np.ones(2), 1.0, Status.CONVERGED, 5)
    for held in (SolveReport(np.zeros(2), float("nan"), Status.HELD, 3, "x"), SolveReport(np.zeros(2), 0.5, Status.HELD, 3, "x")):
        assert fields(better_of(held, good)) == fields(good._replace(n_evals=8))
    # Through the cold start: Newton fails on the first frame, SLSQP's solves must still be used.
    frame = HandFrame(0.0, BENT)
    retargeter = HKVMRetargeter(allegro, NO_BUDGET)
    vectors = retargeter.vectors.human(retargeter.human_keypoints(frame))
    references = [retargeter.solve(vectors, seed, solver="slsqp") for seed in cold_start_seeds(allegro, ("rest", "mid"))]
    best = min(references, key=lambda report: report.value)

    def failing_newton(fgh: object, x0: np.ndarray, *, deadline_s: float | None = None) -> SolveReport:
        return SolveReport(np.asarray(x0).copy(), float("nan"), Status.HELD, 1, "objective is not finite")

    monkeypatch.setattr(retargeter.solvers.newton, "solve", failing_newton)
    result = retargeter.retarget(frame)
    assert result.status is Status.CONVERGED
    np.testing.assert_allclose(result.q, allegro.clip(best.x), atol=1e-12)


def test_newton_matches_the_slsqp_reference(allegro: RobotHand, human: HumanHand, rng: np.random.Generator) -> None:
    retargeter = HKVMRetargeter(allegro, NO_BUDGET)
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


def test_an_unknown_solver_override_is_an_error(allegro: RobotHand, human: HumanHand) -> None:
    retargeter = HKVMRetargeter(allegro, NO_BUDGET)
    vectors = retargeter.vectors.human(human.keypoints(BENT))
    with pytest.raises(ConfigError, match="adam"):
        retargeter.solve(vectors, retargeter.previous_q, solver="adam")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    fractions=st.lists(st.floats(-0.2, 1.2), min_size=20, max_size=20),
    solver=st.sampled_from(["newton", "slsqp"]),
)
def test_outputs_are_finite_within_limits_and_costed_at_the_output(
    allegro: RobotHand, fractions: list[float], solver: str
) -> None:
    low, high = HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1]
    angles = low + np.array(fractions) * (high - low)  # up to 20 % outside the human range
    retargeter = HKVMRetargeter(allegro, plain_hkvm(solver=solver, time_budget_ms=None))
    for k in range(3):
        result = retargeter.retarget(HandFrame(float(k), angles * (1 - 0.1 * k)))
        assert np.isfinite(result.q).all()
        assert (result.q >= allegro.lower_rad).all() and (result.q <= allegro.upper_rad).all()
        # no budget and finite inputs: the solver stops by its own rules, never held, never out of time
        assert result.status in (Status.CONVERGED, Status.MAX_EVALS, Status.ROUNDOFF), result
        assert result.cost == pytest.approx(retargeter.objective.value(result.q), rel=1e-12)
        np.testing.assert_array_equal(retargeter.previous_q, result.q)


def test_angles_only_and_keypoints_give_the_same_answer(allegro: RobotHand, human: HumanHand) -> None:
    angles = np.deg2rad(np.r_[20, 10, 30, 20, np.tile([5, 40, 40, 30], 4)])
    by_angles = HKVMRetargeter(allegro, NO_BUDGET).retarget(HandFrame(0.0, angles))
    by_keypoints = HKVMRetargeter(allegro, NO_BUDGET).retarget(HandFrame(0.0, keypoints_palm_m=human.keypoints(angles)))
    np.testing.assert_allclose(by_angles.q, by_keypoints.q, atol=1e-12)
    # The settings' hand size stands in for the keypoints of angle-only frames.
    small = msgspec.structs.replace(NO_BUDGET, human_hand=HumanHandSize(length_m=0.17, breadth_m=0.08))
    by_small_angles = HKVMRetargeter(allegro, small).retarget(HandFrame(0.0, angles))
    by_small_keypoints = HKVMRetargeter(allegro, small).retarget(
        HandFrame(0.0, keypoints_palm_m=HumanHand(0.17, 0.08).keypoints(angles))
    )
    np.testing.assert_allclose(by_small_angles.q, by_small_keypoints.q, atol=1e-12)
    assert np.abs(by_small_angles.q - by_angles.q).max() > 1e-3


# -------------------------------------------------------------------------------------- the time budget
@pytest.mark.parametrize("solver", ["newton", "slsqp"])
def test_a_spent_budget_stops_the_solver_at_its_start(allegro: RobotHand, human: HumanHand, solver: str) -> None:
    retargeter = HKVMRetargeter(allegro)  # the preset's 100 ms, counted from an instant a second ago
    vectors = retargeter.vectors.human(human.keypoints(BENT))
    q_init = cold_start_seeds(allegro, ("mid",))[0]
    report = retargeter.solve(vectors, q_init, solver=solver, start_s=time.perf_counter() - 1.0)
    assert report.status is Status.TIMEOUT and report.n_evals == 1 and "time budget used up" in report.message
    np.testing.assert_array_equal(report.x, q_init)
    assert report.value == pytest.approx(retargeter.objective.value(q_init), rel=1e-14)


def test_a_spent_budget_in_retarget_returns_the_best_seed(allegro: RobotHand, monkeypatch: pytest.MonkeyPatch) -> None:
    retargeter = HKVMRetargeter(allegro)
    monkeypatch.setattr(retargeter.solvers, "deadline", lambda start_s: float("-inf"))  # every deadline already past
    frame = HandFrame(0.0, BENT)
    result = retargeter.retarget(frame)
    assert result.status is Status.TIMEOUT and "time budget used up" in result.message
    assert result.n_evals == 4  # two seeds, two solvers, one evaluation each
    seeds = cold_start_seeds(allegro, ("rest", "mid"))
    costs = [retargeter.objective.value(seed) for seed in seeds]
    np.testing.assert_array_equal(result.q, seeds[int(np.argmin(costs))])
    assert result.cost == pytest.approx(min(costs), rel=1e-14)
    allegro.check_configuration(result.q)


# --------------------------------------------------------------------------------- state and contract
def test_a_non_finite_objective_holds_the_previous_output(allegro: RobotHand, monkeypatch: pytest.MonkeyPatch) -> None:
    retargeter = HKVMRetargeter(allegro, NO_BUDGET)
    first = retargeter.retarget(HandFrame(0.0, np.zeros(20)))
    objective = retargeter.objective
    monkeypatch.setattr(
        objective,
        "set_scaled_targets",
        lambda vectors, scale: WeightedVectorObjective.set_scaled_targets(objective, vectors * np.nan, scale),
    )
    for solver in ("newton", "slsqp"):
        retargeter.solvers.solver = solver
        held = retargeter.retarget(HandFrame(0.01, BENT))
        assert held.status is Status.HELD and "finite" in held.message
        np.testing.assert_array_equal(held.q, first.q)
        np.testing.assert_array_equal(retargeter.previous_q, first.q)  # the warm start stays too
    monkeypatch.undo()
    retargeter.solvers.solver = "newton"
    recovered = retargeter.retarget(HandFrame(0.02, BENT))
    reference = retargeter.solve(retargeter.vectors.human(retargeter.human_keypoints(HandFrame(0.02, BENT))), first.q)
    assert recovered.status is Status.CONVERGED
    np.testing.assert_allclose(recovered.q, reference.x, atol=1e-12)


def test_reset_restarts_from_the_initial_configuration(allegro: RobotHand) -> None:
    retargeter = HKVMRetargeter(allegro, NO_BUDGET)
    frame = HandFrame(0.0, BENT)
    first = retargeter.retarget(frame)
    retargeter.retarget(HandFrame(0.01, np.zeros(20)))
    retargeter.reset()
    np.testing.assert_array_equal(retargeter.previous_q, allegro.clip(np.zeros(16)))
    again = retargeter.retarget(frame)
    np.testing.assert_allclose(again.q, first.q)
    assert again.n_evals == first.n_evals  # a full cold start again


def test_solve_from_is_stateless_and_restart_at_sets_the_warm_start(allegro: RobotHand, rng: np.random.Generator) -> None:
    retargeter = HKVMRetargeter(allegro, NO_BUDGET)
    assert isinstance(retargeter, WarmStartedRetargeter)
    frames = [HandFrame(0.01 * k, BENT * (1.0 - 0.2 * k)) for k in range(3)]
    vectors = [retargeter.vectors.human(retargeter.human_keypoints(frame)) for frame in frames]
    first = retargeter.retarget(frames[0])
    q_init = middle_range(allegro, rng)
    lonely = retargeter.solve_from(frames[1], q_init + 10.0)  # clipped into the limits first
    reference = retargeter.solve(vectors[1], allegro.clip(q_init + 10.0))
    np.testing.assert_allclose(lonely.q, reference.x, atol=1e-12)
    assert lonely.cost == pytest.approx(reference.value, rel=1e-12) and lonely.status is Status.CONVERGED
    np.testing.assert_array_equal(retargeter.previous_q, first.q)  # untouched
    warm = retargeter.retarget(frames[1])
    np.testing.assert_allclose(warm.q, retargeter.solve(vectors[1], first.q).x, atol=1e-12)
    # restart_at: the next frame warm-starts at the (clipped) configuration given.
    retargeter.restart_at(q_init + 10.0)
    np.testing.assert_array_equal(retargeter.previous_q, allegro.clip(q_init + 10.0))
    restarted = retargeter.retarget(frames[2])
    reference = retargeter.solve(vectors[2], allegro.clip(q_init + 10.0))
    np.testing.assert_allclose(restarted.q, reference.x, atol=1e-12)
    assert restarted.n_evals == reference.n_evals
    # Before the first frame it replaces the cold start: one solve from there.
    fresh = HKVMRetargeter(allegro, NO_BUDGET)
    fresh.restart_at(q_init)
    result = fresh.retarget(frames[0])
    reference = fresh.solve(vectors[0], q_init)
    np.testing.assert_allclose(result.q, reference.x, atol=1e-12)
    assert result.n_evals == reference.n_evals


# ----------------------------------------------------------------------------------- settings, factory
def test_presets(tmp_path: Path) -> None:
    config = load_config("hkvm")
    assert config == HKVMConfig()  # the preset is the defaults (and names no hand: any hand with its keypoints)
    assert (config.beta, config.gamma, config.solver, config.time_budget_ms) == (1.6, 0.0025, "newton", 100.0)
    assert config.vectors == DEXPILOT_VECTORS
    assert config.cold_start == ColdStart(seeds=("rest", "mid"), solvers=("newton", "slsqp"))
    assert (config.newton.max_evals, config.slsqp.ftol_rel, config.human_hand.length_m) == (30, 1e-6, 0.19)
    assert convert_config(config_to_dict(config)) == config
    assert msgspec.structs.replace(config, solver="slsqp") == convert_config({**config_to_dict(config), "solver": "slsqp"})
    path = tmp_path / "mine.yaml"
    path.write_text("method: hkvm\nbeta: 1.4\nsolver: slsqp\nslsqp: {ftol_rel: 1.0e-8}\ntime_budget_ms: null\n")
    mine = load_config(path, expect=HKVMConfig)
    assert mine == HKVMConfig(beta=1.4, solver="slsqp", slsqp=SlsqpOptions(ftol_rel=1e-8), time_budget_ms=None)


def test_the_paper_preset_runs_slsqp_on_the_time_budget_alone(allegro: RobotHand) -> None:
    paper = load_config("hkvm_paper")
    assert isinstance(paper, HKVMConfig) and paper.hand is None
    assert (paper.solver, paper.time_budget_ms) == ("slsqp", 100.0)
    assert paper.slsqp == SlsqpOptions(ftol_rel=0.0, xtol_rel=0.0, max_evals=0)  # no stopping rule but the budget
    assert paper.cold_start == ColdStart(seeds=("rest",), solvers=("slsqp",))  # warm start at zero
    # The same cost as the fast preset: only how it is solved differs.
    fast = load_config("hkvm")
    assert (paper.beta, paper.gamma, paper.vectors, paper.human_hand) == (fast.beta, fast.gamma, fast.vectors, fast.human_hand)
    retargeter = build_retargeter("hkvm", allegro, preset="hkvm_paper")
    assert isinstance(retargeter, HKVMRetargeter) and retargeter.config == paper
    assert (retargeter.solvers.solver, retargeter.solvers.time_budget_ms) == ("slsqp", 100.0)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("method: hkvm\nbeta: -1\n", r"Expected `float` > 0.0 - at beta"),
        ("method: hkvm\nbeta: '1.6'\n", r"Expected `float`, got `str` - at beta"),
        ("method: hkvm\nsolver: adam\n", r"Invalid enum value 'adam' - at solver"),
        ("method: hkvm\nbetta: 1.6\n", r"unknown field `betta`"),
        ("method: hkvm\nnewton: {max_iters: 3}\n", r"unknown field `max_iters` - at newton"),
        ("method: hkvm\nnewton: {max_evals: 0}\n", r"Expected `int` >= 1 - at newton.max_evals"),
        ("method: hkvm\ncold_start: {seeds: [open]}\n", r"Invalid enum value 'open' - at cold_start.seeds\[0\]"),
        ("method: hkvm\ncold_start: {solvers: []}\n", r"at least one seed and one solver - at cold_start"),
        ("method: hkvm\nvectors: [[wrist, wrist]]\n", "same origin and target"),
        ("method: dexpilot\n", "for method 'dexpilot', not 'hkvm'"),
        ("method: hkvm\nbeta: [1\n", "not valid YAML"),
        ("beta: 1.6\n", "lack a 'method' key"),
    ],
)
def test_bad_presets_name_the_key(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "mine.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as error:
        load_config(path, expect=HKVMConfig)
    assert str(path) in str(error.value)


def test_unknown_presets_and_settings_made_in_code_are_checked(allegro: RobotHand) -> None:
    with pytest.raises(UnknownNameError, match="unknown preset 'hkvm_fast'; known: dexpilot, gp, hkvm, hkvm_paper"):
        load_config("hkvm_fast")
    with pytest.raises(ConfigError, match=r"hkvm settings: Expected `float` > 0.0 - at beta"):
        HKVMRetargeter(allegro, HKVMConfig(beta=-1.0))
    with pytest.raises(ConfigError, match=r"hkvm settings: Expected `int` >= 1 - at newton.max_evals"):
        HKVMRetargeter(allegro, msgspec.structs.replace(HKVMConfig(), newton=NewtonOptions(max_evals=0)))
    with pytest.raises(ValueError, match="at least one keypoint vector"):
        HKVMConfig(vectors=())


def test_factory(allegro: RobotHand) -> None:
    retargeter = build_retargeter("hkvm", allegro)
    assert isinstance(retargeter, HKVMRetargeter) and retargeter.config == load_config("hkvm")
    mine = HKVMConfig(beta=1.4, time_budget_ms=None)
    assert build_retargeter(mine, allegro).config == mine
    with pytest.raises(
        UnknownNameError, match="unknown retargeting method 'nonsense'; known: joint, ik, hkvm, dexpilot, nn, gp, resnn, resgp"
    ):
        build_retargeter("nonsense", allegro)
    with pytest.raises(ConfigError, match="preset dexpilot is for method 'dexpilot', not 'hkvm'"):
        build_retargeter("hkvm", allegro, preset="dexpilot")
    with pytest.raises(ConfigError, match="the hkvm settings are for hand 'shadow', not 'allegro_right'"):
        build_retargeter(HKVMConfig(hand="shadow"), allegro)
    with pytest.raises(ConfigError, match="at gamma"):
        build_retargeter(HKVMConfig(gamma=-1.0), allegro)
    assert isinstance(build_retargeter(DexPilotConfig(), allegro).config, DexPilotConfig)


def test_unknown_vector_keypoints_are_named(allegro: RobotHand) -> None:
    with pytest.raises(UnknownNameError, match="unknown keypoint 'pinky_tip'"):
        HKVMRetargeter(allegro, HKVMConfig(vectors=(("wrist", "pinky_tip"),)))
    with pytest.raises(UnknownNameError, match="human counterpart"):
        # 'palm' has a human counterpart here; a description without one must say so
        KeypointVectors(_without_human(allegro), (("palm", "index_tip"),))
    with pytest.raises(ConfigError, match="at least one keypoint vector"):
        KeypointVectors(allegro, ())


def _without_human(hand: RobotHand) -> RobotHand:
    import dataclasses

    description = hand.description
    keypoints = tuple(dataclasses.replace(k, human=None) if k.name == "palm" else k for k in description.keypoints)
    return RobotHand(dataclasses.replace(description, keypoints=keypoints))


def test_hkvm_runs_on_any_hand(pincer: RobotHand) -> None:  # noqa: F811
    config = plain_hkvm(
        vectors=(("index_tip", "thumb_tip"), ("wrist", "thumb_tip"), ("wrist", "index_tip")), gamma=0.0, time_budget_ms=None
    )
    retargeter = HKVMRetargeter(pincer, config)
    q_true = np.array([0.3, 0.8, 0.5, 0.9])
    target = retargeter.vectors.robot(pincer.keypoint_positions(q_true)) / config.beta
    report = retargeter.solve(target, np.zeros(4))
    assert np.abs(pincer.keypoint_positions(report.x) - pincer.keypoint_positions(q_true)).max() < 1e-4
