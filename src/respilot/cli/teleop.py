"""``respilot teleop``: the real-time pipeline (Algorithm 2, the worker, the 300 Hz filter) on a recording.

The recording is checked before anything runs: ``t`` must increase and be in seconds, the keypoints must
be of the ``--side`` given, scripted toggle times must fall inside the recording (they count from its first
frame), keys need the wall clock, and a constraint distance must be one the fingers can reach. The command
recording keeps the recording's own times and stores, per tick, the command (the filtered target), the
desired configuration q_c it moves toward, and R_c.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from respilot.cli.common import add_hand_options, check_calibration_use, load_hand
from respilot.cli.glove_sim import LIVE_SOURCES, add_glove_options
from respilot.cli.network import add_network_options
from respilot.cli.view_options import add_view_options, chain, close_view, open_view, with_view
from respilot.config.load import METHODS
from respilot.config.pipeline_methods import INTENT_METHODS
from respilot.errors import ConfigError, InvalidInputError, UnknownNameError


def _scripted_toggles(items: list[str], fingers: tuple[str, ...], duration_s: float, t0: float) -> Any:
    from respilot.io.toggles import ScriptedToggles, ToggleEvent

    events = []
    for item in items:
        time_text, _, finger = item.partition(":")
        try:
            time_s = float(time_text)
        except ValueError:
            raise InvalidInputError(f"--toggle takes TIME:FINGER (e.g. 1.5:index), got {item!r}") from None
        if finger not in fingers:
            raise UnknownNameError("constrained finger", finger, fingers)
        if time_s < 0:
            raise InvalidInputError(
                f"--toggle {item}: toggle times count from the recording's first frame and cannot be negative"
            )
        if time_s > duration_s:
            raise InvalidInputError(
                f"--toggle {item}: {time_s:g} s is after the recording ends ({duration_s:.3g} s after its start); "
                f"toggle times count from the recording's first frame (its t = {t0:.6g}), not from t = 0"
            )
        events.append(ToggleEvent(time_s, finger, "scripted"))
    return ScriptedToggles(events)


def _check_distance(hand: Any, distance_m: float) -> None:
    from respilot.constraints import ConstraintProjector

    reach = ConstraintProjector(hand).reachable_distances_m()
    if all(distance_m > 1.05 * high for _, high in reach.values()):  # 5 %: sampling underestimates the range
        widest = ", ".join(f"{f} {high:.3f} m" for f, (_, high) in reach.items())
        raise ConfigError(f"--distance {distance_m:g}: no fingertip can be that far from the thumb tip (at most: {widest})")
    for finger, (low, high) in reach.items():
        if not 0.95 * low <= distance_m <= 1.05 * high:
            print(
                f"warning: --distance {distance_m:g}: the {finger} tip reaches {low:.3f}-{high:.3f} m from the thumb tip",
                file=sys.stderr,
            )


def live_toggles(args: argparse.Namespace, scripted: Any) -> list[Any]:
    """The toggle sources: scripted ones, a pedal, keys."""
    from respilot.io.toggles import EvdevToggles, TerminalToggles

    toggles: list[Any] = list(scripted)
    if args.pedal:
        toggles.append(EvdevToggles(args.pedal, grab=True))
    if args.keys:
        toggles.append(TerminalToggles())
        print("keys 1 / 2 / 3 toggle the index / middle / ring constraint", file=sys.stderr)
    return toggles


def controller_config(args: argparse.Namespace) -> Any:
    """The control loop's settings from --rate, --speed-limit and the filter options."""
    from respilot.pipeline import ControllerConfig
    from respilot.pipeline.one_euro import OneEuroSettings

    tuned = {"--one-euro-min-cutoff": args.one_euro_min_cutoff, "--one-euro-beta": args.one_euro_beta}
    if args.filter == "exponential":
        given = [option for option, value in tuned.items() if value is not None]
        if given:
            raise ConfigError(f"{' and '.join(given)} set the One Euro filter: add --filter one-euro")
        return ControllerConfig(control_rate_hz=args.rate, max_joint_speed_rad_s=args.speed_limit)
    defaults = OneEuroSettings()
    settings = OneEuroSettings(
        min_cutoff_hz=defaults.min_cutoff_hz if args.one_euro_min_cutoff is None else args.one_euro_min_cutoff,
        beta=defaults.beta if args.one_euro_beta is None else args.one_euro_beta,
    )
    return ControllerConfig(
        control_rate_hz=args.rate, max_joint_speed_rad_s=args.speed_limit, filter="one_euro", one_euro=settings
    )


