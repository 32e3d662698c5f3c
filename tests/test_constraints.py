"""Fingertip constraints (paper eq. 5): satisfaction, minimality, derivatives, infeasibility, warm start, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from respilot.bench.trajectory import benchmark_trajectory
from respilot.constraints import ConstraintConfig, ConstraintProjector, ConstraintResult
from respilot.errors import ConfigError, InvalidInputError, UnknownNameError
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.optim.report import Status
from respilot.retarget import HKVMRetargeter

from .test_robot_hand import TWO_FINGER_URDF, TWO_FINGER_YAML, pincer  # noqa: F401  (fixture)

FINGERS = ("index", "middle", "ring")
TIGHT = ConstraintConfig(ftol_rel=1e-12, xtol_rel=0.0, max_evals=2000)


def tip_distances(hand: RobotHand, q: np.ndarray, fingers: tuple[str, ...] | list[str]) -> np.ndarray:
    """||tip_i - tip_thumb|| from the hand's forward kinematics (independent of the projector)."""
    positions = hand.keypoint_positions(q)
    thumb = positions[hand.fingertips["thumb"]]
    return np.array([np.linalg.norm(positions[hand.fingertips[f]] - thumb) for f in fingers])


def assert_valid(hand: RobotHand, result: ConstraintResult, q_d: np.ndarray) -> None:
    q = result.q
    assert q.shape == (hand.n_joints,) and np.isfinite(q).all()
    assert (q >= hand.lower_rad).all() and (q <= hand.upper_rad).all()
    assert result.cost == pytest.approx(float((q - q_d) @ (q - q_d)), rel=1e-12, abs=1e-15)
    assert np.isfinite(result.time_ms) and result.time_ms > 0.0  # the call was timed


@pytest.fixture(scope="module")
def projector(allegro: RobotHand) -> ConstraintProjector:
    return ConstraintProjector(allegro)


@pytest.fixture(scope="module")
def hkvm_sequence(allegro: RobotHand, human: HumanHand) -> np.ndarray:
    """HKVM outputs of the start of the benchmark trajectory (the q_d a constraint sees, minus the GP)."""
    t_s, angles = benchmark_trajectory(400, seed=3)
    hkvm = HKVMRetargeter(allegro)
    return np.array([hkvm.retarget(HandFrame(float(t), a, human.keypoints(a))).q for t, a in zip(t_s, angles, strict=True)])


@pytest.fixture(scope="module")
def pinches(allegro: RobotHand) -> dict[str, np.ndarray]:
    """For each finger, a configuration where its tip sits at d = 1 cm from the thumb tip."""
    centre = (allegro.lower_rad + allegro.upper_rad) / 2
    out = {}
    for finger in FINGERS:
        result = ConstraintProjector(allegro, TIGHT).solve(centre, [finger])
        assert result.status is Status.CONVERGED and result.residual_m < 1e-7
        out[finger] = result.q
    return out


# ------------------------------------------------------------------------------------- derivatives
def test_constraint_gradient_matches_central_differences(
    allegro: RobotHand, projector: ConstraintProjector, rng: np.random.Generator
) -> None:
    for _ in range(5):
        q = rng.uniform(allegro.lower_rad, allegro.upper_rad)
        values, gradient = projector.constraint_jacobian(q, FINGERS)
        np.testing.assert_allclose(values, tip_distances(allegro, q, FINGERS) - 0.01, atol=1e-14)
        np.testing.assert_allclose(projector.residuals(q, FINGERS), values, atol=1e-15)
        numeric = np.zeros_like(gradient)
        for j in range(allegro.n_joints):
            step = np.zeros(allegro.n_joints)
            step[j] = 1e-6
            numeric[:, j] = (tip_distances(allegro, q + step, FINGERS) - tip_distances(allegro, q - step, FINGERS)) / 2e-6
        assert np.abs(gradient - numeric).max() < 1e-6
        # Only the thumb and each finger's own joints move its constraint.
        for row, finger in enumerate(FINGERS):
            moved = np.zeros(allegro.n_joints, dtype=bool)
            moved[allegro.fingers[finger]] = moved[allegro.fingers["thumb"]] = True
            assert not gradient[row, ~moved].any()


