"""The real-time pipeline: Algorithm 2, toggles, the control-rate filter, safety, the loop and sinks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from respilot.bench.trajectory import benchmark_trajectory
from respilot.calibration.fit import calibrate
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import load_pose_library
from respilot.constraints import ConstraintConfig, ConstraintProjector
from respilot.errors import ConfigError
from respilot.factory import build_retargeter
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.io.toggles import ConstraintToggles, ScriptedToggles, ToggleEvent
from respilot.optim.report import Status
from respilot.pipeline import (
    Controller,
    ControllerConfig,
    ExponentialFilter,
    InMemorySink,
    LoopRunner,
    Pipeline,
    PipelineResult,
    RecordedFrames,
    RecordingSink,
    load_command_recording,
)
from respilot.retarget.base import Retargeter, RetargetResult
from respilot.retarget.hkvm import HKVMRetargeter


@pytest.fixture(scope="module")
def hand() -> RobotHand:
    return RobotHand.load("allegro_right")


@pytest.fixture(scope="module")
def calibration(hand: RobotHand) -> Calibration:
    library = load_pose_library(hand=hand)
    operator = SyntheticOperator(seed=5)
    return calibrate(operator.calibrate(library), hand, library, operator={"name": "p"}, direct_gp=False)


@pytest.fixture(scope="module")
def frames() -> list[HandFrame]:
    t, angles = benchmark_trajectory(400, seed=2)
    keypoints = HumanHand().keypoints(angles)
    return [HandFrame(float(ti), a, k) for ti, a, k in zip(t, angles, keypoints, strict=True)]


def resgp(hand: RobotHand, calibration: Calibration) -> Retargeter:
    return build_retargeter("resgp", hand, calibration=calibration)


def make_pipeline(hand: RobotHand, calibration: Calibration, initial: tuple[str, ...] = ()) -> Pipeline:
    return Pipeline(
        resgp(hand, calibration),
        ConstraintProjector(hand),
        ConstraintToggles(("index", "middle", "ring"), initial=initial),
    )


class Failing(Retargeter):
    """A retargeter whose chosen frames raise a plain (non-respilot) exception, as a numpy bug would."""

    name = "failing"

    def __init__(self, inner: Retargeter, fail_at: set[int]) -> None:
        super().__init__(inner.hand)
        self.inner, self.fail_at, self.calls = inner, fail_at, 0

    def reset(self) -> None:
        self.inner.reset()

    def retarget(self, frame: HandFrame) -> RetargetResult:
        self.calls += 1
        if self.calls in self.fail_at:
            raise FloatingPointError("overflow encountered in matmul")
        return self.inner.retarget(frame)


def tip_distance(hand: RobotHand, q: np.ndarray, finger: str) -> float:
    tips = hand.keypoint_positions(q)
    return float(np.linalg.norm(tips[hand.fingertips[finger]] - tips[hand.fingertips["thumb"]]))


# ------------------------------------------------------------------------------------------ filter
def test_filter_step_response() -> None:
    filtered = ExponentialFilter(0.01, np.zeros(3))
    target = np.array([1.0, -2.0, 0.5])
    for _ in range(100):
        value = filtered.tick(target)
    np.testing.assert_allclose(value, target * (1 - 0.99**100), rtol=1e-12)
    # the same time constant at another rate: 100 ticks at 300 Hz = 50 ticks at 150 Hz
    slower = ExponentialFilter.for_rate(0.01, 300.0, 150.0, np.zeros(3))
    for _ in range(50):
        slow_value = slower.tick(target)
    np.testing.assert_allclose(slow_value, value, rtol=1e-12)
    with pytest.raises(ConfigError, match="alpha must be in"):
        ExponentialFilter(0.0, np.zeros(3))


# ---------------------------------------------------------------------------------------- pipeline
def test_algorithm_two_stages_and_timings(hand: RobotHand, calibration: Calibration, frames: list[HandFrame]) -> None:
    pipeline = make_pipeline(hand, calibration)
    reference = resgp(hand, calibration)
    plain = Pipeline(HKVMRetargeter(hand), ConstraintProjector(hand))
    for frame in frames[:20]:
        result = pipeline.compute_desired_q(frame)
        expected = reference.retarget(frame).q  # no constraint: q_c = q_d
        np.testing.assert_allclose(result.q_c, expected, atol=1e-12)
        t = result.timings
        # The stages partition the frame's time; the residual's share comes through the retargeter contract.
        assert t.toggles_ms + t.base_ms + t.residual_ms + t.constraint_ms == pytest.approx(t.total_ms, rel=1e-9, abs=1e-9)
        assert t.residual_ms > 0.0 and t.base_ms > 0.0  # both stages timed (no wall-clock comparison: machines are noisy)
        assert result.status is Status.CONVERGED and result.constrained == frozenset()
        assert plain.compute_desired_q(frame).timings.residual_ms == 0.0  # a plain base has no residual stage


def test_toggles_are_attached_to_the_frame_they_applied_to(
    hand: RobotHand, calibration: Calibration, frames: list[HandFrame]
) -> None:
    pipeline = make_pipeline(hand, calibration)
    controller = Controller(hand)
    toggles = ScriptedToggles([(0.5, "index"), (1.2, "middle"), (2.0, "index")])
    sink = InMemorySink()
    stats = LoopRunner(controller, pipeline, RecordedFrames(frames[:300]), sink, toggles=toggles).run(
        duration_s=3.0, realtime=False
    )
    applied = [(r.frame_timestamp_s, e.finger) for r in stats.results for e in r.toggles]
    assert [finger for _, finger in applied] == ["index", "middle", "index"]
    for (frame_t, _), toggle_t in zip(applied, (0.5, 1.2, 2.0), strict=True):
        assert toggle_t <= frame_t - frames[0].timestamp_s + 1e-9 < toggle_t + 0.011  # the next frame at 100 Hz
    for result in stats.results:
        t = result.frame_timestamp_s - frames[0].timestamp_s
        expected = frozenset(
            {"index"} if 0.5 <= t < 1.2 else {"index", "middle"} if 1.2 <= t < 2.0 else {"middle"} if t >= 2.0 else set()
        )
        assert result.constrained == expected, t
        for finger in result.constrained:
            assert abs(tip_distance(hand, result.q_c, finger) - 0.01) <= 1e-5  # feasible here, so satisfied
    assert pipeline.toggles.history[-1][1] == frozenset({"middle"})


def test_toggling_while_a_constraint_is_warm(hand: RobotHand, calibration: Calibration, frames: list[HandFrame]) -> None:
    pipeline = make_pipeline(hand, calibration, initial=("index",))
    for frame in frames[:30]:
        pipeline.compute_desired_q(frame)
    result = pipeline.compute_desired_q(frames[30], [ToggleEvent(0.3, "ring", "test")])
    assert result.constrained == frozenset({"index", "ring"})
    for finger in ("index", "ring"):
        assert abs(tip_distance(hand, result.q_c, finger) - 0.01) <= 1e-5
    released = pipeline.compute_desired_q(frames[31], [ToggleEvent(0.31, "index", "test"), ToggleEvent(0.31, "ring", "test")])
    assert released.constrained == frozenset()
    np.testing.assert_array_equal(released.q_c, released.q_d)  # released: q_c = q_d again
    base = pipeline.retargeter.base.previous_q  # type: ignore[attr-defined]
    expected = hand.clip(pipeline.retargeter.compose(base, frames[31].glove_angles_rad))  # type: ignore[attr-defined,arg-type]
    np.testing.assert_allclose(released.q_d, expected, atol=1e-12)


def test_a_failing_stage_holds_the_last_safe_command(hand: RobotHand, calibration: Calibration, frames: list[HandFrame]) -> None:
    pipeline = make_pipeline(hand, calibration)
    good = pipeline.compute_desired_q(frames[0])
    broken = frames[1].keypoints_palm_m.copy()  # type: ignore[union-attr]
    broken[7] = broken[6]  # index DIP on the PIP: the inverse model cannot read the angles
    keypoints_only = HandFrame(frames[1].timestamp_s, keypoints_palm_m=broken)
    held = pipeline.compute_desired_q(keypoints_only)
    assert held.status is Status.HELD and "coincide" in held.message
    np.testing.assert_array_equal(held.q_c, good.q_c)


def test_any_exception_in_a_stage_is_caught_and_named(hand: RobotHand, frames: list[HandFrame]) -> None:
    failing = Failing(HKVMRetargeter(hand), fail_at={3})
    pipeline = Pipeline(failing, ConstraintProjector(hand))
    results = [pipeline.compute_desired_q(frame) for frame in frames[:5]]
    assert [r.status for r in results] == [Status.CONVERGED] * 2 + [Status.HELD] + [Status.CONVERGED] * 2
    held = results[2]
    assert (
        held.message == f"retargeter: FloatingPointError at frame t={frames[2].timestamp_s:.3f} s: overflow encountered in matmul"
    )
    np.testing.assert_array_equal(held.q_c, results[1].q_c)  # the last safe command is held
    assert not np.array_equal(results[3].q_c, held.q_c)  # and the next frame is retargeted again


def test_infeasible_constraints_are_reported(hand: RobotHand, calibration: Calibration, frames: list[HandFrame]) -> None:
    projector = ConstraintProjector(hand, ConstraintConfig(distance_m=0.5))
    pipeline = Pipeline(resgp(hand, calibration), projector, ConstraintToggles(("index", "middle", "ring"), initial=("index",)))
    result = pipeline.compute_desired_q(frames[0])
    assert result.status is Status.INFEASIBLE and "constraints" in result.message
    hand.check_configuration(result.q_c)


# -------------------------------------------------------------------------------------- controller
def test_the_filter_ticks_at_the_control_rate(hand: RobotHand, calibration: Calibration, frames: list[HandFrame]) -> None:
    controller = Controller(hand)
    sink = InMemorySink()
    stats = LoopRunner(controller, make_pipeline(hand, calibration), RecordedFrames(frames[:100]), sink).run(
        duration_s=1.0, realtime=False
    )
    assert stats.ticks == 300 and stats.frames == 100  # 300 Hz control, 100 Hz input
    q = np.stack([c.q for c in sink.commands])
    moving = np.abs(np.diff(q, axis=0)).max(axis=1) > 0
    assert moving[:-1].mean() > 0.95  # it moves on ticks without a new frame too
    for command in sink.commands:
        hand.check_configuration(command.q)


def test_stale_input_holds_the_command(hand: RobotHand, calibration: Calibration, frames: list[HandFrame]) -> None:
    controller = Controller(hand, ControllerConfig(stale_timeout_s=0.1))
    sink = InMemorySink()
    # frames end at 0.49 s; their own timestamps are on another clock (1000 s ahead): staleness ignores them
    shifted = [HandFrame(f.timestamp_s + 1000.0, f.glove_angles_rad, f.keypoints_palm_m) for f in frames[:50]]
    LoopRunner(controller, make_pipeline(hand, calibration), RecordedFrames(shifted), sink).run(duration_s=1.0, realtime=False)
    stale = [c for c in sink.commands if c.status is Status.STALE]
    assert stale and abs(stale[0].time_s - (0.49 + 0.1)) < 2 / 300
    np.testing.assert_array_equal(stale[0].q, stale[-1].q)
    assert "no frame for" in stale[0].message
    assert all(c.status is not Status.STALE for c in sink.commands if c.time_s < 0.49)


def test_joint_speed_limit(hand: RobotHand, calibration: Calibration, frames: list[HandFrame]) -> None:
    limit = 0.6
    controller = Controller(hand, ControllerConfig(filter_alpha=1.0, max_joint_speed_rad_s=limit))
    sink = InMemorySink()
    LoopRunner(controller, make_pipeline(hand, calibration), RecordedFrames(frames[:200]), sink).run(
        duration_s=2.0, realtime=False
    )
    q = np.stack([c.q for c in sink.commands])
    assert np.abs(np.diff(q, axis=0)).max() <= limit / 300 + 1e-12
    assert np.abs(np.diff(q, axis=0)).max() > 0.9 * limit / 300  # the limit was active


def test_staleness_is_judged_on_the_control_clock(hand: RobotHand, calibration: Calibration, frames: list[HandFrame]) -> None:
    controller = Controller(hand, ControllerConfig(stale_timeout_s=0.25))
    result: PipelineResult = make_pipeline(hand, calibration).compute_desired_q(frames[0])
    controller.update(result, received_s=10.0)  # the frame's own timestamp (0.0) plays no part
    assert controller.tick(10.2).status is Status.CONVERGED
    late = controller.tick(10.3)
    assert late.status is Status.STALE and "no frame for 0.300 s" in late.message
    with pytest.raises(ConfigError, match="received_s must be a finite control-clock time"):
        controller.update(result, received_s=float("nan"))


# ------------------------------------------------------------------------------------------- sinks
def test_recording_sink_round_trip(tmp_path: Path, hand: RobotHand, calibration: Calibration, frames: list[HandFrame]) -> None:
    memory, path = InMemorySink(), tmp_path / "commands.npz"
    recording = RecordingSink(path, hand.joint_names)
    for sink in (memory, recording):
        pipeline = make_pipeline(hand, calibration)
        LoopRunner(Controller(hand), pipeline, RecordedFrames(frames[:60]), sink, toggles=ScriptedToggles([(0.2, "index")])).run(
            duration_s=0.5, realtime=False
        )
    loaded = load_command_recording(path)
    assert loaded.joint_names == hand.joint_names
    np.testing.assert_array_equal(loaded.q, np.stack([c.q for c in memory.commands]))
    np.testing.assert_array_equal(loaded.t, [c.time_s for c in memory.commands])
    assert list(loaded.status) == [str(c.status) for c in memory.commands]
    assert [p.name for p in tmp_path.iterdir()] == ["commands.npz"]


def test_teleop_from_the_command_line(tmp_path: Path, frames: list[HandFrame], capsys) -> None:
    from respilot.cli import main

    session = tmp_path / "session.npz"
    np.savez(session, glove_angles=np.stack([f.glove_angles_rad for f in frames[:120]]), t=[f.timestamp_s for f in frames[:120]])
    out = tmp_path / "commands.npz"
    assert main(["teleop", "--recording", str(session), "--out", str(out), "--toggle", "0.3:index", "0.8:index"]) == 0
    printed = capsys.readouterr().out
    assert "hkvm: 120 frames (0 dropped)" in printed and "2 toggles" in printed
    recorded = load_command_recording(out)
    assert recorded.q.shape[1] == 16 and len(recorded.t) >= 3 * 119
    assert set(recorded.status) == {"converged"}
    assert main(["teleop", "--recording", str(session), "--out", str(out), "--toggle", "soon:index"]) == 2
    assert "--toggle takes TIME:FINGER" in capsys.readouterr().err
    assert main(["teleop", "--recording", str(session), "--out", str(out), "--toggle", "0.3:pinky"]) == 2
    assert "unknown constrained finger 'pinky'; known: index, middle, ring" in capsys.readouterr().err