def run(args: argparse.Namespace) -> int:
    from respilot.calibration.file import load_calibration
    from respilot.factory import (
        build_pipeline,
        build_retargeter,
        constraint_for,
        human_hand_of,
        intent_for,
        pipeline_recipe,
        resolve_config,
    )
    from respilot.io.recording import check_side, check_timeline, load_recording
    from respilot.pipeline import Controller, LoopRunner, ProcessWorker, RecordedFrames, RecordingSink

    config = controller_config(args)  # bad filter settings are named before anything is built
    if args.filter != "exponential" and args.sim:
        raise ConfigError("--filter one-euro applies to runs without --sim (the simulated hand's loop filters exponentially)")
    hand = load_hand(args)
    # a task's scripted operator comes with its calibration: Res-GP by default there too
    scripted_task = args.sim and args.recording is None and args.source == "recording"
    method = args.method or ("resgp" if args.calibration or scripted_task else "hkvm")
    check_calibration_use(method, args.calibration)
    if args.viewer:
        if not args.sim:
            raise ConfigError("--viewer shows the simulated hand: it needs --sim TASK")
        args.realtime = True
    if args.keys and not args.realtime:
        raise ConfigError("--keys needs --realtime: without it the recording replays faster than anyone can type")
    if not (np.isfinite(args.distance) and args.distance > 0):
        raise ConfigError(f"--distance must be a positive distance in metres, got {args.distance}")
    _check_distance(hand, args.distance)
    live = args.source in LIVE_SOURCES
    if live:
        if args.recording is not None:
            raise ConfigError(f"--source {args.source} reads frames live: drop --recording")
        if args.duration is None or not args.duration > 0:
            raise ConfigError(f"--source {args.source} needs --duration SECONDS (how long to run)")
        args.realtime = True
    elif args.recording is None and not args.sim:
        raise ConfigError(
            "teleop needs --recording (or --source zenoh, or --sim TASK, which plays the task's scripted operator without one)"
        )
    if args.video is not None and not args.sim:
        raise ConfigError("--video records the simulated hand: it needs --sim TASK")
    if args.sim:
        from respilot.sim.tasks import get_task

        get_task(args.sim)  # an unknown task is named before anything is built
    calibration = load_calibration(args.calibration, hand=hand) if args.calibration else None
    scripted = args.sim and args.recording is None and not live
    if scripted and calibration is None and method in ("resgp", *INTENT_METHODS, "joint", "gp", "nn", "resnn"):
        from respilot.sim.run import task_calibration

        print("calibrating the task scripts' synthetic operator (a few seconds) ...", file=sys.stderr, flush=True)
        calibration = task_calibration(hand)
    in_process = args.realtime and args.worker == "process"
    pipeline: object
    if in_process:  # built in the worker process; this one only needs the settings' human model
        settings = resolve_config(method, preset=args.preset, calibration=calibration)
        human, needs_angles = human_hand_of(settings), True
        recipe = pipeline_recipe(
            method, hand, preset=args.preset, calibration=calibration, distance_m=args.distance, constrained=args.constrain
        )
    else:
        retargeter = build_retargeter(method, hand, preset=args.preset, calibration=calibration)
        human, needs_angles = retargeter.human_hand, retargeter.needs_glove_angles
        intent, constraint = intent_for(method, calibration, hand), constraint_for(method, args.distance)
        pipeline = build_pipeline(retargeter, constrained=args.constrain, constraint=constraint, intent=intent)
    if live:
        from respilot.cli.teleop_live import run_live

        return run_live(args, hand, method, ProcessWorker(recipe) if in_process else pipeline)
    if args.recording is None:
        from respilot.cli.teleop_sim import run_sim

        return run_sim(args, hand, method, pipeline if not in_process else ProcessWorker(recipe), None, live_toggles(args, ()))
    source = load_recording(args.recording)
    check_timeline(source, args.recording)
    check_side(source, args.side, args.recording)
    recording = source.completed(human, side=args.side, derive_angles=needs_angles)
    frames, bad = [], 0
    for i in range(len(recording)):
        try:
            frames.append(recording.frame(i, side=args.side))
        except InvalidInputError as error:
            if args.on_bad_frame == "error":
                raise InvalidInputError(
                    f"{args.recording}: frame {i} (t = {recording.t_s[i]:.6g}): {error}; pass --on-bad-frame hold to skip "
                    "such frames (the previous command is held)"
                ) from None
            bad += 1
    if not frames:
        raise InvalidInputError(f"{args.recording}: no usable frame")
    fingers = tuple(f for f in hand.fingertips if f != "thumb")
    t0, duration = float(source.t_s[0]), float(source.t_s[-1] - source.t_s[0])
    toggles = live_toggles(args, [_scripted_toggles(args.toggle, fingers, duration, t0)] if args.toggle else [])
    if args.sim:
        from respilot.cli.teleop_sim import run_sim

        worker = ProcessWorker(recipe) if in_process else pipeline
        return run_sim(args, hand, method, worker, RecordedFrames(frames), toggles, duration_s=duration, t0=t0, bad=bad)
    if in_process:
        print("starting the retargeting worker process ...", file=sys.stderr, flush=True)
        pipeline = ProcessWorker(recipe)
    sink: Any = RecordingSink(args.out, hand.joint_names, fingers=fingers, time_offset_s=t0)
    recorder = None
    if args.mcap is not None:
        from respilot.pipeline import FanOutSink
        from respilot.recording import McapRecorder

        recorder = McapRecorder(args.mcap, hand.joint_names, fingers, side=args.side)
        sink = FanOutSink(sink, recorder)
    view = open_view(args, hand)
    if view is not None and not args.realtime:
        print("warning: --view without --realtime: the run goes faster than real time; the page shows its end", file=sys.stderr)
    from respilot.transport.status import StatusMonitor, print_status

    # not a sink: it tells only the pinch intent's changes (printed, and recorded with --mcap)
    intent_status = StatusMonitor(None, [print_status()] + ([recorder.write_status] if recorder is not None else []))
    runner = LoopRunner(
        Controller(hand, config),
        pipeline,  # type: ignore[arg-type]
        RecordedFrames(frames),
        with_view(sink, view),
        toggles=toggles,
        on_result=chain(recorder, None if view is None else view.on_result, intent_status.on_result),
        on_frame=chain(None if recorder is None else recorder.write_frame, None if view is None else view.on_frame),
    )
    try:
        stats = runner.run(duration_s=duration + 2.0 / args.rate, realtime=args.realtime)  # the last frame gets a tick
    finally:
        for toggle_source in toggles:
            toggle_source.close()
        if in_process:
            pipeline.close()  # type: ignore[attr-defined]
        close_view(view)
    report(args, method, stats, bad)
    return 0