# ------------------------------------------------------------------------------------- satisfaction
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    finger=st.sampled_from(FINGERS),
    perturbation=st.lists(st.floats(-0.2, 0.2, allow_nan=False), min_size=16, max_size=16),
)
def test_constraint_is_met_near_reachable_pinches(
    allegro: RobotHand, pinches: dict[str, np.ndarray], finger: str, perturbation: list[float]
) -> None:
    pinch = pinches[finger]
    q_d = allegro.clip(pinch + np.array(perturbation))
    result = ConstraintProjector(allegro).project(q_d, [finger])
    # SLSQP zigzags to the optimum in about 1 of 300 such draws and then stops at its evaluation limit,
    # on the constraint and within 1e-6 of the optimal cost.
    assert result.status in (Status.CONVERGED, Status.MAX_EVALS), result.message
    assert_valid(allegro, result, q_d)
    assert result.residual_m <= 1e-5
    assert abs(tip_distances(allegro, result.q, [finger])[0] - 0.01) <= 1e-5
    if result.status is Status.CONVERGED:  # held from above: never pressed closer than d
        assert 0.01 <= tip_distances(allegro, result.q, [finger])[0] <= 0.01 + 2 * ConstraintConfig().feasible_m
    # The other fingers do not enter the constraint: they stay at q_d exactly.
    for other in set(FINGERS) - {finger}:
        np.testing.assert_array_equal(result.q[allegro.fingers[other]], q_d[allegro.fingers[other]])
    # The known pinch is feasible, so the projection (a local minimum near it) is no farther from q_d.
    assert result.cost <= float((pinch - q_d) @ (pinch - q_d)) + 1e-6


def test_minimal_against_a_tight_reference(allegro: RobotHand, hkvm_sequence: np.ndarray) -> None:
    """Along a smooth q_d sequence, q_c is as close to q_d as a tight SLSQP solve from the same warm start."""
    for constrained in (["index"], ["index", "middle"]):
        main, reference = ConstraintProjector(allegro), ConstraintProjector(allegro, TIGHT)
        excess = []
        for q_d in hkvm_sequence[::4]:
            warm = main.previous_q
            tight = reference.solve(q_d, constrained, warm)
            result = main.project(q_d, constrained)
            assert result.status is Status.CONVERGED, result.message
            assert_valid(allegro, result, q_d)
            assert result.residual_m <= 1e-5 and tight.residual_m <= 1e-5
            assert np.abs(tip_distances(allegro, result.q, constrained) - 0.01).max() <= 1e-5
            excess.append(result.cost - tight.cost)
        assert max(excess) <= 1e-6, f"{constrained}: cost above the reference by {max(excess):.2e}"


def test_first_order_optimality(allegro: RobotHand, pinches: dict[str, np.ndarray], rng: np.random.Generator) -> None:
    """KKT: on the joints off their limits, q_c - q_d lies in the span of the constraint gradients."""
    projector = ConstraintProjector(allegro, TIGHT)
    for constrained in (["middle"], ["index", "ring"]):
        for _ in range(3):
            q_d = allegro.clip(pinches[constrained[0]] + rng.uniform(-0.3, 0.3, allegro.n_joints))
            result = projector.solve(q_d, constrained)
            assert result.status is Status.CONVERGED, result.message
            _, gradient = projector.constraint_jacobian(result.q, constrained)
            free = (result.q > allegro.lower_rad + 1e-6) & (result.q < allegro.upper_rad - 1e-6)
            step = (result.q - q_d)[free]
            multipliers, *_ = np.linalg.lstsq(gradient[:, free].T, step, rcond=None)
            assert np.abs(gradient[:, free].T @ multipliers - step).max() < 1e-5


def test_two_constraints_at_once(allegro: RobotHand, pinches: dict[str, np.ndarray]) -> None:
    projector = ConstraintProjector(allegro)
    q_d = (pinches["index"] + pinches["middle"]) / 2
    for constrained in (("index", "middle"), ("middle", "ring"), FINGERS):
        result = projector.project(q_d, constrained)
        assert result.status is Status.CONVERGED, result.message
        assert_valid(allegro, result, q_d)
        assert np.abs(tip_distances(allegro, result.q, constrained) - 0.01).max() <= 1e-5
        assert result.residual_m == pytest.approx(np.abs(tip_distances(allegro, result.q, constrained) - 0.01).max(), abs=1e-12)


def test_other_distances_and_a_generic_hand(allegro: RobotHand, pincer: RobotHand, rng: np.random.Generator) -> None:  # noqa: F811
    for distance in (0.024, 0.05):
        result = ConstraintProjector(allegro, ConstraintConfig(distance_m=distance)).project(
            (allegro.lower_rad + allegro.upper_rad) / 2, ["ring"]
        )
        assert result.status is Status.CONVERGED
        assert abs(tip_distances(allegro, result.q, ["ring"])[0] - distance) <= 1e-5
    projector = ConstraintProjector(pincer)
    assert projector.fingers == ("index",)
    for _ in range(3):
        q_d = rng.uniform(pincer.lower_rad, pincer.upper_rad)
        result = projector.project(q_d, {"index"})
        assert result.status is Status.CONVERGED, result.message
        assert_valid(pincer, result, q_d)
        assert abs(tip_distances(pincer, result.q, ["index"])[0] - 0.01) <= 1e-5


