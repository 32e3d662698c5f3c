"""The real-time teleoperation pipeline: Algorithm 2, the retargeting worker, the control loop, safety.

source --HandFrame--> worker (Pipeline: toggles -> retargeter -> constraints) --q_c--> Controller
(exponential or One Euro filter at the control rate, stale-input hold, speed limit) --command--> sink

The control loop (:class:`LoopRunner`) ticks on its own clock and never waits for a solve: on the wall
clock the pipeline runs on a worker thread or, so that a CPU-bound solve cannot delay a tick through the
interpreter lock, in a worker process; the newest frame wins and dropped frames are counted.
"""

from respilot.pipeline.controller import Command, Controller, ControllerConfig
from respilot.pipeline.core import Pipeline, PipelineResult, StageTimings
from respilot.pipeline.filter import ExponentialFilter
from respilot.pipeline.latency import LatencyHistogram
from respilot.pipeline.loop import FrameSource, LoopRunner, RecordedFrames, RunStats
from respilot.pipeline.one_euro import OneEuroFilter, OneEuroSettings
from respilot.pipeline.process_worker import ProcessWorker, WorkerStartError
from respilot.pipeline.sinks import CommandSink, FanOutSink, InMemorySink, RecordingSink, load_command_recording
from respilot.pipeline.worker import InlineWorker, RetargetingWorker, ThreadedWorker, WorkerOutput

__all__ = [
    "Command",
    "CommandSink",
    "Controller",
    "ControllerConfig",
    "ExponentialFilter",
    "FanOutSink",
    "FrameSource",
    "InMemorySink",
    "InlineWorker",
    "LatencyHistogram",
    "LoopRunner",
    "OneEuroFilter",
    "OneEuroSettings",
    "Pipeline",
    "PipelineResult",
    "ProcessWorker",
    "RecordedFrames",
    "RecordingSink",
    "RetargetingWorker",
    "RunStats",
    "StageTimings",
    "ThreadedWorker",
    "WorkerOutput",
    "WorkerStartError",
    "load_command_recording",
]
