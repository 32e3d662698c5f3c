"""The decoupled control loop: the retargeting worker (newest frame wins, toggles carried, errors held) and
a control loop that never waits for a solve. Clocks are injected; nothing here depends on the machine's speed."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from respilot.bench.trajectory import benchmark_trajectory
from respilot.constraints import ConstraintProjector
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.io.toggles import ConstraintToggles, ScriptedToggles, ToggleEvent
from respilot.optim.report import Status
from respilot.pipeline import (
    Controller,
    ControllerConfig,
    InlineWorker,
    InMemorySink,
    LatencyHistogram,
    LoopRunner,
    Pipeline,
    ProcessWorker,
    RecordedFrames,
    ThreadedWorker,
    WorkerOutput,
    WorkerStartError,
)
from respilot.retarget.base import Retargeter, RetargetResult
from respilot.retarget.hkvm import HKVMRetargeter

WAIT_S = 10.0  # a liveness bound for events between threads, not a speed figure


@pytest.fixture(scope="module")
def hand() -> RobotHand:
    return RobotHand.load("allegro_right")


@pytest.fixture(scope="module")
def frames() -> list[HandFrame]:
    t, angles = benchmark_trajectory(200, seed=3)
    keypoints = HumanHand().keypoints(angles)
    return [HandFrame(float(ti), a, k) for ti, a, k in zip(t, angles, keypoints, strict=True)]


class Gated(Retargeter):
    """HKVM that waits at a gate before each frame (the test decides when a solve finishes)."""

    name = "gated"

    def __init__(self, hand: RobotHand) -> None:
        super().__init__(hand)
        self.inner = HKVMRetargeter(hand)
        self.gate = threading.Semaphore(0)
        self.entered = threading.Semaphore(0)
        self.seen: list[float] = []

    def reset(self) -> None:
        self.inner.reset()

    def retarget(self, frame: HandFrame) -> RetargetResult:
        self.entered.release()
        assert self.gate.acquire(timeout=WAIT_S), "the test never opened the gate"
        self.seen.append(frame.timestamp_s)
        return self.inner.retarget(frame)


class Raising(Retargeter):
    name = "raising"

    def reset(self) -> None:
        pass

    def retarget(self, frame: HandFrame) -> RetargetResult:
        raise KeyError("a bug in a stage")


def _pipeline(retargeter: Retargeter) -> Pipeline:
    return Pipeline(retargeter, ConstraintProjector(retargeter.hand), ConstraintToggles(("index", "middle", "ring")))


# --------------------------------------------------------------------------------------------- worker
def test_the_newest_frame_wins_and_toggles_are_carried(hand: RobotHand, frames: list[HandFrame]) -> None:
    gated = Gated(hand)
    worker = ThreadedWorker(_pipeline(gated))
    try:
        worker.submit(frames[0], [], 0.00)
        assert gated.entered.acquire(timeout=WAIT_S)  # frame 0 is being solved
        worker.submit(frames[1], [ToggleEvent(0.010, "index", "test")], 0.01)
        worker.submit(frames[2], [], 0.02)  # replaces frame 1, which carried a toggle
        worker.submit(frames[3], [ToggleEvent(0.025, "ring", "test")], 0.03)  # replaces frame 2
        assert worker.dropped_frames == 2
        gated.gate.release()  # frame 0 done; the worker takes the newest waiting frame, frame 3
        assert gated.entered.acquire(timeout=WAIT_S)
        gated.gate.release()
        assert worker.wait_idle(WAIT_S)
        output = worker.poll()
        assert output is not None and worker.poll() is None  # only the newest result is kept, once
        assert gated.seen == [frames[0].timestamp_s, frames[3].timestamp_s]
        assert output.received_s == 0.03 and output.result.frame_timestamp_s == frames[3].timestamp_s
        assert [e.finger for e in output.result.toggles] == ["index", "ring"]  # the dropped frame's toggle survived
        assert output.result.constrained == frozenset({"index", "ring"})
        assert worker.processed_frames == 2
    finally:
        gated.gate.release()
        worker.close()


def test_a_worker_turns_an_escaping_exception_into_a_held_result(hand: RobotHand, frames: list[HandFrame]) -> None:
    pipeline = _pipeline(HKVMRetargeter(hand))
    good = pipeline.compute_desired_q(frames[0])

    def broken(frame: HandFrame, toggles: object = ()) -> None:
        raise RuntimeError("the pipeline itself broke")

    pipeline.compute_desired_q = broken  # type: ignore[method-assign,assignment]
    for worker in (InlineWorker(pipeline), ThreadedWorker(pipeline)):
        try:
            worker.submit(frames[1], [], 0.5)
            if isinstance(worker, ThreadedWorker):
                assert worker.wait_idle(WAIT_S)
            output = worker.poll()
            assert output is not None and output.result.status is Status.HELD
            assert (
                output.result.message
                == f"pipeline: RuntimeError at frame t={frames[1].timestamp_s:.3f} s: the pipeline itself broke"
            )
            np.testing.assert_array_equal(output.result.q_c, good.q_c)
        finally:
            worker.close()


def test_the_threaded_worker_restores_the_switch_interval(hand: RobotHand) -> None:
    import sys

    before = sys.getswitchinterval()
    worker = ThreadedWorker(_pipeline(HKVMRetargeter(hand)), switch_interval_s=1e-3)
    assert sys.getswitchinterval() == pytest.approx(1e-3)
    worker.close()
    assert sys.getswitchinterval() == pytest.approx(before)


# ----------------------------------------------------------------------------------------------- loop
class FakeClock:
    """A wall clock that only moves when the loop sleeps; each sleep overshoots by ``overshoot_s``."""

    def __init__(self, overshoot_s: float = 0.0) -> None:
        self.now, self.overshoot_s = 100.0, overshoot_s

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds + self.overshoot_s


def test_the_control_loop_never_waits_for_a_solve(hand: RobotHand, frames: list[HandFrame]) -> None:
    gated = Gated(hand)  # the first solve never finishes while the loop runs
    clock = FakeClock()
    controller = Controller(hand, ControllerConfig(control_rate_hz=300.0, stale_timeout_s=0.25))
    sink = InMemorySink()
    worker = ThreadedWorker(_pipeline(gated))
    worker.submit(frames[-1], [], -1.0)  # a solve that is still running when the loop starts
    assert gated.entered.acquire(timeout=WAIT_S)
    runner = LoopRunner(controller, worker, RecordedFrames(frames), sink, clock=clock, sleep=clock.sleep)
    try:
        stats = runner.run(duration_s=1.0, realtime=True)
    finally:
        gated.gate.release(len(frames))
        worker.close()
    assert stats.ticks == 300 and len(sink.commands) == 300  # every tick ran, on time
    assert stats.tick_late.max_ms == 0.0  # the fake clock only moves when the loop sleeps
    assert stats.frames == 0 and stats.submitted_frames == 100  # frames at 100 Hz, none finished
    assert stats.dropped_frames == 99  # each replaced by a newer one while the first solve ran; the last one waits
    assert {c.status for c in sink.commands} == {Status.STALE}  # no q_c yet: the rest command is held
    np.testing.assert_array_equal(sink.commands[-1].q, hand.clip(np.zeros(hand.n_joints)))


def test_late_ticks_are_measured_on_the_wall_clock(hand: RobotHand, frames: list[HandFrame]) -> None:
    clock = FakeClock(overshoot_s=0.002)  # every sleep wakes 2 ms late, as a busy machine's can
    worker = InlineWorker(_pipeline(HKVMRetargeter(hand)))
    stats = LoopRunner(Controller(hand), worker, RecordedFrames(frames), InMemorySink(), clock=clock, sleep=clock.sleep).run(
        max_ticks=30, realtime=True
    )
    assert stats.ticks == 30 and stats.tick_late.count == 30
    assert stats.tick_late.percentile(50) == pytest.approx(2.0, abs=1e-9)  # ticks 1-29 slept and woke 2 ms late
    assert stats.tick_late.percentile(1) <= 0.01 and stats.tick_late.max_ms == pytest.approx(2.0, abs=1e-9)  # tick 0: no sleep
    assert stats.late_ticks == 0  # 2 ms is less than a period (3.3 ms)


def test_errors_in_the_source_toggles_and_sink_do_not_end_the_loop(hand: RobotHand, frames: list[HandFrame]) -> None:
    class FlakySource:
        def __init__(self) -> None:
            self.replay = RecordedFrames(frames)
            self.calls = 0

        def poll(self, now_s: float) -> HandFrame | None:
            self.calls += 1
            if self.calls % 5 == 0:
                raise OSError("glove disconnected")
            return self.replay.poll(now_s)

    class BadToggles(ScriptedToggles):
        def poll(self, now_s: float) -> list[ToggleEvent]:
            raise ValueError("pedal sent garbage")

    class PickySink(InMemorySink):
        def write(self, command) -> None:  # type: ignore[no-untyped-def]
            if len(self.commands) == 3 and not getattr(self, "failed", False):
                self.failed = True
                raise BrokenPipeError("robot link hiccup")
            super().write(command)

    sink = PickySink()
    stats = LoopRunner(Controller(hand), _pipeline(HKVMRetargeter(hand)), FlakySource(), sink, toggles=BadToggles([])).run(
        duration_s=0.5, realtime=False
    )
    assert stats.ticks == 150 and len(sink.commands) == 149  # one write failed, the loop went on
    assert stats.error_count == 150 + 30 + 1  # every toggle poll, every fifth source poll, one sink write
    assert stats.errors[0] == "t=0.000 s: toggles: ValueError: pedal sent garbage"
    assert "t=0.013 s: source: OSError: glove disconnected" in stats.errors  # the fifth poll, at tick 4
    assert any("sink: BrokenPipeError: robot link hiccup" in e for e in stats.errors)
    assert len(stats.errors) == 100  # the first 100 messages are kept, all are counted
    assert stats.frames > 40  # the frames that did arrive were retargeted


def test_a_raising_retargeter_holds_the_command_in_the_loop(hand: RobotHand, frames: list[HandFrame]) -> None:
    sink = InMemorySink()
    stats = LoopRunner(Controller(hand), _pipeline(Raising(hand)), RecordedFrames(frames[:20]), sink).run(
        duration_s=0.1, realtime=False
    )
    assert stats.frames == 10 and all(r.status is Status.HELD for r in stats.results)
    assert stats.results[0].message.startswith("retargeter: KeyError at frame t=0.000 s:")
    assert {c.status for c in sink.commands} == {Status.HELD}


# ------------------------------------------------------------------------------------------ histogram
def test_the_latency_histogram_matches_numpy_to_one_bin() -> None:
    rng = np.random.default_rng(0)
    values = rng.exponential(0.3, size=50_000)
    histogram = LatencyHistogram(resolution_ms=0.01, max_ms=5.0)
    histogram.add_many(values[:25_000])
    for value in values[25_000:26_000]:
        histogram.add(value)
    histogram.add_many(values[26_000:])
    for q in (50, 90, 99, 99.9):
        exact = np.percentile(values, q, method="inverted_cdf")  # the nearest-rank percentile
        assert exact <= histogram.percentile(q) <= exact + 0.01  # the upper edge of its bin
    assert histogram.max_ms == values.max() and histogram.count == values.size
    assert histogram.mean_ms == pytest.approx(values.mean(), rel=1e-12)
    histogram.add(1e6)  # beyond the last bin: counted, and the maximum stays exact
    assert histogram.percentile(100) == 1e6 and np.isnan(LatencyHistogram().percentile(50))


# ------------------------------------------------------------------------------------- worker process
def _results(worker: ProcessWorker, count: int) -> list[WorkerOutput]:
    outputs: list[WorkerOutput] = []
    deadline = time.monotonic() + WAIT_S
    while len(outputs) < count and time.monotonic() < deadline:
        output = worker.poll()
        if output is not None:
            outputs.append(output)
        time.sleep(1e-3)
    return outputs


def test_a_worker_process_keeps_the_newest_frame_and_gives_the_inline_results(hand: RobotHand, frames: list[HandFrame]) -> None:
    from tests.worker_recipes import hkvm_pipeline

    worker = ProcessWorker(hkvm_pipeline)
    try:
        worker.submit(frames[0], [], 0.00)  # sent: the child is busy until its result is polled
        worker.submit(frames[1], [ToggleEvent(0.01, "index", "test")], 0.01)  # waits in this process
        worker.submit(frames[2], [], 0.02)  # replaces frame 1, carrying its toggle
        worker.submit(frames[3], [ToggleEvent(0.03, "ring", "test")], 0.03)  # replaces frame 2
        assert worker.dropped_frames == 2
        first, last = _results(worker, 2)
    finally:
        worker.close()
    assert not worker.alive and worker.errors == []
    inline = hkvm_pipeline()
    expected_first = inline.compute_desired_q(frames[0])
    expected_last = inline.compute_desired_q(frames[3], [ToggleEvent(0.01, "index", "test"), ToggleEvent(0.03, "ring", "test")])
    np.testing.assert_array_equal(first.result.q_c, expected_first.q_c)  # the same numbers in the other process
    np.testing.assert_array_equal(last.result.q_c, expected_last.q_c)
    assert last.received_s == 0.03 and last.result.constrained == frozenset({"index", "ring"})
    assert worker.processed_frames == 2


def test_a_worker_process_that_cannot_build_or_dies_is_reported(frames: list[HandFrame]) -> None:
    from tests.worker_recipes import dying_pipeline, failing_to_build

    with pytest.raises(WorkerStartError, match="could not build its pipeline: FileNotFoundError: no such calibration: op.json"):
        ProcessWorker(failing_to_build)
    worker = ProcessWorker(dying_pipeline)
    try:
        worker.submit(frames[0], [], 0.0)
        assert len(_results(worker, 1)) == 1
        worker.submit(frames[1], [], 0.01)  # the child exits while solving this one
        deadline = time.monotonic() + WAIT_S
        while not worker.errors and time.monotonic() < deadline:
            assert worker.poll() is None
            time.sleep(1e-3)
        assert len(worker.errors) == 1 and not worker.alive
        assert "exit code 3" in worker.errors[0] or "stopped answering" in worker.errors[0]
        worker.submit(frames[2], [], 0.02)  # a dead worker takes frames and delivers nothing: the command goes stale
        assert worker.poll() is None and len(worker.errors) == 1
    finally:
        worker.close()


def test_teleop_on_the_wall_clock_with_a_worker_process(tmp_path, frames: list[HandFrame], capsys) -> None:  # type: ignore[no-untyped-def]
    from respilot.cli import main
    from respilot.pipeline import load_command_recording

    session = tmp_path / "session.npz"
    np.savez(session, glove_angles=np.stack([f.glove_angles_rad for f in frames[:40]]), t=[f.timestamp_s for f in frames[:40]])
    out = tmp_path / "commands.npz"
    assert main(["teleop", "--recording", str(session), "--out", str(out), "--realtime", "--toggle", "0.2:index"]) == 0
    printed = capsys.readouterr().out
    assert "hkvm: " in printed and "1 toggles" in printed and "ticks late: median" in printed
    recorded = load_command_recording(out)
    assert len(recorded.t) == round((frames[39].timestamp_s - frames[0].timestamp_s + 2 / 300) * 300)
    assert "converged" in set(recorded.status) and np.isfinite(recorded.q).all()


def test_live_toggle_sources_are_polled_on_the_wall_clock_and_scripts_on_control_time(
    hand: RobotHand, frames: list[HandFrame]
) -> None:
    class Recorder(ScriptedToggles):
        def __init__(self, live: bool) -> None:
            super().__init__([])
            self.live = live  # type: ignore[misc]
            self.seen: list[float] = []

        def poll(self, now_s: float) -> list[ToggleEvent]:
            self.seen.append(now_s)
            return []

    for live in (True, False):
        clock = FakeClock()
        toggles = Recorder(live)
        worker = InlineWorker(_pipeline(HKVMRetargeter(hand)))
        LoopRunner(
            Controller(hand), worker, RecordedFrames(frames), InMemorySink(), toggles=toggles, clock=clock, sleep=clock.sleep
        ).run(max_ticks=3, realtime=True)
        expected = [100.0 + k / 300 for k in range(3)] if live else [k / 300 for k in range(3)]
        np.testing.assert_allclose(toggles.seen, expected, atol=1e-12)
