"""A residual on any base: Res-GP reproduces its calibration poses however they are reached (anchored basins),
the residual composes as the paper's Algorithm 2 says, and it works on DexPilot and IK bases too."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from respilot.calibration.fit import calibrate
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import PoseLibrary, load_pose_library
from respilot.config import AnchorOptions, IKConfig, ResGPConfig, load_config
from respilot.errors import ConfigError
from respilot.evaluation.operators import paper_operators
from respilot.factory import build_retargeter
from respilot.frames import HandFrame
from respilot.gp.representation import angles_from_rows, rows_from_angles
from respilot.hands.human_poses import FIST, OPEN, min_jerk_path
from respilot.hands.robot import RobotHand
from respilot.retarget.anchors import BasinAnchors
from respilot.retarget.dexpilot import DexPilotRetargeter
from respilot.retarget.hkvm import HKVMRetargeter
from respilot.retarget.ik import IKRetargeter
from respilot.retarget.residual import ResidualRetargeter

PATH_FRAMES = 100  # 1 s at 100 Hz


@pytest.fixture(scope="module")
def library(allegro: RobotHand) -> PoseLibrary:
    return load_pose_library(hand=allegro)


@pytest.fixture(scope="module")
def operator() -> SyntheticOperator:
    return SyntheticOperator()  # the default synthetic operator: 19 cm hand, seed 0


@pytest.fixture(scope="module")
def calibration(allegro: RobotHand, library: PoseLibrary, operator: SyntheticOperator) -> Calibration:
    return calibrate(operator.calibrate(library), allegro, library, operator={"name": "default"}, direct_gp=False)


def reach(
    retargeter: ResidualRetargeter, operator: SyntheticOperator, target: np.ndarray, start: np.ndarray | None
) -> np.ndarray:
    """Res-GP's output at ``target`` (glove angles) after a cold start there, or after a minimum-jerk path from ``start``."""
    retargeter.reset()
    path = [target] if start is None else list(min_jerk_path(start, target, PATH_FRAMES))
    for k, angles in enumerate(path):
        q = retargeter.retarget(HandFrame(0.01 * k, angles, operator.hand.keypoints(angles))).q
    return q


def pose_errors(
    retargeter: ResidualRetargeter, operator: SyntheticOperator, calibration: Calibration, hand: RobotHand
) -> dict[str, dict[str, float]]:
    """Per start (cold, from the operator's open hand, from their fist): per pose, the worst active-finger joint error."""
    starts = {"cold": None, "open": operator.personal(OPEN), "fist": operator.personal(FIST)}
    errors: dict[str, dict[str, float]] = {name: {} for name in starts}
    for sample in calibration.samples:
        for name, start in starts.items():
            q = reach(retargeter, operator, sample.glove_angles_rad, start)
            errors[name][sample.pose_id] = max(
                float(np.abs(q[hand.fingers[f]] - sample.robot_q_rad[hand.fingers[f]]).max()) for f in sample.active_fingers
            )
    return errors


def test_res_gp_reproduces_every_pose_from_a_cold_start_and_along_paths(
    allegro: RobotHand, operator: SyntheticOperator, calibration: Calibration
) -> None:
    errors = pose_errors(build_retargeter("resgp", allegro, calibration=calibration), operator, calibration, allegro)
    for start, per_pose in errors.items():
        worst = max(per_pose, key=per_pose.__getitem__)
        assert per_pose[worst] < 0.05, f"from {start}: {worst} is {per_pose[worst]:.3f} rad off"


def test_without_anchors_a_path_can_end_in_the_other_basin(
    allegro: RobotHand, operator: SyntheticOperator, calibration: Calibration
) -> None:
    unanchored = msgspec.structs.replace(calibration.settings, anchors=None)
    retargeter = build_retargeter(unanchored, allegro, calibration=_with(calibration, unanchored))
    errors = pose_errors(retargeter, operator, calibration, allegro)  # type: ignore[arg-type]
    assert max(errors["cold"].values()) < 0.05  # a cold start lands where the poses were labelled ...
    assert max(errors["fist"].values()) > 0.3  # ... a motion from a fist into 'flat' does not (a twist at its other limit)


def _with(calibration: Calibration, settings: ResGPConfig) -> Calibration:
    import dataclasses

    return dataclasses.replace(calibration, settings=settings)


@pytest.mark.parametrize("index", range(5))
def test_anchoring_makes_the_output_at_a_pose_independent_of_the_path(
    allegro: RobotHand, library: PoseLibrary, index: int
) -> None:
    """For every paper-sized operator, however well their GPs fit: the output at each pose is the same whichever
    way it is reached."""
    operator = paper_operators()[index].operator
    calibration = calibrate(operator.calibrate(library), allegro, library, operator={"name": "p"}, direct_gp=False)
    retargeter = build_retargeter("resgp", allegro, calibration=calibration)
    for sample in calibration.samples[::3]:
        ends = [
            reach(retargeter, operator, sample.glove_angles_rad, start)
            for start in (None, operator.personal(OPEN), operator.personal(FIST))
        ]
        spread = max(float(np.abs(end - ends[0]).max()) for end in ends)
        assert spread < 0.01, f"{operator.name} {sample.pose_id}: the three ends differ by {spread:.3f} rad"


