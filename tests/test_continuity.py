"""Continuity and tracking-loss recovery of the vector-matching retargeters (on by default in HKVM, off in
preset hkvm_plain and in DexPilot).

Real kinematics and solvers throughout: the Allegro hand, the default human model at the shipped
calibration poses, projected Newton.
"""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from respilot.calibration.poses import load_pose_library
from respilot.config.load import load_config
from respilot.config.vector_matching import Continuity, HKVMConfig, Recovery
from respilot.errors import ConfigError, InvalidInputError
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.retarget.hkvm import HKVMRetargeter
from respilot.retarget.vector_matching.continuity import smoothstep

INDEX_ABDUCTION = 0


@pytest.fixture(scope="module")
def hand() -> RobotHand:
    return RobotHand.load()


@pytest.fixture(scope="module")
def spread_frame() -> HandFrame:
    """The ``spread`` calibration pose on the default human model: its index abduction has a mirrored optimum."""
    config = load_config("hkvm", expect=HKVMConfig)
    human = HumanHand(config.human_hand.length_m, config.human_hand.breadth_m)
    angles = next(p.human_angles_rad for p in load_pose_library().poses if p.id == "spread")
    return HandFrame(0.0, angles, human.keypoints(angles))


def _at(frame: HandFrame, t_s: float) -> HandFrame:
    return HandFrame(t_s, frame.glove_angles_rad, frame.keypoints_palm_m)