# --------------------------------------------------------------------------------------- pass-through
def test_no_constraint_passes_q_d_through(allegro: RobotHand, projector: ConstraintProjector, rng: np.random.Generator) -> None:
    q_d = rng.uniform(allegro.lower_rad, allegro.upper_rad)
    for empty in ([], (), set(), frozenset()):
        result = projector.project(q_d, empty)
        assert result.status is Status.CONVERGED and result.n_evals == 0
        np.testing.assert_array_equal(result.q, q_d)
        assert result.cost == 0.0 and result.residual_m == 0.0 and result.message == ""
        assert result.q is not q_d
    outside = q_d.copy()
    outside[5] = allegro.upper_rad[5] + 0.1
    result = projector.project(outside, [])
    np.testing.assert_array_equal(result.q, allegro.clip(outside))
    assert result.cost == pytest.approx(0.01)


# ------------------------------------------------------------------------------------- infeasibility
def test_unreachable_distance_gives_the_closest_configuration(
    allegro: RobotHand, pinches: dict[str, np.ndarray], rng: np.random.Generator
) -> None:
    projector = ConstraintProjector(allegro, ConstraintConfig(distance_m=0.5))
    q_d = pinches["index"]
    result = projector.project(q_d, ["index"])
    assert result.status is Status.INFEASIBLE
    assert_valid(allegro, result, q_d)
    assert "index" in result.message and "short of d = 0.5 m" in result.message
    distance = tip_distances(allegro, result.q, ["index"])[0]
    assert result.residual_m == pytest.approx(0.5 - distance, abs=1e-12)
    # The distance is at its reachable maximum: nothing nearby in the joint limits gets farther apart.
    index = np.r_[np.arange(16)[allegro.fingers["index"]], np.arange(16)[allegro.fingers["thumb"]]]
    for scale in (0.01, 0.1):
        for _ in range(100):
            q = result.q.copy()
            q[index] += rng.uniform(-scale, scale, index.size)
            assert tip_distances(allegro, allegro.clip(q), ["index"])[0] <= distance + 1e-7
    # The next infeasible frame starts from there and says the same.
    again = projector.project(q_d + 0.01, ["index"])
    assert again.status is Status.INFEASIBLE
    assert again.residual_m == pytest.approx(result.residual_m, abs=1e-6)
    # Back to a reachable distance: converges again.
    assert ConstraintProjector(allegro).solve(again.q, ["index"], again.q).status is Status.CONVERGED


def test_fingers_held_apart_by_limits(tmp_path: Path, rng: np.random.Generator) -> None:
    (tmp_path / "pincer.urdf").write_text(TWO_FINGER_URDF)
    (tmp_path / "apart.yaml").write_text(TWO_FINGER_YAML + "limits: {a_base: [-0.5, -0.2], b_base: [-1.0, -0.3]}\n")
    hand = RobotHand.from_files(tmp_path / "pincer.urdf", tmp_path / "apart.yaml")
    projector = ConstraintProjector(hand)
    samples = rng.uniform(hand.lower_rad, hand.upper_rad, size=(4000, 4))
    nearest_sampled = min(tip_distances(hand, q, ["index"])[0] for q in samples)
    for _ in range(3):
        q_d = rng.uniform(hand.lower_rad, hand.upper_rad)
        result = projector.project(q_d, ["index"])
        assert result.status is Status.INFEASIBLE
        assert_valid(hand, result, q_d)
        assert "beyond d = 0.01 m" in result.message
        distance = tip_distances(hand, result.q, ["index"])[0]
        assert 0.01 + 1e-5 < distance <= nearest_sampled
        assert result.residual_m == pytest.approx(distance - 0.01, abs=1e-12)


# --------------------------------------------------------------------------------------- warm start
def test_toggling_constraints_while_warm(allegro: RobotHand, hkvm_sequence: np.ndarray) -> None:
    projector = ConstraintProjector(allegro)
    assert projector.previous_q is None
    schedule = [["index"]] * 20 + [["index", "middle"]] * 20 + [[]] * 5 + [["middle"]] * 20 + [["ring"]] * 10
    for q_d, constrained in zip(hkvm_sequence[100:], schedule, strict=False):
        warm = projector.previous_q
        expected = projector.solve(q_d, constrained, warm)
        result = projector.project(q_d, constrained)
        assert result.status is Status.CONVERGED, (constrained, result.message)
        assert result.residual_m <= 1e-5
        # project() is solve() from the previous q_c, and remembers its answer.
        np.testing.assert_array_equal(result.q, expected.q)
        np.testing.assert_array_equal(projector.previous_q, result.q)
    # One optimiser per set of fingers, reused whatever the order the names come in.
    assert set(projector._problems) == {frozenset(c) for c in schedule if c}
    projector.project(hkvm_sequence[0], ["middle", "index"])
    assert len(projector._problems) == 4


