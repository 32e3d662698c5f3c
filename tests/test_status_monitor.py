"""StatusMonitor: each change of the source's and the command's status is told once, with why; late listeners
hear the current state again every repeat period."""

from __future__ import annotations

import time

import numpy as np

from respilot.optim.report import Status
from respilot.pipeline.controller import Command
from respilot.transport.status import StatusMonitor


class Source:
    def __init__(self) -> None:
        self.status, self.stall_timeout_s, self.last_error, self.disconnect_reason = "waiting", 0.1, "", ""


def _command(status: Status, message: str = "") -> Command:
    return Command(0.0, np.zeros(3), status, message)


def test_changes_are_told_once_with_the_reason() -> None:
    source, heard = Source(), []
    monitor = StatusMonitor(source, [lambda *change: heard.append(change)])
    monitor.write(_command(Status.STALE, "input stale (no frame yet)"))
    monitor.write(_command(Status.STALE, "input stale (no frame yet)"))
    source.status = "live"
    for _ in range(3):
        monitor.write(_command(Status.CONVERGED))
    source.status, source.last_error = "stalled", "schema 2 from a peer: this build reads 1"
    monitor.write(_command(Status.STALE, "input stale (no frame for 0.3 s)"))
    source.status, source.disconnect_reason = "disconnected", "end of stream"
    monitor.close()
    assert heard == [
        ("frame_source", "waiting", ""),
        ("command", "stale", "input stale (no frame yet)"),
        ("frame_source", "live", ""),
        ("command", "converged", ""),
        ("frame_source", "stalled", "no frame for more than 0.1 s; last bad message: schema 2 from a peer: this build reads 1"),
        ("command", "stale", "input stale (no frame for 0.3 s)"),
        ("frame_source", "disconnected", "end of stream; last bad message: schema 2 from a peer: this build reads 1"),
    ]


def test_a_failing_listener_is_dropped_and_repeats_reach_late_joiners() -> None:
    source, heard, repeated = Source(), [], []

    def broken(*change: str) -> None:
        raise OSError("the screen went away")

    monitor = StatusMonitor(
        source, [broken, lambda *c: heard.append(c)], repeat=[lambda *c: repeated.append(c)], repeat_period_s=0.01
    )
    monitor.write(_command(Status.CONVERGED))
    assert monitor.errors == 1 and len(monitor.listeners) == 1 and len(heard) == 2
    time.sleep(0.02)
    monitor.write(_command(Status.CONVERGED))  # no change, but the period has passed: the state again
    assert ("frame_source", "waiting", "") in repeated and ("command", "converged", "") in repeated
    assert len(heard) == 2  # the change listeners heard nothing new
