"""``respilot teleop --sim TASK``: the teleop pipeline driving the simulated hand in a task scene.

The input is what ``teleop`` takes (a recording, scripted toggles, keys, a pedal) or, without a
recording, the task's scripted operator. The control loop, filter and worker are teleop's; the commands go
to the simulated hand (PD torques, physics). MuJoCo's interactive viewer opens where a display exists
(``--viewer``); otherwise the run is headless and ``--video`` records it. ``--out`` gets the command
recording plus the simulated joints, torques, object poses and the task's score
(:mod:`respilot.sim.record`).
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from respilot.cli.common import say
from respilot.cli.view_options import chain, close_view, open_view


def run_sim(
    args: argparse.Namespace,
    hand: Any,
    method: str,
    pipeline: Any,
    frames: Any,
    toggles: list[Any],
    *,
    duration_s: float | None = None,
    t0: float = 0.0,
    bad: int = 0,
    monitor: Any = None,
) -> int:
    from respilot.pipeline import Pipeline
    from respilot.sim.physics import SimParameters
    from respilot.sim.record import save_sim_record
    from respilot.sim.run import has_intent, run_task
    from respilot.sim.tasks import get_task

    task = get_task(args.sim)
    params = SimParameters(control_rate_hz=args.rate, physics_rate_hz=args.rate * max(1, -(-1000 // int(args.rate))))
    observers: list[Any] = []
    if args.video is not None:
        from respilot.sim.video import VideoRecorder

        observers.append(VideoRecorder(args.video, fps=30, view="task"))
    viewer = None
    if args.viewer:
        if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
            viewer = _PassiveViewer()
            observers.append(viewer)
        else:
            print("warning: --viewer: no display here; running headless (use --video to record the run)", file=sys.stderr)
    recorder = None
    if args.mcap is not None:
        from respilot.recording import McapRecorder

        fingers = tuple(f for f in hand.fingertips if f != "thumb")
        recorder = McapRecorder(args.mcap, hand.joint_names, fingers, side=args.side)
        observers.append(_Recording(recorder))
    view = open_view(args, hand)
    if view is not None:
        observers.append(_Viewing(view))
    if monitor is not None:  # a live source: its status changes (and the command's) told as they happen
        if recorder is not None:
            monitor.listeners.append(recorder.write_status)
        observers.append(_Monitoring(monitor))
    script_duration = task.script().duration_s
    # with pinch intent the scripted hand's own pinches engage the constraints: the script's pedal is not pressed
    use_pedal = not args.no_script_pedal and not has_intent(method)
    if frames is None:
        pedal = "" if use_pedal else (", pinch intent in place of its pedal" if has_intent(method) else ", no pedal")
        say(f"[teleop] {task.title}: the task's scripted operator through {method} ({script_duration:.1f} s{pedal})")
    try:
        run = run_task(
            task,
            pipeline,
            method=method,
            hand=hand,
            use_pedal=use_pedal,
            params=params,
            source=frames,
            toggles=toggles,
            duration_s=None if frames is None else (duration_s or 0.0) + 2.0 / args.rate,
            observers=observers,
            realtime=args.realtime,
            on_result=chain(recorder, None if view is None else view.on_result, None if monitor is None else monitor.on_result),
            on_frame=chain(None if recorder is None else recorder.write_frame, None if view is None else view.on_frame),
        )
    finally:
        if recorder is not None:
            recorder.close()
        for toggle_source in toggles:
            toggle_source.close()
        if not isinstance(pipeline, Pipeline):
            pipeline.close()
        if viewer is not None:
            viewer.close()
        close_view(view)
    for observer in observers:
        if observer is not viewer and not isinstance(observer, (_Recording, _Monitoring, _Viewing)):  # closed above
            observer.close()
    save_sim_record(run, args.out, keypoint_names=hand.keypoint_names, time_offset_s=t0)
    time_text = "" if run.score.time_s is None else f" at {run.score.time_s:.1f} s"
    print(
        f"{task.name}: score {run.score.score:g}{time_text}: {run.score.reason}\n"
        f"{method}: {run.stats.frames} frames ({run.stats.dropped_frames} dropped), {run.stats.ticks} control ticks, "
        f"{run.realtime_factor:.1f}x real time"
    )
    if bad:
        print(f"warning: {bad} bad frames skipped (--on-bad-frame hold): the previous command was held", file=sys.stderr)
    for error in run.stats.errors:
        print(f"warning: {error}", file=sys.stderr)
    written = [str(p) for p in (args.out, args.video, args.mcap) if p is not None]
    print(f"wrote {' and '.join(written)}")
    if run.trace.error:
        stopped = f"respilot teleop: error: {run.trace.error}; the run stopped there ({args.out} holds it up to then)"
        print(stopped, file=sys.stderr)
        return 1
    return 0


class _PassiveViewer:
    """MuJoCo's interactive viewer, synced after each control tick (needs a display)."""

    def __init__(self) -> None:
        self._handle: Any = None

    def __call__(self, simulation: Any, command: Any) -> None:
        if self._handle is None:
            import mujoco.viewer

            self._handle = mujoco.viewer.launch_passive(simulation.model, simulation.data)
        if self._handle.is_running():
            self._handle.sync()

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()


class _Recording:
    """Each tick's command and simulated joints into the MCAP recording."""

    def __init__(self, recorder: Any) -> None:
        self.recorder = recorder

    def __call__(self, simulation: Any, command: Any) -> None:
        self.recorder.write(command)
        self.recorder.write_sim_state(command.time_s, simulation.q)


class _Monitoring:
    """Each tick's command to the live run's status monitor (a source that stalls, a command held)."""

    def __init__(self, monitor: Any) -> None:
        self.monitor = monitor

    def __call__(self, simulation: Any, command: Any) -> None:
        self.monitor.write(command)


class _Viewing:
    """The live view draws each tick's command (the filtered target the simulated hand is driven toward)."""

    def __init__(self, view: Any) -> None:
        self.view = view

    def __call__(self, simulation: Any, command: Any) -> None:
        self.view.write(command)