def _wrong_basin(hand: RobotHand, frame: HandFrame) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The optimum, the mirrored-abduction local optimum and their eq.-1 costs."""
    plain = HKVMRetargeter(hand, load_config("hkvm_plain", expect=HKVMConfig))
    best = plain.retarget(frame)
    mirrored = best.q.copy()
    mirrored[INDEX_ABDUCTION] = -mirrored[INDEX_ABDUCTION]
    trapped = plain.solve_from(frame, mirrored)
    return best.q, trapped.q, best.cost, trapped.cost


def test_plain_warm_start_stays_in_the_wrong_basin(hand: RobotHand, spread_frame: HandFrame) -> None:
    best_q, trapped_q, best_cost, trapped_cost = _wrong_basin(hand, spread_frame)
    assert np.abs(trapped_q - best_q).max() > 0.9  # the abduction at the other limit
    assert trapped_cost > 1.1 * best_cost
    plain = HKVMRetargeter(hand, load_config("hkvm_plain", expect=HKVMConfig))
    plain.retarget(spread_frame)
    plain.restart_at(trapped_q)
    for k in range(30):
        result = plain.retarget(_at(spread_frame, 0.01 * (k + 1)))
    assert np.abs(result.q - trapped_q).max() < 1e-6  # without recovery it never leaves


@pytest.mark.parametrize("continuity", [None, Continuity()])
def test_recovery_leaves_the_wrong_basin_smoothly_within_100_ms(
    hand: RobotHand, spread_frame: HandFrame, continuity: Continuity | None
) -> None:
    best_q, trapped_q, best_cost, _ = _wrong_basin(hand, spread_frame)
    config = msgspec.structs.replace(
        load_config("hkvm", expect=HKVMConfig), continuity=continuity, recovery=Recovery(margin_rel=0.05)
    )
    retargeter = HKVMRetargeter(hand, config)
    retargeter.retarget(spread_frame)
    retargeter.restart_at(trapped_q)
    assert retargeter.recovery is not None
    retargeter.recovery.reset()
    outputs, costs = [trapped_q], []
    for k in range(40):  # 100 Hz
        result = retargeter.retarget(_at(spread_frame, 0.01 * (k + 1)))
        outputs.append(result.q)
        costs.append(result.cost)
    q = np.array(outputs)
    steps = np.abs(np.diff(q, axis=0)).max(axis=1)
    assert retargeter.recovery.triggers == 1
    arrived = int(np.flatnonzero(np.abs(q - best_q).max(axis=1) < 1e-3)[0])
    started = int(np.flatnonzero(steps > 1e-6)[0])
    assert arrived - started <= 10  # 100 ms at 100 Hz
    assert steps.max() < 0.25  # smoothstep over 10 frames: at most 1.5 / 10 of the 0.94 rad crossing
    assert costs[-1] == pytest.approx(best_cost, rel=1e-6)
    assert np.all(np.abs(q[arrived:] - best_q).max(axis=1) < 1e-3)  # and it stays


def test_recovery_blend_ends_by_frame_count_when_timestamps_stall(hand: RobotHand, spread_frame: HandFrame) -> None:
    best_q, trapped_q, _, _ = _wrong_basin(hand, spread_frame)
    config = msgspec.structs.replace(load_config("hkvm", expect=HKVMConfig), recovery=Recovery(margin_rel=0.05))
    retargeter = HKVMRetargeter(hand, config)
    retargeter.retarget(spread_frame)
    retargeter.restart_at(trapped_q)
    assert retargeter.recovery is not None
    retargeter.recovery.reset()
    q = np.array([retargeter.retarget(spread_frame).q for _ in range(12)])  # every frame at t = 0
    assert np.abs(q[-1] - best_q).max() < 1e-3


def test_recovery_does_not_trigger_in_the_best_basin(hand: RobotHand, spread_frame: HandFrame) -> None:
    config = msgspec.structs.replace(load_config("hkvm", expect=HKVMConfig), recovery=Recovery())
    retargeter = HKVMRetargeter(hand, config)
    first = retargeter.retarget(spread_frame)
    for k in range(25):
        result = retargeter.retarget(_at(spread_frame, 0.01 * (k + 1)))
    assert retargeter.recovery is not None
    assert retargeter.recovery.checks >= 2 and retargeter.recovery.triggers == 0
    assert np.abs(result.q - first.q).max() < 1e-6


def test_temporal_term_bounds_the_step_when_a_basin_vanishes(hand: RobotHand, spread_frame: HandFrame) -> None:
    """From the mirrored abduction at a pose where that basin does not exist, the plain solve jumps in one
    frame; with the temporal term it slides over several frames, each step below 0.5 rad."""
    best_q, _, _, _ = _wrong_basin(hand, spread_frame)
    start = best_q.copy()
    start[INDEX_ABDUCTION] = -start[INDEX_ABDUCTION]
    start[INDEX_ABDUCTION + 1] += 0.3  # off the mirrored minimum, on the slope toward the optimum
    plain = HKVMRetargeter(hand, load_config("hkvm_plain", expect=HKVMConfig))
    smooth_config = msgspec.structs.replace(load_config("hkvm_plain", expect=HKVMConfig), continuity=Continuity())
    smooth = HKVMRetargeter(hand, smooth_config)
    plain_step = np.abs(plain.solve_from(spread_frame, start).q - start).max()
    q, steps = start, []
    for _ in range(5):
        nxt = smooth.solve_from(spread_frame, q).q
        steps.append(np.abs(nxt - q).max())
        q = nxt
    assert max(steps) < 0.5
    assert max(steps) < plain_step


def test_defaults_are_on_for_hkvm_only_and_the_temporal_cost_is_reported_without_the_term(
    hand: RobotHand, spread_frame: HandFrame
) -> None:
    config = load_config("hkvm", expect=HKVMConfig)
    assert config.continuity == Continuity() and config.recovery == Recovery()
    assert config == msgspec.structs.replace(HKVMConfig(), hand=config.hand)  # the preset spells out the defaults
    for plain in ("hkvm_plain", "hkvm_paper", "dexpilot"):
        assert load_config(plain).continuity is None and load_config(plain).recovery is None
    smooth = HKVMRetargeter(hand, msgspec.structs.replace(config, recovery=None))
    result = smooth.retarget(spread_frame)
    result = smooth.retarget(_at(spread_frame, 0.01))
    smooth.objective.set_temporal(0.0)
    assert result.cost == pytest.approx(smooth.objective.value(result.q), rel=1e-12)


def test_smoothstep_and_bad_settings() -> None:
    assert smoothstep(-1.0) == 0.0 and smoothstep(0.5) == 0.5 and smoothstep(2.0) == 1.0
    from respilot.config.load import convert_config

    with pytest.raises(ConfigError, match="margin_rel"):
        convert_config({"method": "hkvm", "recovery": {"margin_rel": 1.5}})
    with pytest.raises(ConfigError, match="weight"):
        convert_config({"method": "hkvm", "continuity": {"weight": -1.0}})


def test_anchors_blend_a_recovering_base_instead_of_restarting_it(hand: RobotHand, spread_frame: HandFrame) -> None:
    from respilot.config.learned import AnchorOptions
    from respilot.retarget.anchors import AnchorCheck, BasinAnchors

    best_q, trapped_q, _, _ = _wrong_basin(hand, spread_frame)
    assert spread_frame.glove_angles_rad is not None
    angles = spread_frame.glove_angles_rad
    check = AnchorCheck(BasinAnchors(angles[None, :], best_q[None, :]), AnchorOptions())
    config = msgspec.structs.replace(load_config("hkvm", expect=HKVMConfig), recovery=Recovery(margin_rel=0.5))  # never by itself
    base = HKVMRetargeter(hand, config)
    base.retarget(spread_frame)
    base.restart_at(trapped_q)
    outputs = [trapped_q]
    for k in range(15):
        frame = _at(spread_frame, 0.01 * (k + 1))
        outputs.append(check.apply(base, frame, angles, base.retarget(frame)).q)
    q = np.array(outputs)
    assert check.switches == 1
    assert base.recovery is not None and base.recovery.fresh_triggers == 0 and base.recovery.triggers == 1
    assert np.abs(np.diff(q, axis=0)).max() < 0.25  # no restart step
    assert np.abs(q[-1] - best_q).max() < 1e-3  # in the labelled basin after the blend


def test_continuity_evaluation_on_a_short_sweep(hand: RobotHand) -> None:
    from respilot.evaluation.continuity import evaluate_continuity
    from respilot.evaluation.fidelity import FidelitySequence, operator_sequence
    from respilot.evaluation.operators import paper_operators

    sweep = operator_sequence(paper_operators(seed=0)[0], hand, passes=1, calibrate=False)
    short = FidelitySequence(sweep.name, sweep.frames[:200])
    results = evaluate_continuity([short], hand, ("hkvm_plain", "hkvm"))
    plain, smooth = results["hkvm_plain"], results["hkvm"]
    assert plain["frames"] == smooth["frames"] == 200
    assert plain["flips"] >= 1  # the sweep's first frames flip an abduction (t = 0.12 s)
    assert smooth["flips"] == 0 and smooth["largest_step_rad"] < 0.5
    assert smooth["checks"] >= 19  # every 10 frames
    assert plain["excess"]["median"] == pytest.approx(0.0, abs=1e-9)
    assert 0.0 <= smooth["excess"]["median"] < 1e-3
    with pytest.raises(InvalidInputError, match="vector-matching"):
        evaluate_continuity([short], hand, ("ik",))


def test_calibrations_do_not_depend_on_continuity_and_still_apply(hand: RobotHand) -> None:
    """Labels are eq. 1's basins: a calibration fitted against the plain base labels the poses as one fitted against
    the default base, and a residual fitted before the base had continuity applies to the default base."""
    from respilot.calibration.fit import calibrate
    from respilot.calibration.operator import SyntheticOperator
    from respilot.config.learned import ResGPConfig
    from respilot.factory import build_retargeter
    from respilot.retarget.residual import ResidualRetargeter

    library = load_pose_library(hand=hand)
    samples = SyntheticOperator().calibrate(library)
    default = load_config("resgp", expect=ResGPConfig)
    plain = msgspec.structs.replace(default, base=load_config("hkvm_plain", expect=HKVMConfig))
    fitted = {
        name: calibrate(samples, hand, library, operator={"name": name}, settings=settings, direct_gp=False)
        for name, settings in (("default", default), ("plain", plain))
    }
    np.testing.assert_array_equal(fitted["default"].base_q_rad, fitted["plain"].base_q_rad)
    retargeter = build_retargeter("resgp", hand, calibration=fitted["plain"], preset="resgp")  # not refused
    assert isinstance(retargeter, ResidualRetargeter)
    assert retargeter.base.config.continuity == Continuity()  # type: ignore[attr-defined]