def report(args: argparse.Namespace, method: str, stats: Any, bad: int) -> None:
    totals = np.array([r.timings.total_ms for r in stats.results]) if stats.results else np.zeros(1)
    statuses: dict[str, int] = {}
    for result in stats.results:
        statuses[str(result.status)] = statuses.get(str(result.status), 0) + 1
    toggled = sum(len(r.toggles) for r in stats.results)
    print(
        f"{method}: {stats.frames} frames ({stats.dropped_frames} dropped), {stats.ticks} control ticks at {args.rate:g} Hz, "
        f"{toggled} toggles; pipeline median {np.median(totals):.3f} ms, p99 {np.percentile(totals, 99):.3f} ms; "
        f"statuses {statuses}"
    )
    if args.realtime:
        print(f"ticks late: median {stats.tick_late.percentile(50):.3f} ms, p99 {stats.tick_late.percentile(99):.3f} ms")
    if bad:
        print(f"warning: {bad} bad frames skipped (--on-bad-frame hold): the previous command was held", file=sys.stderr)
    if stats.late_ticks:
        print(f"warning: {stats.late_ticks} control ticks ran more than a period late", file=sys.stderr)
    for error in stats.errors:
        print(f"warning: {error}", file=sys.stderr)
    held = [r for r in stats.results if str(r.status) == "held"]
    for result in held[:5]:
        print(f"warning: frame t={result.frame_timestamp_s:.3f} s held: {result.message}", file=sys.stderr)
    infeasible = sum(1 for r in stats.results if str(r.status) == "infeasible")
    if infeasible:
        print(f"warning: the constraints could not be met in {infeasible} frames (status infeasible)", file=sys.stderr)
    print(f"wrote {args.out}" + (f" and {args.mcap}" if args.mcap is not None else ""))


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    teleop = commands.add_parser("teleop", help="run the real-time pipeline (Algorithm 2 + filter) on a recording")
    # "-1:index" is a (bad) toggle, not an option: let it through to the check that says why
    teleop._negative_number_matcher = re.compile(r"^-\d+(\.\d*)?(:\w*)?$|^-\.\d+(:\w*)?$")
    teleop.add_argument("--recording", type=Path, help="operator recording (.npz or .npy, as for retarget); with --sim, optional")
    teleop.add_argument(
        "--out",
        type=Path,
        required=True,
        help="command recording to write (.npz: t, q, q_c, status, constrained, joint_names; with --sim also the "
        "simulated joints, torques, object poses and the task score)",
    )
    teleop.add_argument(
        "--method",
        choices=(*METHODS, *INTENT_METHODS),
        help="method (default: resgp with --calibration, else hkvm; resgp_intent: Res-GP with pinch intent; "
        "resgp_grasp: the same, two fingers at once)",
    )
    teleop.add_argument("--preset", help="settings instead of the method's shipped preset (a name or a YAML file)")
    teleop.add_argument("--calibration", type=Path, help="operator calibration file (for joint and the learned methods)")
    teleop.add_argument(
        "--toggle",
        nargs="+",
        metavar="TIME:FINGER",
        help="scripted constraint toggles, seconds from the recording's first frame, e.g. 1.5:index 4:index",
    )
    teleop.add_argument("--keys", action="store_true", help="toggle with keys 1/2/3 in this terminal (needs --realtime)")
    teleop.add_argument("--pedal", type=Path, help="toggle with a foot pedal: its /dev/input/eventN device")
    teleop.add_argument("--constrain", nargs="*", default=[], metavar="FINGER", help="fingers constrained from the start")
    teleop.add_argument(
        "--distance", type=float, default=0.01, help="fingertip-to-thumb distance of a constraint [m] (default 0.01)"
    )
    teleop.add_argument(
        "--side", choices=("right", "left"), default="right", help="which hand the keypoints show (default right)"
    )
    teleop.add_argument(
        "--on-bad-frame",
        choices=("error", "hold"),
        default="error",
        help="a frame with NaN/out-of-range data: stop with an error naming it (default) or skip it, holding the command",
    )
    teleop.add_argument("--rate", type=float, default=300.0, help="control rate [Hz] (default 300)")
    teleop.add_argument("--speed-limit", type=float, help="per-joint command speed limit [rad/s]")
    teleop.add_argument(
        "--filter",
        choices=("exponential", "one-euro"),
        default="exponential",
        help="command filter: the paper's exponential filter (default; 0.33 s time constant) or the speed-adaptive "
        "One Euro filter (smooth at rest, little lag on fast motions)",
    )
    teleop.add_argument(
        "--one-euro-min-cutoff", type=float, metavar="HZ", help="with --filter one-euro: its cutoff at rest [Hz] (default 0.4)"
    )
    teleop.add_argument(
        "--one-euro-beta",
        type=float,
        metavar="HZ_PER_RAD_S",
        help="with --filter one-euro: how fast its cutoff rises with joint speed [Hz per rad/s] (default 1.2)",
    )
    teleop.add_argument(
        "--realtime",
        action="store_true",
        help="run on the wall clock (the pipeline apart from the control loop), not as fast as possible",
    )
    teleop.add_argument(
        "--worker",
        choices=("process", "thread"),
        default="process",
        help="with --realtime: the pipeline in a worker process (default: a slow solve cannot delay a tick) or a thread",
    )
    teleop.add_argument(
        "--sim",
        metavar="TASK",
        choices=("rot_h", "rot_v", "p_to_q", "wrench", "card", "pivot"),
        help="drive the simulated hand in a task scene (MuJoCo): rot_h, rot_v, p_to_q, wrench, card, pivot; without "
        "--recording the task's scripted operator plays (its pedal presses too, unless --no-script-pedal)",
    )
    teleop.add_argument(
        "--source",
        choices=("recording", *LIVE_SOURCES),
        default="recording",
        help="where frames come from: --recording (default); zenoh (respilot/<robot>/hand_frame and /toggle, e.g. from "
        "respilot replay, respilot track or your own publisher); manus-ros2 (a Manus glove's ROS 2 topic over Zenoh, "
        "--manus-topic); manus-jsonl (a JSON-lines glove stream, --glove-stream). Live sources run on the wall clock for "
        "--duration seconds (toggles still come from respilot/<robot>/toggle); needs respilot[net]",
    )
    teleop.add_argument("--duration", type=float, help="with a live --source: how long to run [s]")
    teleop.add_argument(
        "--publish",
        action="store_true",
        help="with a live --source: publish each command on respilot/<robot>/command (and as a ROS 2 JointState with "
        "--joint-state-topic)",
    )
    teleop.add_argument(
        "--joint-state-topic",
        default="",
        metavar="TOPIC",
        help="with --publish: also publish sensor_msgs/JointState on this ROS 2 topic's rmw_zenoh key (e.g. joint_states)",
    )
    teleop.add_argument(
        "--fixed-grid",
        action="store_true",
        help="with a live --source (no --sim): tick only on the 300 Hz grid; by default the loop also ticks as soon as a "
        "frame's result is ready, so a frame reaches the robot about a solve later instead of up to two periods later",
    )
    add_network_options(teleop)
    add_glove_options(teleop)
    add_view_options(teleop)
    teleop.add_argument(
        "--mcap",
        type=Path,
        help="also record the run as MCAP with ROS 2 messages (commands, q_c, q_d, frames, R_c, timings, status; "
        "q_sim with --sim), readable without respilot; needs respilot[net]",
    )
    teleop.add_argument("--video", type=Path, help="with --sim: write an MP4 (or a .png strip) of the run, headless")
    teleop.add_argument(
        "--viewer", action="store_true", help="with --sim: MuJoCo's interactive viewer (needs a display; implies --realtime)"
    )
    teleop.add_argument(
        "--no-script-pedal", action="store_true", help="with --sim and no recording: play the script without its pedal presses"
    )
    add_hand_options(teleop)
    teleop.set_defaults(run=run)
