"""The control loop's responsive mode: it wakes when a frame arrives and ticks when its result is ready, and
the filter keeps its time constant over unevenly spaced ticks. The control rate is set so low (one tick every
few seconds) that any command beyond the grid's must have come from a result; nothing asserts a speed."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np
import pytest

from respilot.bench.trajectory import benchmark_trajectory
from respilot.factory import build_pipeline
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.pipeline import Controller, ControllerConfig, InMemorySink, LoopRunner, ProcessWorker, ThreadedWorker
from respilot.pipeline.filter import ExponentialFilter
from respilot.retarget.hkvm import HKVMRetargeter

RATE_HZ = 0.25  # one grid tick every 4 s: the run below has exactly one (at t = 0)


@pytest.fixture(scope="module")
def hand() -> RobotHand:
    return RobotHand.load("allegro_right")


@pytest.fixture(scope="module")
def frames() -> list[HandFrame]:
    t, angles = benchmark_trajectory(12, seed=5)
    keypoints = HumanHand().keypoints(angles)
    return [HandFrame(float(ti), a, k) for ti, a, k in zip(t, angles, keypoints, strict=True)]


class PushedFrames:
    """A live frame source fed by a thread, with the wake-up hook of the live sources."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._latest: HandFrame | None = None
        self._wakeup: Callable[[], None] | None = None
        self.hooked = threading.Event()

    def set_wakeup(self, callback: Callable[[], None] | None) -> None:
        self._wakeup = callback
        if callback is not None:
            self.hooked.set()

    def push(self, frame: HandFrame) -> None:
        with self._lock:
            self._latest = frame
        if self._wakeup is not None:
            self._wakeup()

    def poll(self, now_s: float) -> HandFrame | None:
        with self._lock:
            return self._latest


def test_a_tick_of_several_periods_is_the_same_as_that_many_ticks() -> None:
    start, target = np.zeros(3), np.array([1.0, -2.0, 0.5])
    stepped, spanned = ExponentialFilter(0.01, start), ExponentialFilter(0.01, start)
    for _ in range(6):
        stepped.tick(target)
    spanned.tick(target, 2.5)
    spanned.tick(target, 3.5)
    np.testing.assert_allclose(spanned.value, stepped.value, rtol=1e-12)
    np.testing.assert_allclose(stepped.value, target * (1 - 0.99**6), rtol=1e-12)
    one = ExponentialFilter(0.01, start)
    one.tick(target, 1.0)
    assert np.array_equal(one.value, 0.01 * target)  # the grid's tick is exactly the paper's weight
    with pytest.raises(Exception, match="non-negative"):
        one.tick(target, -1.0)


def _feed(source: PushedFrames, frames: list[HandFrame], sink: InMemorySink, gap_s: float, wait: bool) -> None:
    """After the t = 0 tick, push each frame once the previous one has produced a command (``wait``), or all at once."""
    source.hooked.wait(30.0)
    while not sink.commands:
        time.sleep(gap_s)
    for frame in frames:
        if not wait:
            source.push(frame)
            continue
        seen = len(sink.commands)
        source.push(frame)
        deadline = time.monotonic() + 10.0
        while len(sink.commands) == seen and time.monotonic() < deadline:
            time.sleep(gap_s)


def _run(hand: RobotHand, frames: list[HandFrame], worker: object, *, responsive: bool) -> tuple[InMemorySink, object]:
    source, sink = PushedFrames(), InMemorySink()
    if not responsive:
        source.hooked.set()
    config = ControllerConfig(control_rate_hz=RATE_HZ, stale_timeout_s=100.0)
    runner = LoopRunner(Controller(hand, config), worker, source, sink)  # type: ignore[arg-type]
    feeder = threading.Thread(target=_feed, args=(source, frames, sink, 0.002, responsive), daemon=True)
    feeder.start()
    stats = runner.run(duration_s=2.0, realtime=True, responsive=responsive)
    feeder.join(15.0)
    return sink, stats


def _check_filter_over_the_ticks(sink: InMemorySink, alpha: float) -> None:
    """Replaying the commands' own times through the filter reproduces every command."""
    period = 1.0 / RATE_HZ
    value = sink.commands[0].q.copy()
    for before, command in zip(sink.commands, sink.commands[1:], strict=False):
        assert command.q_c is not None
        weight = 1.0 - (1.0 - alpha) ** ((command.time_s - before.time_s) / period)
        value = value + weight * (command.q_c - value)
        np.testing.assert_allclose(command.q, value, atol=1e-12)


def test_each_result_is_sent_at_once_with_a_threaded_worker(hand: RobotHand, frames: list[HandFrame]) -> None:
    worker = ThreadedWorker(build_pipeline(HKVMRetargeter(hand)))
    try:
        sink, stats = _run(hand, frames, worker, responsive=True)
    finally:
        worker.close()
    assert stats.frames == len(frames)  # type: ignore[attr-defined]
    # one grid tick at t = 0, then one command per result, each carrying its q_c
    assert len(sink.commands) == 1 + len(frames)
    results = [r.q_c for r in stats.results]  # type: ignore[attr-defined]
    for command, q_c in zip(sink.commands[1:], results, strict=True):
        np.testing.assert_allclose(command.q_c, hand.clip(q_c), atol=0)
    _check_filter_over_the_ticks(sink, Controller(hand).config.filter_alpha)


def test_a_worker_process_wakes_the_loop_too(hand: RobotHand, frames: list[HandFrame]) -> None:
    from tests.worker_recipes import hkvm_pipeline

    worker = ProcessWorker(hkvm_pipeline)
    try:
        sink, stats = _run(hand, frames[:4], worker, responsive=True)
    finally:
        worker.close()
    assert stats.frames == 4  # type: ignore[attr-defined]
    assert len(sink.commands) == 1 + 4
    _check_filter_over_the_ticks(sink, Controller(hand).config.filter_alpha)
