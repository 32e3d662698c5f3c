"""The projection's opt-in self-collision stage: crossed fingers, a finger in the palm, the pinch exemption,
the untouched open hand and the distance gradients (real Pinocchio, coal and NLopt on the Allegro hand)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from respilot.constraints import ConstraintConfig, ConstraintProjector
from respilot.errors import ConfigError, InvalidInputError
from respilot.hands.robot import RobotHand
from respilot.optim.report import Status

MARGIN_M = 0.001
TOLERANCE_M = 1e-5


@pytest.fixture(scope="module")
def hand() -> RobotHand:
    return RobotHand.load()


@pytest.fixture(scope="module")
def safe(hand: RobotHand) -> ConstraintProjector:
    return ConstraintProjector(hand, ConstraintConfig(self_collision_margin_m=MARGIN_M))


@pytest.fixture(scope="module")
def plain(hand: RobotHand) -> ConstraintProjector:
    return ConstraintProjector(hand)


def closest_pair(projector: ConstraintProjector, q: np.ndarray, constrained: tuple[str, ...] = ()) -> tuple[float, str, str]:
    """The checked pair with the least slack (distance less its required clearance) [m], and its proxies."""
    separation = projector.separation
    assert separation is not None
    pairs = separation.checked_pairs(constrained)
    slack = separation.distances_m(q, pairs) - separation.pair_margins_m[pairs]
    k = int(np.argmin(slack))
    a, b = separation.pairs[pairs[k]]
    return float(slack[k]), separation.proxies.names[a], separation.proxies.names[b]


def configuration(hand: RobotHand, **fingers: list[float]) -> np.ndarray:
    q = np.zeros(hand.n_joints)
    q[hand.fingers["thumb"]] = [0.3, 0.0, 0.0, 0.0]
    for finger, angles in fingers.items():
        q[hand.fingers[finger]] = angles
    return hand.clip(q)


def test_off_by_default(hand: RobotHand, plain: ConstraintProjector) -> None:
    assert ConstraintConfig().self_collision_margin_m is None
    assert plain.separation is None


def test_bad_margin_is_refused() -> None:
    for margin in (-0.001, float("nan"), 0.5):
        with pytest.raises(ConfigError, match="self_collision_margin_m"):
            ConstraintConfig(self_collision_margin_m=margin)


def test_crossed_fingers_are_separated_to_the_margin(hand: RobotHand, safe: ConstraintProjector) -> None:
    # Index abducted fully towards the middle finger and the middle towards the index: their distal links overlap.
    q_d = configuration(hand, index=[-0.47, 0.3, 0.0, 0.0], middle=[0.47, 0.3, 0.0, 0.0])
    depth_m, first, second = closest_pair(safe, q_d)
    assert depth_m < -0.005 and {first, second} == {"link_3.0_0", "link_7.0_0"}
    result = safe.solve(q_d, ())
    assert result.status is Status.CONVERGED
    assert result.separated_pairs >= 1
    slack_m, _, _ = closest_pair(safe, result.q)
    assert slack_m == pytest.approx(0.0, abs=2 * TOLERANCE_M)  # on the margin: no further than needed
    moved = np.flatnonzero(result.q != q_d)
    assert set(moved) <= set(np.r_[np.arange(16)[hand.fingers["index"]], np.arange(16)[hand.fingers["middle"]]])
    assert (result.q >= hand.lower_rad).all() and (result.q <= hand.upper_rad).all()


def test_finger_driven_into_the_palm_comes_out(hand: RobotHand, safe: ConstraintProjector) -> None:
    q_d = configuration(hand, thumb=[1.396, 1.163, 1.6, 1.7])
    depth_m, first, second = closest_pair(safe, q_d)
    assert depth_m < -0.01 and {first, second} == {"base_link_0", "link_15.0_tip_0"}
    result = safe.solve(q_d, ())
    slack_m, _, _ = closest_pair(safe, result.q)
    assert slack_m >= -TOLERANCE_M
    others = np.setdiff1d(np.arange(hand.n_joints), np.arange(hand.n_joints)[hand.fingers["thumb"]])
    np.testing.assert_array_equal(result.q[others], q_d[others])


def test_pinch_pair_is_exempt(hand: RobotHand, safe: ConstraintProjector, plain: ConstraintProjector) -> None:
    # A thumb-index pinch: d = 1 cm between the tip keypoints squeezes the 12 mm tip spheres into each other.
    q_d = configuration(hand, index=[0.0, 0.9, 0.6, 0.4], thumb=[1.2, 0.6, 0.3, 0.6])
    expected = plain.solve(q_d, ("index",))
    result = safe.solve(q_d, ("index",))
    assert result.status is Status.CONVERGED and result.residual_m <= TOLERANCE_M
    np.testing.assert_array_equal(result.q, expected.q)
    assert result.separated_pairs == 0
    separation = safe.separation
    assert separation is not None
    everything = separation.checked_pairs(())
    assert len(separation.checked_pairs(("index",))) < len(everything)
    assert separation.distances_m(result.q, everything).min() < -0.01  # the tips interpenetrate, as intended


def test_unconstrained_fingertips_may_touch_but_not_squeeze(hand: RobotHand, safe: ConstraintProjector) -> None:
    # The thumb pressed onto the index tip without a constraint: driven to touching (clearance 0), not to the margin.
    separation = safe.separation
    assert separation is not None
    q_d = configuration(hand, index=[0.0, 0.9, 0.6, 0.4], thumb=[1.2, 0.6, 0.3, 0.6])
    pinched = safe.solve(q_d, ("index",)).q  # tips 1 cm apart: the spheres overlap by 14 mm
    result = safe.solve(pinched, ())
    assert result.separated_pairs >= 1
    tips = hand.keypoint_positions(result.q)[[hand.fingertips["index"], hand.fingertips["thumb"]]]
    assert np.linalg.norm(tips[0] - tips[1]) == pytest.approx(0.024, abs=0.002)  # two 12 mm spheres touching
    assert closest_pair(safe, result.q)[0] >= -TOLERANCE_M


def test_pinch_is_kept_while_a_neighbour_is_pushed_away(hand: RobotHand, safe: ConstraintProjector) -> None:
    q_d = configuration(hand, index=[0.0, 0.9, 0.6, 0.4], middle=[0.47, 0.9, 0.6, 0.4], thumb=[1.2, 0.6, 0.3, 0.6])
    result = safe.solve(q_d, ("index",))
    assert result.separated_pairs >= 1
    assert result.residual_m <= TOLERANCE_M
    slack_m, _, _ = closest_pair(safe, result.q, ("index",))
    assert slack_m >= -2 * TOLERANCE_M


def test_open_hand_is_untouched(hand: RobotHand, safe: ConstraintProjector, plain: ConstraintProjector) -> None:
    rng = np.random.default_rng(3)
    poses = [np.zeros(hand.n_joints), configuration(hand)]
    poses += [configuration(hand, index=list(a), middle=list(b)) for a, b in rng.uniform(-0.1, 0.4, size=(3, 2, 4))]
    for q_d in poses:
        assert closest_pair(safe, q_d)[0] > 0.0
        for fingers in ((), ("middle",)):
            ours, theirs = safe.solve(q_d, fingers), plain.solve(q_d, fingers)
            np.testing.assert_array_equal(ours.q, theirs.q)
            assert ours.separated_pairs == 0 and ours.status is theirs.status


def test_distance_gradient_matches_finite_differences(hand: RobotHand, safe: ConstraintProjector) -> None:
    separation = safe.separation
    assert separation is not None
    pairs = separation.checked_pairs(())
    q = configuration(hand, index=[-0.3, 0.5, 0.4, 0.2], middle=[0.3, 0.4, 0.5, 0.3], ring=[0.2, 1.2, 1.0, 0.8])
    q[hand.fingers["thumb"]] = [0.9, 0.4, 0.5, 0.4]
    values, gradients = separation.distance_gradients(q, pairs)
    near = np.flatnonzero(values < 0.02)
    assert near.size >= 5 and (values[near] < 0).any()
    step = 1e-6
    numeric = np.zeros((near.size, hand.n_joints))
    chosen = [pairs[i] for i in near]
    for j in range(hand.n_joints):
        e = np.zeros(hand.n_joints)
        e[j] = step
        numeric[:, j] = (separation.distances_m(q + e, chosen) - separation.distances_m(q - e, chosen)) / (2 * step)
    np.testing.assert_allclose(gradients[near], numeric, atol=1e-6)
    assert np.abs(gradients[near]).max() > 0.01


def test_hkvm_on_a_sweep_has_no_self_collision_with_the_stage(hand: RobotHand) -> None:
    # Every 20th frame of a synthetic operator's workspace sweep, HKVM without and with the stage, scored by
    # the fidelity evaluation's collision check.
    from respilot.evaluation.fidelity import operator_sequence, run_pipeline
    from respilot.evaluation.operators import paper_operators
    from respilot.factory import build_pipeline, build_retargeter
    from respilot.hands.collision import SelfCollisionModel

    frames = operator_sequence(paper_operators(seed=0)[0], hand, passes=1, calibrate=False).frames[::20]
    collision = SelfCollisionModel(hand)
    retargeter = build_retargeter("hkvm", hand)
    plain = run_pipeline(build_pipeline(retargeter), frames, collision)
    safe = run_pipeline(
        build_pipeline(retargeter, constraint=ConstraintConfig(self_collision_margin_m=MARGIN_M)), frames, collision
    )
    colliding = sum(bool(contacts) for contacts in plain.collisions)
    assert colliding >= len(frames) // 10
    assert sum(bool(contacts) for contacts in safe.collisions) == 0
    assert sum(safe.separated) >= colliding and not any(plain.separated)
    assert plain.held_frames == safe.held_frames == 0


def test_keep_clear_separates_any_configuration(hand: RobotHand, safe: ConstraintProjector, plain: ConstraintProjector) -> None:
    crossed = configuration(hand, index=[-0.47, 0.3, 0.0, 0.0], middle=[0.47, 0.3, 0.0, 0.0])
    cleared = safe.keep_clear(crossed, ())
    assert closest_pair(safe, cleared)[0] >= -TOLERANCE_M
    np.testing.assert_array_equal(plain.keep_clear(crossed, ()), crossed)  # the stage off: q as it is
    open_hand = configuration(hand)
    np.testing.assert_array_equal(safe.keep_clear(open_hand, ("index",)), open_hand)


def test_keep_clear_refuses_a_bad_configuration(hand: RobotHand, safe: ConstraintProjector) -> None:
    q = configuration(hand)
    q[5] = np.nan
    with pytest.raises(InvalidInputError, match="joint_5.0"):
        safe.keep_clear(q, ())
    with pytest.raises(InvalidInputError, match="shape"):
        safe.keep_clear(np.zeros(3), ())


def test_fingers_pinching_together_may_meet_at_the_tips_only() -> None:
    from respilot.hands.collision import pinch_exempt

    assert pinch_exempt(True, "thumb", "index", {"index"})  # the pinch itself
    assert pinch_exempt(True, "index", "middle", {"index", "middle"})  # two fingers pinching the thumb together
    assert not pinch_exempt(True, "index", "middle", {"index"})  # a pinching finger and a free neighbour
    assert not pinch_exempt(True, "thumb", "middle", {"index"})
    assert not pinch_exempt(False, "index", "middle", {"index", "middle"})  # their other links: never


def test_a_collision_is_resolved_the_way_it_was_last_frame(hand: RobotHand) -> None:
    """The proximal term: from a previous q_c the answer moves part of the way each frame, every answer clear, and
    settles where the stage's own problem is stationary (a local optimum of ||q - q_d||^2 while clear), so a tie
    between two ways out cannot become a step."""
    projector = ConstraintProjector(hand, ConstraintConfig(self_collision_margin_m=0.001))
    q_d = configuration(hand, index=[-0.47, 0.3, 0.0, 0.0], middle=[0.47, 0.3, 0.0, 0.0])
    stateless = projector.solve(q_d, ()).q
    projector.project(configuration(hand), ())  # the open hand first: the previous q_c
    answers = []
    for _ in range(12):
        result = projector.project(q_d, ())
        assert closest_pair(projector, result.q)[0] >= -2 * TOLERANCE_M  # clear every frame
        answers.append(result.q)
    steps = [float(np.abs(b - a).max()) for a, b in itertools.pairwise(answers)]
    assert float(np.abs(answers[0] - configuration(hand)).max()) < float(np.abs(stateless - configuration(hand)).max())
    assert steps[0] > 0.05 and steps[-1] < 1e-3  # it moves on, and settles
    settled = answers[-1]
    # where it settled is as good a way out as the stateless one (the same problem, another local optimum)
    assert float((settled - q_d) @ (settled - q_d)) <= 1.5 * float((stateless - q_d) @ (stateless - q_d))


def test_a_finger_that_joins_a_pinch_is_held_where_its_tip_touches_the_thumbs(
    hand: RobotHand, safe: ConstraintProjector, plain: ConstraintProjector
) -> None:
    # Index and middle both constrained: at d = 1 cm each their tips have no room beside each other.
    q_d = configuration(hand, index=[0.0, 0.9, 0.6, 0.4], middle=[0.0, 0.9, 0.6, 0.4], thumb=[1.2, 0.6, 0.3, 0.6])
    assert dict(safe.grasp_distances_m) == {"index": 0.024, "middle": 0.024, "ring": 0.024}  # two 12 mm fingertip spheres
    assert dict(plain.grasp_distances_m) == {}  # the paper's projection: every finger at d, tips overlapping as they may
    both = ("index", "middle")
    crowded = safe.solve(q_d, both)
    assert "no clear configuration keeps the fingertip constraints" in crowded.message
    assert closest_pair(safe, crowded.q, both)[0] < -0.005  # the links interpenetrate: the tip solve is kept
    joined = safe.solve(q_d, both, distances_m={"middle": safe.grasp_distances_m["middle"]})
    assert joined.status is Status.CONVERGED and joined.residual_m <= TOLERANCE_M
    tips = hand.keypoint_positions(joined.q)[[hand.fingertips[f] for f in ("thumb", *both)]]
    gaps = np.linalg.norm(tips[1:] - tips[0], axis=1)
    np.testing.assert_allclose(gaps, [0.010, 0.024], atol=TOLERANCE_M)  # the pinch at d, the joined finger touching
    assert closest_pair(safe, joined.q, both)[0] >= -TOLERANCE_M  # and every checked pair clear
    np.testing.assert_allclose(safe.residuals(joined.q, both, {"middle": 0.024}), 0.0, atol=TOLERANCE_M)
    assert safe.residuals(joined.q, both)[1] == pytest.approx(0.014, abs=TOLERANCE_M)  # against d: 14 mm beyond it
    with pytest.raises(InvalidInputError, match="middle"):
        safe.solve(q_d, both, distances_m={"middle": -0.01})


def test_without_intent_the_end_of_a_detour_is_faded(hand: RobotHand) -> None:
    from respilot.evaluation.operators import paper_operators
    from respilot.evaluation.sweep import workspace_sweep
    from respilot.factory import build_pipeline, build_retargeter
    from respilot.frames import HandFrame

    profile = paper_operators()[0]
    t_s, angles = workspace_sweep(profile, passes=1)
    keypoints = profile.operator.hand.keypoints(angles[:200])
    pipeline = build_pipeline(build_retargeter("hkvm", hand), constraint=ConstraintConfig(self_collision_margin_m=MARGIN_M))
    separation = pipeline.projector.separation
    assert separation is not None and pipeline.intent is None
    offsets, solved = [], []
    for k in range(200):
        result = pipeline.compute_desired_q(HandFrame(float(t_s[k]), angles[k], keypoints[k]))
        offsets.append(float(np.abs(result.q_c - result.q_d).max()))
        solved.append(separation.last_solved)
    end = next(k for k in range(1, 200) if solved[k - 1] and not any(solved[k : k + 5]))  # a detour ends at frame k
    held = offsets[end - 1]
    assert held > 0.05  # the stage held a finger aside ...
    # ... and the command comes back over four frames (a quarter each) instead of jumping to q_d
    np.testing.assert_allclose(offsets[end : end + 4], [0.75 * held, 0.5 * held, 0.25 * held, 0.0], atol=0.01)
