"""``respilot teleop``: the real-time pipeline (Algorithm 2, the worker, the 300 Hz filter) on a recording."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from respilot.cli.common import add_hand_options, load_hand
from respilot.config.load import METHODS
from respilot.errors import InvalidInputError, UnknownNameError


def run(args: argparse.Namespace) -> int:
    from respilot.calibration.file import load_calibration
    from respilot.factory import build_pipeline, build_retargeter, human_hand_of, pipeline_recipe, resolve_config
    from respilot.io.recording import load_recording
    from respilot.io.toggles import EvdevToggles, ScriptedToggles, TerminalToggles, ToggleEvent
    from respilot.pipeline import Controller, ControllerConfig, LoopRunner, ProcessWorker, RecordedFrames, RecordingSink

    hand = load_hand(args)
    method = args.method or ("resgp" if args.calibration else "hkvm")
    calibration = load_calibration(args.calibration, hand=hand) if args.calibration else None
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
        pipeline = build_pipeline(retargeter, distance_m=args.distance, constrained=args.constrain)
    recording = load_recording(args.recording).completed(human, derive_angles=needs_angles)
    frames = [recording.frame(i) for i in range(len(recording))]
    fingers = tuple(f for f in hand.fingertips if f != "thumb")
    toggles: object = None
    if args.pedal:
        toggles = EvdevToggles(args.pedal, grab=True)
    elif args.keys:
        toggles = TerminalToggles()
        print("keys 1 / 2 / 3 toggle the index / middle / ring constraint", file=sys.stderr)
    elif args.toggle:
        events = []
        for item in args.toggle:
            time_text, _, finger = item.partition(":")
            try:
                events.append(ToggleEvent(float(time_text), finger, "scripted"))
            except ValueError:
                raise InvalidInputError(f"--toggle takes TIME:FINGER (e.g. 1.5:index), got {item!r}") from None
            if finger not in fingers:
                raise UnknownNameError("constrained finger", finger, fingers)
        toggles = ScriptedToggles(events)
    if in_process:
        print("starting the retargeting worker process ...", file=sys.stderr, flush=True)
        pipeline = ProcessWorker(recipe)
    config = ControllerConfig(control_rate_hz=args.rate, max_joint_speed_rad_s=args.speed_limit)
    sink = RecordingSink(args.out, hand.joint_names)
    duration = float(recording.t_s[-1] - recording.t_s[0]) + 2.0 / args.rate  # the last frame gets a tick
    runner = LoopRunner(Controller(hand, config), pipeline, RecordedFrames(frames), sink, toggles=toggles)  # type: ignore[arg-type]
    try:
        stats = runner.run(duration_s=duration, realtime=args.realtime)
    finally:
        if toggles is not None:
            toggles.close()  # type: ignore[attr-defined]
        if in_process:
            pipeline.close()  # type: ignore[attr-defined]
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
    if stats.late_ticks:
        print(f"warning: {stats.late_ticks} control ticks ran more than a period late", file=sys.stderr)
    for error in stats.errors:
        print(f"warning: {error}", file=sys.stderr)
    held = [r for r in stats.results if str(r.status) == "held"]
    for result in held[:5]:
        print(f"warning: frame t={result.frame_timestamp_s:.3f} s held: {result.message}", file=sys.stderr)
    print(f"wrote {args.out}")
    return 0


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    teleop = commands.add_parser("teleop", help="run the real-time pipeline (Algorithm 2 + filter) on a recording")
    teleop.add_argument("--recording", type=Path, required=True, help="operator recording (.npz, as for retarget)")
    teleop.add_argument("--out", type=Path, required=True, help="command recording to write (.npz: t, q, status, joint_names)")
    teleop.add_argument("--method", choices=tuple(METHODS), help="method (default: resgp with --calibration, else hkvm)")
    teleop.add_argument("--preset", help="settings instead of the method's shipped preset (a name or a YAML file)")
    teleop.add_argument("--calibration", type=Path, help="operator calibration file (for the learned methods)")
    teleop.add_argument("--toggle", nargs="+", metavar="TIME:FINGER", help="scripted constraint toggles, e.g. 1.5:index 4:index")
    teleop.add_argument("--keys", action="store_true", help="toggle with keys 1/2/3 in this terminal (use with --realtime)")
    teleop.add_argument("--pedal", type=Path, help="toggle with a foot pedal: its /dev/input/eventN device")
    teleop.add_argument("--constrain", nargs="*", default=[], metavar="FINGER", help="fingers constrained from the start")
    teleop.add_argument("--distance", type=float, default=0.01, help="fingertip-to-thumb distance of a constraint [m]")
    teleop.add_argument("--rate", type=float, default=300.0, help="control rate [Hz] (default 300)")
    teleop.add_argument("--speed-limit", type=float, help="per-joint command speed limit [rad/s]")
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
    add_hand_options(teleop)
    teleop.set_defaults(run=run)
