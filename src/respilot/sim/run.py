"""A task run end to end: scripted operator -> glove frames -> retargeter -> constraints -> 300 Hz filter
-> PD torques -> physics, scored by the task's detector.

The whole stack is the one ``respilot teleop`` runs (:class:`~respilot.pipeline.loop.LoopRunner` with the
pipeline and the controller); only the sink is the simulated hand
(:class:`~respilot.sim.sink.SimulationSink`) and the source the scripted operator. On the simulated clock
(the default) a run is deterministic: the same script, seed and method give the same score.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.errors import SimulationError
from respilot.frames import HandFrame
from respilot.hands.robot import RobotHand
from respilot.io.toggles import ScriptedToggles, ToggleSource
from respilot.pipeline.controller import Command, Controller, ControllerConfig
from respilot.pipeline.core import Pipeline, PipelineResult
from respilot.pipeline.loop import FrameSource, LoopRunner, RunStats
from respilot.pipeline.worker import RetargetingWorker
from respilot.sim.hand_model import build_hand_spec, mounting
from respilot.sim.physics import SimParameters
from respilot.sim.script import ScriptedOperatorSource
from respilot.sim.simulation import HandSimulation
from respilot.sim.sink import SimulationSink, TaskTrace
from respilot.sim.tasks.base import Task, TaskScore

__all__ = [
    "TaskRun",
    "build_task_simulation",
    "default_operator",
    "has_intent",
    "run_task",
    "task_calibration",
    "task_pipeline",
    "without_deadlines",
]

Observer = Callable[[HandSimulation, Command], None]


def default_operator() -> SyntheticOperator:
    """The operator the task scripts were written for: the default synthetic operator (19 cm hand, seed 0)."""
    return SyntheticOperator()


def without_deadlines(config: Any) -> Any:
    """The same settings with no wall-clock solver deadline (``time_budget_ms`` None, in the base too): on the
    simulated clock a run must not depend on how busy the machine was."""
    import msgspec

    if hasattr(config, "base"):
        config = msgspec.structs.replace(config, base=without_deadlines(config.base))
    if hasattr(config, "time_budget_ms"):
        config = msgspec.structs.replace(config, time_budget_ms=None)
    return config


def task_calibration(hand: RobotHand, operator: SyntheticOperator | None = None) -> Calibration:
    """The operator's calibration on the hand's 24 poses (fitted here, a few seconds), with the shipped Res-GP
    settings less their solver deadline (:func:`without_deadlines`)."""
    from respilot.calibration.fit import calibrate
    from respilot.calibration.poses import load_pose_library
    from respilot.config.load import load_config

    operator = operator if operator is not None else default_operator()
    key = (hand.name, str(hand.description.urdf_path), operator)
    if key not in _CALIBRATIONS:  # deterministic, so fitted once per process
        library = load_pose_library(hand=hand)
        samples = operator.calibrate(library)
        settings = without_deadlines(load_config("resgp"))
        _CALIBRATIONS[key] = calibrate(
            samples, hand, library, operator={"name": operator.name, "synthetic": True}, settings=settings, direct_gp=False
        )
    return _CALIBRATIONS[key]


_CALIBRATIONS: dict[tuple[str, str, SyntheticOperator], Calibration] = {}


def task_pipeline(method: str, hand: RobotHand, calibration: Calibration | None) -> Pipeline:
    """Algorithm 2 for ``method`` (the paper's 1 cm constraint distance), deterministic: the shipped settings
    without wall-clock deadlines (Res-GP's come from the calibration, :func:`task_calibration`).

    A pipeline method (``resgp_intent``) adds its stages: the pinch intent with the thresholds of the same
    calibration's pinch poses and its projection settings (:func:`respilot.factory.constraint_for`)."""
    from respilot.factory import build_pipeline, build_retargeter, constraint_for, intent_for, resolve_config, retargeting_method

    base = retargeting_method(method)
    if base in ("resgp", "resnn", "gp", "nn", "joint"):
        retargeter = build_retargeter(base, hand, calibration=calibration)
    else:
        retargeter = build_retargeter(without_deadlines(resolve_config(base)), hand)
    return build_pipeline(retargeter, constraint=constraint_for(method), intent=intent_for(method, calibration, hand))


def has_intent(method: str) -> bool:
    """Whether ``method`` engages the constraints by pinch intent (then a task's script plays without its pedal)."""
    from respilot.config.pipeline_methods import INTENT_METHODS

    return method in INTENT_METHODS


def build_task_simulation(task: Task, hand: RobotHand, params: SimParameters | None = None) -> HandSimulation:
    """The task's scene compiled, the hand at its start configuration, objects settled."""
    params = params if params is not None else SimParameters()
    mount = mounting(task.mounting)
    spec = build_hand_spec(hand, mount, params)
    try:
        task.build_scene(spec, hand, mount)
    except Exception as error:  # MjSpec refuses bad elements as they are added (ValueError and others)
        raise SimulationError(f"task {task.name!r}: the scene could not be built: {error}") from None
    simulation = HandSimulation(hand, spec, params, name=f"task {task.name!r}")
    simulation.reset(task.initial_q(hand))
    hold = task.settle_q(hand)
    for _ in range(round(task.settle_s * params.control_rate_hz)):
        simulation.step(hold)
    simulation.data.time = 0.0
    return simulation


@dataclass
class TaskRun:
    """One scored run.

    Attributes:
        task, method: what ran.
        score: the detector's verdict.
        trace: per control tick, what was commanded and what the physics did.
        stats: the control loop's statistics.
        wall_s: wall time of the run [s]; ``simulated_s`` the simulated time [s].
    """

    task: str
    method: str
    score: TaskScore
    trace: TaskTrace
    stats: RunStats
    wall_s: float
    simulated_s: float

    @property
    def realtime_factor(self) -> float:
        return self.simulated_s / self.wall_s if self.wall_s > 0 else float("inf")


def run_task(
    task: Task,
    pipeline: Pipeline | RetargetingWorker,
    *,
    method: str = "",
    hand: RobotHand | None = None,
    operator: SyntheticOperator | None = None,
    use_pedal: bool | None = None,
    params: SimParameters | None = None,
    glove_rate_hz: float = 120.0,
    source: FrameSource | None = None,
    toggles: Sequence[ToggleSource] = (),
    duration_s: float | None = None,
    observers: Sequence[Observer] = (),
    realtime: bool = False,
    on_result: Callable[[PipelineResult], None] | None = None,
    on_frame: Callable[[HandFrame], None] | None = None,
) -> TaskRun:
    """Run ``task`` through ``pipeline`` in simulation and score it.

    Args:
        task: the scene, its script and detector.
        pipeline: Algorithm 2 (or a ready worker; then the caller closes it).
        method: the method's name, for the record.
        hand: the robot hand (needed only with a worker).
        operator: who plays the script (default: the operator it was written for).
        use_pedal: False plays the script without its pedal presses (no constraints, unless an intent stage
            engages them); None (the default): with them, except for a pipeline with pinch intent (a
            ``Pipeline`` with an ``intent`` stage, or ``method`` one of the intent methods), where the
            operator's own pinches engage the constraints in place of the script's pedal.
        params: physics and PD settings.
        glove_rate_hz: the scripted glove's sample rate.
        source: frames from elsewhere (a recording) instead of the task's script.
        toggles: more toggle sources (keys, a pedal, scripted toggles) beside the script's presses.
        duration_s: how long to run (default: the script's duration).
        observers: called after each control tick with the simulation (a video recorder, a viewer).
        realtime: run on the wall clock (a live viewer, keys) instead of the simulated clock.
        on_result, on_frame: called with each pipeline result and each new frame (a recorder).
    """
    params = params if params is not None else SimParameters()
    if isinstance(pipeline, Pipeline):
        hand = pipeline.hand
        pipeline.reset()  # a pipeline used for an earlier run starts afresh (warm starts, R_c)
    elif hand is None:
        raise ValueError("run_task needs the hand when given a worker instead of a pipeline")
    simulation = build_task_simulation(task, hand, params)
    if use_pedal is None:
        use_pedal = not (has_intent(method) or (isinstance(pipeline, Pipeline) and pipeline.intent is not None))
    script = task.script() if use_pedal else task.script().without_pedal()
    frames = source if source is not None else ScriptedOperatorSource(script, operator, rate_hz=glove_rate_hz)
    controller = Controller(hand, ControllerConfig(control_rate_hz=params.control_rate_hz))
    controller.filter.reset(task.initial_q(hand))
    fingers = tuple(f for f in hand.fingertips if f != "thumb")
    sink = SimulationSink(simulation, task.objects, fingers=fingers, observers=observers)
    sources: list[ToggleSource] = [ScriptedToggles(script.toggle_events())] if source is None else []
    sources.extend(toggles)
    runner = LoopRunner(
        controller,
        pipeline,
        frames,
        sink,
        toggles=sources,
        rate_hz=params.control_rate_hz,
        on_result=on_result,
        on_frame=on_frame,
    )
    start = time.perf_counter()
    stats = runner.run(duration_s=duration_s if duration_s is not None else script.duration_s, realtime=realtime)
    wall = time.perf_counter() - start
    trace = sink.trace
    if trace.error:
        score = TaskScore(0.0, None, f"the physics stopped: {trace.error}")
    elif len(trace.t) == 0:
        score = TaskScore(0.0, None, "nothing ran")
    else:
        score = task.score(trace)
    simulated = float(trace.t[-1] + 1.0 / params.control_rate_hz) if len(trace.t) else 0.0
    return TaskRun(task.name, method, score, trace, stats, wall, simulated)


def finite_rows(values: Any) -> Any:
    """Rows of an array that are finite everywhere (for detectors reading traces that stopped early)."""
    array = np.asarray(values)
    return array[np.isfinite(array).reshape(len(array), -1).all(axis=1)]