def test_reset_forgets_the_warm_start(allegro: RobotHand, pinches: dict[str, np.ndarray]) -> None:
    projector = ConstraintProjector(allegro)
    first = projector.project(pinches["ring"] + 0.05, ["ring"])
    projector.reset()
    assert projector.previous_q is None
    cold = ConstraintProjector(allegro).project(pinches["ring"] + 0.05, ["ring"])
    again = projector.project(pinches["ring"] + 0.05, ["ring"])
    np.testing.assert_array_equal(again.q, cold.q)
    np.testing.assert_array_equal(again.q, first.q)


# ---------------------------------------------------------------------------------- budgets, failures
def test_time_budget_and_evaluation_limit(allegro: RobotHand, pinches: dict[str, np.ndarray]) -> None:
    q_d = pinches["index"] + 0.3
    result = ConstraintProjector(allegro, ConstraintConfig(time_budget_ms=1e-6)).project(q_d, ["index"])
    assert result.status is Status.TIMEOUT and "time budget" in result.message
    assert_valid(allegro, result, q_d)
    result = ConstraintProjector(allegro, ConstraintConfig(max_evals=2)).project(allegro.clip(q_d), ["index", "ring"])
    # Two SLSQP evaluations cannot converge; the closest-feasible solve still reaches the constraints.
    assert result.status is Status.MAX_EVALS and "the constraints are met" in result.message
    assert result.residual_m <= ConstraintConfig().tolerance_m
    assert_valid(allegro, result, allegro.clip(q_d))


def test_non_finite_kinematics_hold_the_previous_output(
    allegro: RobotHand, pinches: dict[str, np.ndarray], monkeypatch: pytest.MonkeyPatch
) -> None:
    projector = ConstraintProjector(allegro)
    good = projector.project(pinches["middle"], ["middle"])
    assert good.status is Status.CONVERGED

    def broken(q: np.ndarray, positions: np.ndarray, jacobians: np.ndarray, axes: object = None) -> None:
        positions[:] = np.nan
        jacobians[:] = np.nan

    monkeypatch.setattr(allegro, "keypoint_kinematics_into", broken)
    result = projector.project(pinches["middle"] + 0.1, ["middle"])
    assert result.status is Status.HELD and "previous q_c held" in result.message
    np.testing.assert_array_equal(result.q, good.q)
    np.testing.assert_array_equal(projector.previous_q, good.q)


# ---------------------------------------------------------------------------------------------- errors
def test_bad_names_and_inputs(allegro: RobotHand, projector: ConstraintProjector) -> None:
    q = (allegro.lower_rad + allegro.upper_rad) / 2
    with pytest.raises(UnknownNameError, match="unknown constrained finger 'pinky'; known: index, middle, ring"):
        projector.project(q, ["index", "pinky"])
    with pytest.raises(ConfigError, match="thumb"):
        projector.project(q, ["thumb"])
    with pytest.raises(ConfigError, match="collection of names"):
        projector.project(q, "index")
    for bad in (np.nan, np.inf, -np.inf):
        q_bad = q.copy()
        q_bad[13] = bad
        with pytest.raises(InvalidInputError, match=r"joint_13\.0"):
            projector.project(q_bad, ["index"])
        with pytest.raises(InvalidInputError):
            projector.project(q_bad, [])
    with pytest.raises(InvalidInputError, match="shape"):
        projector.project(q[:4], ["index"])


@pytest.mark.parametrize(
    "changes",
    [
        {"distance_m": 0.0},
        {"distance_m": np.nan},
        {"tolerance_m": -1.0},
        {"max_evals": 0},
        {"ftol_rel": -1.0},
        {"time_budget_ms": 0},
    ],
)
def test_bad_config(changes: dict) -> None:
    with pytest.raises(ConfigError):
        ConstraintConfig(**changes)


def test_a_hand_without_a_thumb_is_refused(tmp_path: Path) -> None:
    (tmp_path / "pincer.urdf").write_text(TWO_FINGER_URDF)
    (tmp_path / "nothumb.yaml").write_text(
        TWO_FINGER_YAML.replace("{thumb:", "{pinky:").replace("finger: thumb", "finger: pinky")
    )
    with pytest.raises(ConfigError, match="no finger 'thumb'"):
        ConstraintProjector(RobotHand.from_files(tmp_path / "pincer.urdf", tmp_path / "nothumb.yaml"))
