"""The real-time teleoperation pipeline: Algorithm 2, the control-rate filter, safety and the loop.

source --HandFrame--> Pipeline (toggles -> HKVM -> residual GP -> constraints) --q_c-->
Controller (exponential filter at the control rate, stale-input hold, speed limit) --command--> sink
"""

from respilot.pipeline.controller import Command, Controller, ControllerConfig
from respilot.pipeline.core import Pipeline, PipelineResult, StageTimings
from respilot.pipeline.filter import ExponentialFilter
from respilot.pipeline.runner import LoopRunner, RecordedFrames, RunStats
from respilot.pipeline.sinks import InMemorySink, RecordingSink, load_command_recording

__all__ = [
    "Command",
    "Controller",
    "ControllerConfig",
    "ExponentialFilter",
    "InMemorySink",
    "LoopRunner",
    "Pipeline",
    "PipelineResult",
    "RecordedFrames",
    "RecordingSink",
    "RunStats",
    "StageTimings",
    "load_command_recording",
]