def test_the_residual_composes_as_algorithm_two(allegro: RobotHand, calibration: Calibration) -> None:
    retargeter = build_retargeter("resgp", allegro, calibration=calibration)
    assert isinstance(retargeter, ResidualRetargeter) and isinstance(retargeter.base, HKVMRetargeter)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q_base = allegro.clip(rng.uniform(allegro.lower_rad, allegro.upper_rad))
        angles = calibration.samples[int(rng.integers(24))].glove_angles_rad + rng.normal(scale=0.05, size=20)
        rows = retargeter.residual.finger_rows(retargeter.residual.predict(angles))
        expected = q_base.copy()
        for finger, finger_rows in rows.items():
            joints = allegro.fingers[finger]
            expected[joints] = angles_from_rows(rows_from_angles(q_base[joints]) + finger_rows)  # a(V(q_o*[f]) + xi_f*)
        np.testing.assert_allclose(retargeter.compose(q_base, angles), expected, atol=1e-12)


def test_the_gp_residual_on_dexpilot(allegro: RobotHand, library: PoseLibrary, operator: SyntheticOperator) -> None:
    settings = load_config("resgp_dexpilot", expect=ResGPConfig)
    calibration = calibrate(
        operator.calibrate(library), allegro, library, operator={"name": "d"}, settings=settings, direct_gp=False
    )
    retargeter = build_retargeter("resgp", allegro, calibration=calibration)
    assert isinstance(retargeter, ResidualRetargeter) and isinstance(retargeter.base, DexPilotRetargeter)
    dexpilot = DexPilotRetargeter(allegro, load_config("dexpilot"))
    improved = 0
    for sample in calibration.samples:
        retargeter.reset()
        dexpilot.reset()
        q, q_base = retargeter.retarget(sample.frame()).q, dexpilot.retarget(sample.frame()).q
        for finger in sample.active_fingers:
            joints = allegro.fingers[finger]
            error = float(np.abs(q[joints] - sample.robot_q_rad[joints]).max())
            assert error < 0.05, f"{sample.pose_id} {finger}: {error:.3f} rad"
            improved += float(np.abs(q_base[joints] - sample.robot_q_rad[joints]).max()) > 0.2
    assert improved >= 10  # DexPilot alone misses many poses by more than 0.2 rad; the residual brings them in
    hkvm_based = calibrate(operator.calibrate(library), allegro, library, operator={"name": "h"}, direct_gp=False)
    assert not np.allclose(calibration.residual.models["thumb"].targets, hkvm_based.residual.models["thumb"].targets)


def test_the_gp_residual_on_ik_with_anchors(allegro: RobotHand, library: PoseLibrary, operator: SyntheticOperator) -> None:
    settings = ResGPConfig(base=IKConfig())
    calibration = calibrate(
        operator.calibrate(library), allegro, library, operator={"name": "i"}, settings=settings, direct_gp=False
    )
    retargeter = build_retargeter("resgp", allegro, calibration=calibration)
    assert isinstance(retargeter.base, IKRetargeter) and retargeter.anchoring is not None  # type: ignore[attr-defined]
    for sample in calibration.samples:
        retargeter.reset()
        q = retargeter.retarget(sample.frame()).q
        for finger in sample.active_fingers:
            assert np.abs(q[allegro.fingers[finger]] - sample.robot_q_rad[allegro.fingers[finger]]).max() < 0.05


def test_a_residual_must_fit_its_base(allegro: RobotHand, calibration: Calibration) -> None:
    with pytest.raises(ConfigError, match="fitted against a hkvm base labelled 'reached'"):
        build_retargeter("resgp", allegro, preset="resgp_dexpilot", calibration=calibration)
    with pytest.raises(ConfigError, match="fitted against a hkvm base"):
        build_retargeter("resgp", allegro, preset="resgp_paper", calibration=calibration)
    anchors = BasinAnchors(np.zeros((2, 20)), np.zeros((2, 15)))
    with pytest.raises(ConfigError, match="anchor configurations have 15 joints, the hand 16"):
        ResidualRetargeter(HKVMRetargeter(allegro), calibration.residual, anchors=anchors)


def test_the_anchor_check_runs_on_schedule(allegro: RobotHand, calibration: Calibration, operator: SyntheticOperator) -> None:
    options = AnchorOptions(every_frames=5, tie_rel=0.02)
    base = HKVMRetargeter(allegro)
    retargeter = ResidualRetargeter(base, calibration.residual, anchors=calibration.anchors(), anchor_options=options)
    sample = calibration.samples[0]
    evals = []
    for k in range(12):  # the same pose held: the nearest anchor never changes
        evals.append(retargeter.retarget(HandFrame(0.01 * k, sample.glove_angles_rad, sample.keypoints_palm_m)).n_evals)
    plain = HKVMRetargeter(allegro)
    plain_evals = [
        plain.retarget(HandFrame(0.01 * k, sample.glove_angles_rad, sample.keypoints_palm_m)).n_evals for k in range(12)
    ]
    extra = [a - b for a, b in zip(evals, plain_evals, strict=True)]
    assert [k for k, e in enumerate(extra) if e > 0] == [0, 5, 10]  # checks on the first frame, then every fifth
