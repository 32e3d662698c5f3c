"""The ``respilot`` command.

    respilot bench [--json PATH] [--frames N] [--seed S] [--only NAME ...]
    respilot retarget IN.npz --out OUT.npz [--method hkvm] [--hand NAME | --urdf PATH --hand-yaml PATH]
    respilot calibrate (--synthetic | --recording REC.npz) --out CALIBRATION.json
    respilot calibration-sheet --out docs/calibration_poses.png
    respilot teleop --recording SESSION.npz [--calibration FILE] --out COMMANDS.npz [--toggle 1.5:index ...]
    respilot evaluate workspace [--operators 5] [--out DIR] [--quick]
    respilot demo [--out build/demo] [--quick]
    respilot hands

Errors from bad input are printed as one line naming what was wrong, with exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from respilot import __version__
from respilot.errors import ConfigError, InvalidInputError, RespilotError, UnknownNameError
from respilot.hands.human import HumanHand
from respilot.io.atomic import write_text_atomic
from respilot.progress import Progress

PROGRESS_MIN_FRAMES = 200
# The evaluation's eight methods (respilot.evaluation.workspace_eval.METHODS, kept here so that --help
# does not import the evaluation; a test checks the two agree).
EVALUATED_METHODS = ("joint", "ik", "hkvm", "dexpilot", "nn", "gp", "resnn", "resgp")


def _load_hand(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from respilot.hands.robot import RobotHand

    if args.urdf or args.hand_yaml:
        if not (args.urdf and args.hand_yaml):
            raise InvalidInputError("--urdf and --hand-yaml go together")
        return RobotHand.from_files(args.urdf, args.hand_yaml)
    return RobotHand.load(args.hand)


def _cmd_bench(args: argparse.Namespace) -> int:
    from respilot.bench.runner import format_report, plot_pipeline_timing, run_benchmarks, write_report

    hand = _load_hand(args)
    report = run_benchmarks(
        names=args.only,
        n_frames=args.frames,
        seed=args.seed,
        hand=hand,
        progress=lambda name: print(f"running {name} ...", file=sys.stderr, flush=True),
    )
    print(format_report(report))
    if args.json:
        write_report(report, args.json)
        print(f"wrote {args.json}", file=sys.stderr)
        plot = plot_pipeline_timing(report, args.json.with_name(args.json.stem + "_pipeline.png"))
        if plot is not None:
            print(f"wrote {plot}", file=sys.stderr)
    return 0


def _cmd_retarget(args: argparse.Namespace) -> int:
    from respilot.io.recording import load_recording, save_retargeted
    from respilot.retarget.base import Status
    from respilot.retarget.registry import build_retargeter

    recording = load_recording(args.input)
    hand = _load_hand(args)
    retargeter = build_retargeter(args.method, hand, preset=args.preset, calibration=args.calibration)
    human = getattr(getattr(retargeter, "hkvm", retargeter), "human_hand", None)
    recording = recording.completed(
        human if human is not None else HumanHand(), side=args.side, derive_angles=retargeter.needs_glove_angles
    )
    n = len(recording)
    q = np.empty((n, hand.n_joints))
    cost = np.empty(n)
    time_ms = np.empty(n)
    status: list[str] = []
    held = 0
    enabled = not args.no_progress and n >= PROGRESS_MIN_FRAMES
    with Progress(n, f"retarget {args.method}", enabled=enabled) as bar:
        for i in range(n):
            try:
                frame = recording.frame(i, side=args.side)
            except InvalidInputError as error:
                if args.on_bad_frame == "error":
                    raise InvalidInputError(f"{args.input}: frame {i}: {error}") from None
                q[i] = q[i - 1] if i else hand.clip(np.zeros(hand.n_joints))
                cost[i], time_ms[i] = np.nan, 0.0
                status.append(str(Status.HELD))
                held += 1
                bar.update()
                continue
            result = retargeter.retarget(frame)
            q[i], cost[i], time_ms[i] = result.q, result.cost, result.time_ms
            status.append(str(result.status))
            bar.update()
    save_retargeted(
        args.out,
        q=q,
        joint_names=hand.joint_names,
        status=status,
        cost=cost,
        time_ms=time_ms,
        t_s=recording.t_s,
        method=args.method,
    )
    summary = f"retargeted {n} frames with {args.method}: median {np.median(time_ms):.3f} ms/frame"
    if held:
        summary += f", {held} bad frames held at the previous command"
    print(f"{summary}; wrote {args.out}")
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from respilot.calibration.file import save_calibration
    from respilot.calibration.fit import calibrate
    from respilot.calibration.operator import SyntheticOperator
    from respilot.calibration.poses import load_pose_library
    from respilot.calibration.recording import make_samples

    hand = _load_hand(args)
    library = load_pose_library(args.library, hand=hand)
    say = (lambda text: None) if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    if args.synthetic:
        operator = SyntheticOperator(
            name=args.operator_name or f"synthetic-{args.operator_seed}",
            hand_length_m=args.hand_length,
            hand_breadth_m=args.hand_breadth,
            seed=args.operator_seed,
            matching_error_deg=args.matching_error_deg,
        )
        say(f"synthetic operator {operator.name}: hand {operator.hand_length_m:.3f} x {operator.hand_breadth_m:.3f} m")
        for i, pose in enumerate(library.poses, start=1):
            say(f"  pose {i:2d}/{len(library)} {pose.id:<18} active: {', '.join(pose.active_fingers)}")
        samples = operator.calibrate(library)
        who = {
            "name": operator.name,
            "synthetic": True,
            "seed": operator.seed,
            "hand_length_m": operator.hand_length_m,
            "hand_breadth_m": operator.hand_breadth_m,
            "matching_error_deg": operator.matching_error_deg,
        }
    else:
        samples = _recorded_samples(args.recording, library, make_samples)
        who = {"name": args.operator_name or Path(args.recording).stem, "synthetic": False, "recording": str(args.recording)}
        say(f"recorded calibration {args.recording}: {len(samples)} poses")
    say(f"fitting one GP per finger ({args.fitter}) ...")
    calibration = calibrate(
        samples, hand, library, operator=who, fitter=args.fitter, seed=args.seed, progress=lambda t: say("  " + t)
    )
    save_calibration(calibration, args.out)
    for warning in calibration.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    seconds = sum(m.fit_seconds for m in calibration.residual.values())
    lml = ", ".join(f"{f} {m.log_marginal_likelihood:.1f}" for f, m in calibration.residual.items())
    print(f"calibrated {who['name']} on {len(samples)} poses; Res-GP fit {seconds:.2f} s; log marginal likelihood {lml}")
    print(f"wrote {args.out}")
    return 0


def _recorded_samples(path: Path, library, make_samples):  # type: ignore[no-untyped-def]
    """Samples from a recorded calibration: pose_ids (P,), glove_angles (P, 20) [rad], optional keypoints (P, 21, 3)."""
    from respilot.frames import canonicalize_keypoints

    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise InvalidInputError(f"calibration recording {path} cannot be read: {error}") from None
    with archive:
        missing = [key for key in ("pose_ids", "glove_angles") if key not in archive.files]
        if missing:
            raise InvalidInputError(f"calibration recording {path} lacks {missing} (it has {archive.files})")
        pose_ids = [str(p) for p in archive["pose_ids"]]
        angles = np.asarray(archive["glove_angles"], dtype=np.float64)
        keypoints = canonicalize_keypoints(archive["keypoints"]) if "keypoints" in archive.files else None
    return make_samples(library, pose_ids, angles, keypoints)


def _cmd_sheet(args: argparse.Namespace) -> int:
    from respilot.calibration.poses import load_pose_library
    from respilot.calibration.sheet import render_contact_sheet

    hand = _load_hand(args)
    path = render_contact_sheet(args.out, library=load_pose_library(args.library, hand=hand), hand=hand)
    print(f"wrote {path}")
    return 0


def _cmd_teleop(args: argparse.Namespace) -> int:
    from respilot.constraints import ConstraintConfig, ConstraintProjector
    from respilot.io.recording import load_recording
    from respilot.io.toggles import ConstraintToggles, EvdevToggles, ScriptedToggles, TerminalToggles, ToggleEvent
    from respilot.pipeline import Controller, ControllerConfig, LoopRunner, Pipeline, RecordedFrames, RecordingSink
    from respilot.retarget.registry import build_retargeter

    hand = _load_hand(args)
    method = args.method or ("resgp" if args.calibration else "hkvm")
    retargeter = build_retargeter(method, hand, calibration=args.calibration)
    recording = load_recording(args.recording)
    human = getattr(getattr(retargeter, "hkvm", retargeter), "human_hand", None)
    recording = recording.completed(human if human is not None else HumanHand(), derive_angles=retargeter.needs_glove_angles)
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
    pipeline = Pipeline(
        retargeter,
        ConstraintProjector(hand, ConstraintConfig(distance_m=args.distance)),
        ConstraintToggles(fingers, initial=args.constrain),
    )
    config = ControllerConfig(control_rate_hz=args.rate, max_joint_speed_rad_s=args.speed_limit)
    sink = RecordingSink(args.out, hand.joint_names)
    duration = float(recording.t_s[-1] - recording.t_s[0]) + 2.0 / args.rate  # the last frame gets a tick
    runner = LoopRunner(Controller(pipeline, config), RecordedFrames(frames), sink, toggles=toggles)  # type: ignore[arg-type]
    try:
        stats = runner.run(duration_s=duration, realtime=args.realtime)
    finally:
        if toggles is not None:
            toggles.close()  # type: ignore[attr-defined]
    totals = np.array([r.timings.total_ms for r in stats.results]) if stats.results else np.zeros(1)
    statuses: dict[str, int] = {}
    for result in stats.results:
        statuses[str(result.status)] = statuses.get(str(result.status), 0) + 1
    toggled = sum(len(r.toggles) for r in stats.results)
    print(
        f"{method}: {stats.frames} frames, {stats.ticks} control ticks at {args.rate:g} Hz, {toggled} toggles; "
        f"pipeline median {np.median(totals):.3f} ms, p99 {np.percentile(totals, 99):.3f} ms; statuses {statuses}"
    )
    if stats.late_ticks:
        print(f"warning: {stats.late_ticks} control ticks ran late", file=sys.stderr)
    for error in stats.errors:
        print(f"warning: frame not processed (command held): {error}", file=sys.stderr)
    print(f"wrote {args.out}")
    return 0


def _evaluate_workspace(args: argparse.Namespace, hand, profiles, out: Path, keep=None) -> list:  # type: ignore[no-untyped-def]
    from respilot.evaluation.workspace_eval import METHODS, HandSource, evaluate_operator, evaluate_operators

    methods = tuple(args.methods) if getattr(args, "methods", None) else METHODS
    epochs = 1000 if args.quick else None
    say = lambda t: print(t, file=sys.stderr, flush=True)  # noqa: E731
    jobs = getattr(args, "jobs", None) or 1
    if keep is not None or jobs == 1:  # in this process (the demo keeps the retargeters it built)
        evaluations = [
            evaluate_operator(profile, hand, methods=methods, nn_epochs=epochs, progress=say, keep=keep) for profile in profiles
        ]
    else:
        source = HandSource(name=args.hand, urdf=_str_or_none(args.urdf), hand_yaml=_str_or_none(args.hand_yaml))
        evaluations = evaluate_operators(profiles, source, methods=methods, nn_epochs=epochs, jobs=jobs, progress=say)
    _report_evaluations(evaluations, out)
    return evaluations


def _report_evaluations(evaluations: list[dict], out: Path) -> None:
    """Write Tables 1-2 (md, csv, json, png) to ``out`` and print them."""
    from respilot.evaluation.report import markdown_tables, write_workspace_report

    paths = write_workspace_report(evaluations, out)
    print(markdown_tables(evaluations))
    for path in paths:
        print(f"wrote {path}", file=sys.stderr)


def _str_or_none(value: object) -> str | None:
    return None if value is None else str(value)


def _default_jobs() -> int:
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from respilot.evaluation.operators import paper_operators

    hand = _load_hand(args)
    if args.recording or args.calibration:
        return _evaluate_recordings(args, hand)
    profiles = paper_operators(seed=args.seed)[: args.operators]
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {args.jobs}")
    args.jobs = args.jobs or _default_jobs()
    _evaluate_workspace(args, hand, profiles, args.out)
    return 0


def _evaluate_recordings(args: argparse.Namespace, hand) -> int:  # type: ignore[no-untyped-def]
    from respilot.evaluation.workspace_eval import METHODS, evaluate_recording

    recordings, calibrations, names = args.recording or [], args.calibration or [], args.name or []
    if len(recordings) != len(calibrations):
        raise ConfigError(
            f"give one --calibration per --recording (got {len(recordings)} recordings, {len(calibrations)} calibrations)"
        )
    if names and len(names) != len(recordings):
        raise ConfigError(f"give one --name per --recording or none (got {len(names)} names, {len(recordings)} recordings)")
    methods = tuple(args.methods) if args.methods else METHODS
    evaluations = []
    for k, (recording, calibration) in enumerate(zip(recordings, calibrations, strict=True)):
        say = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
        evaluation = evaluate_recording(
            recording,
            calibration,
            hand,
            name=names[k] if names else None,
            side=args.side,
            methods=methods,
            nn_epochs=1000 if args.quick else None,
            progress=say,
        )
        if evaluation["skipped_frames"]:
            say(f"  {recording}: {evaluation['skipped_frames']} unusable frames left out")
        evaluations.append(evaluation)
    _report_evaluations(evaluations, args.out)
    return 0


def _cmd_qualitative(args: argparse.Namespace) -> int:
    from respilot.evaluation.qualitative import render_qualitative
    from respilot.evaluation.workspace_eval import METHODS

    hand = _load_hand(args)
    methods = tuple(args.methods) if args.methods else METHODS
    path = render_qualitative(args.out, hand=hand, methods=methods, nn_epochs=1000 if args.quick else None)
    print(f"wrote {path}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    import time as _time

    from respilot.bench.runner import format_report, plot_pipeline_timing, run_benchmarks, write_report
    from respilot.calibration.file import save_calibration
    from respilot.calibration.poses import load_pose_library
    from respilot.evaluation.operators import paper_operators
    from respilot.evaluation.report import markdown_tables

    start = _time.perf_counter()
    hand = _load_hand(args)
    out: Path = args.out
    profile = paper_operators()[2]  # the middle-sized operator of the five
    say = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    size = f"{100 * profile.operator.hand_length_m:.1f} cm long, {100 * profile.width_m:.1f} cm wide"
    say(f"[demo] operator {profile.name}: hand {size}")
    library = load_pose_library(hand=hand)
    say("[demo] calibration, then the workspace comparison of the retargeters on the operator's sweep")
    kept: dict = {}
    evaluations = _evaluate_workspace(args, hand, [profile], out, keep=kept)
    calibration = kept["calibration"]
    save_calibration(calibration, out / "calibration.json")
    from respilot.evaluation.qualitative import render_qualitative

    say("[demo] qualitative figure")
    render_qualitative(out / "qualitative.png", profile=profile, hand=hand, retargeters=kept["retargeters"])
    say("[demo] timing benchmark")
    report = run_benchmarks(n_frames=args.frames, hand=hand, progress=lambda name: say(f"[demo]   {name}"))
    write_report(report, out / "bench.json")
    plot_pipeline_timing(report, out / "bench_pipeline.png")
    text = [
        "# respilot demo report",
        "",
        f"Operator {profile.name} (synthetic): hand length {100 * profile.operator.hand_length_m:.1f} cm, "
        f"width {100 * profile.width_m:.1f} cm; calibrated on the {len(library)} poses of {library.id} "
        f"(`calibration.json`, Res-GP fit {sum(m.fit_seconds for m in calibration.residual.values()):.2f} s).",
        "",
        markdown_tables(evaluations),
        "![workspace](workspace.png)",
        "",
        "![qualitative comparison](qualitative.png)",
        "",
        "## Timing (`bench.json`)",
        "",
        "```",
        format_report(report),
        "```",
        "",
        "![pipeline timing](bench_pipeline.png)",
        "",
        f"Generated in {_time.perf_counter() - start:.0f} s by `respilot demo`.",
    ]
    write_text_atomic(out / "README.md", "\n".join(text) + "\n")
    print(f"demo report: {out / 'README.md'} ({_time.perf_counter() - start:.0f} s)")
    return 0


def _cmd_hands(args: argparse.Namespace) -> int:
    from respilot.hands.robot import RobotHand, builtin_hands

    for name in builtin_hands():
        hand = RobotHand.load(name)
        fingers = ", ".join(f"{finger}={len(range(*s.indices(hand.n_joints)))}" for finger, s in hand.fingers.items())
        print(f"{name}: {hand.n_joints} joints ({fingers}); keypoints: {', '.join(hand.keypoint_names)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from respilot.bench.runner import BENCHMARKS

    parser = argparse.ArgumentParser(prog="respilot", description="Retarget a human hand to a robot hand (ResPilot).")
    parser.add_argument("--version", action="version", version=f"respilot {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    def add_hand_options(command: argparse.ArgumentParser) -> None:
        command.add_argument("--hand", default="allegro_right", help="built-in robot hand (default: allegro_right)")
        command.add_argument("--urdf", type=Path, help="URDF of another hand (with --hand-yaml)")
        command.add_argument("--hand-yaml", type=Path, help="hand description YAML of another hand (with --urdf)")

    bench = commands.add_parser("bench", help="time the retargeters on a seeded 2,000-frame trajectory")
    bench.add_argument("--json", type=Path, help="write the results as JSON to this path")
    bench.add_argument("--frames", type=int, default=2000, help="trajectory length (default: 2000)")
    bench.add_argument("--seed", type=int, default=0, help="trajectory seed (default: 0)")
    bench.add_argument("--only", nargs="+", choices=sorted(BENCHMARKS), help="run only these benchmarks")
    add_hand_options(bench)
    bench.set_defaults(run=_cmd_bench)

    retarget = commands.add_parser("retarget", help="retarget a recorded sequence (.npz) offline")
    retarget.add_argument("input", type=Path, help="recording with keypoints (T,21,3) [m] and/or glove_angles (T,20) [rad]")
    retarget.add_argument("--out", type=Path, required=True, help="output .npz (q, joint_names, status, cost, time_ms, t)")
    retarget.add_argument("--method", default="hkvm", help="retargeting method (default: hkvm)")
    retarget.add_argument("--preset", type=Path, help="preset YAML overriding the method's shipped preset")
    retarget.add_argument("--calibration", type=Path, help="operator calibration file (for --method resgp / gp)")
    retarget.add_argument("--side", choices=("right", "left"), default="right", help="which hand the keypoints show")
    retarget.add_argument(
        "--on-bad-frame",
        choices=("error", "hold"),
        default="error",
        help="a frame with NaN/out-of-range data: stop with an error (default) or hold the previous command",
    )
    retarget.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_hand_options(retarget)
    retarget.set_defaults(run=_cmd_retarget)

    calibrate = commands.add_parser("calibrate", help="calibrate an operator on the 24 poses and fit Res-GP")
    source = calibrate.add_mutually_exclusive_group(required=True)
    source.add_argument("--synthetic", action="store_true", help="a synthetic operator matches the poses")
    source.add_argument(
        "--recording", type=Path, help="recorded calibration .npz: pose_ids, glove_angles [rad], optional keypoints"
    )
    calibrate.add_argument("--out", type=Path, required=True, help="calibration file to write (JSON)")
    calibrate.add_argument("--library", default="allegro_right_v2", help="calibration pose library (default: allegro_right_v2)")
    calibrate.add_argument(
        "--fitter", choices=("lbfgs", "adam"), default="lbfgs", help="GP fitter: lbfgs (fast) or adam (the paper's)"
    )
    calibrate.add_argument("--seed", type=int, default=0, help="fitter seed (restarts / Adam initialisation)")
    calibrate.add_argument("--operator-name", help="name stored in the calibration file")
    calibrate.add_argument("--operator-seed", type=int, default=0, help="synthetic operator: personal range and errors")
    calibrate.add_argument("--hand-length", type=float, default=0.19, help="synthetic operator: hand length [m]")
    calibrate.add_argument("--hand-breadth", type=float, default=0.085, help="synthetic operator: hand breadth [m]")
    calibrate.add_argument("--matching-error-deg", type=float, default=3.0, help="synthetic operator: per-pose error [deg]")
    calibrate.add_argument("--quiet", action="store_true", help="no progress output")
    add_hand_options(calibrate)
    calibrate.set_defaults(run=_cmd_calibrate)

    sheet = commands.add_parser("calibration-sheet", help="render the calibration poses (robot beside human) as a PNG")
    sheet.add_argument("--out", type=Path, default=Path("docs/calibration_poses.png"), help="PNG to write")
    sheet.add_argument("--library", default="allegro_right_v2", help="calibration pose library")
    add_hand_options(sheet)
    sheet.set_defaults(run=_cmd_sheet)

    teleop = commands.add_parser("teleop", help="run the real-time pipeline (Algorithm 2 + filter) on a recording")
    teleop.add_argument("--recording", type=Path, required=True, help="operator recording (.npz, as for retarget)")
    teleop.add_argument("--out", type=Path, required=True, help="command recording to write (.npz: t, q, status, joint_names)")
    teleop.add_argument("--method", choices=("hkvm", "resgp"), help="base method (default: resgp with --calibration, else hkvm)")
    teleop.add_argument("--calibration", type=Path, help="operator calibration file (for resgp)")
    teleop.add_argument("--toggle", nargs="+", metavar="TIME:FINGER", help="scripted constraint toggles, e.g. 1.5:index 4:index")
    teleop.add_argument("--keys", action="store_true", help="toggle with keys 1/2/3 in this terminal (use with --realtime)")
    teleop.add_argument("--pedal", type=Path, help="toggle with a foot pedal: its /dev/input/eventN device")
    teleop.add_argument("--constrain", nargs="*", default=[], metavar="FINGER", help="fingers constrained from the start")
    teleop.add_argument("--distance", type=float, default=0.01, help="fingertip-to-thumb distance of a constraint [m]")
    teleop.add_argument("--rate", type=float, default=300.0, help="control rate [Hz] (default 300)")
    teleop.add_argument("--speed-limit", type=float, help="per-joint command speed limit [rad/s]")
    teleop.add_argument("--realtime", action="store_true", help="run on the wall clock instead of as fast as possible")
    add_hand_options(teleop)
    teleop.set_defaults(run=_cmd_teleop)

    evaluate = commands.add_parser("evaluate", help="the paper's evaluation")
    evaluations = evaluate.add_subparsers(dest="evaluation", required=True)
    workspace = evaluations.add_parser("workspace", help="Tables 1 and 2: workspaces of all eight retargeters per operator")
    workspace.add_argument(
        "--operators",
        type=int,
        choices=range(1, 6),
        default=5,
        metavar="{1..5}",
        help="how many of the five synthetic operators (default 5)",
    )
    workspace.add_argument("--out", type=Path, default=Path("build/evaluation"), help="output folder")
    workspace.add_argument("--methods", nargs="+", choices=EVALUATED_METHODS, help="a subset of the eight (default: all)")
    workspace.add_argument("--quick", action="store_true", help="train the neural baselines for 1,000 instead of 5,000 epochs")
    workspace.add_argument("--seed", type=int, default=0, help="operator seed")
    workspace.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="operators evaluated at once, one process each (default: the CPUs available, at most one per operator)",
    )
    workspace.add_argument(
        "--recording",
        type=Path,
        action="append",
        help="a real operator's workspace recording (.npz as for retarget); repeat per operator, with --calibration",
    )
    workspace.add_argument(
        "--calibration", type=Path, action="append", help="that operator's calibration file (one per --recording)"
    )
    workspace.add_argument("--name", action="append", help="that operator's name in the tables (default: from the calibration)")
    workspace.add_argument("--side", choices=("right", "left"), default="right", help="the recorded hand (default right)")
    add_hand_options(workspace)
    workspace.set_defaults(run=_cmd_evaluate)
    qualitative = evaluations.add_parser(
        "qualitative", help="the qualitative figure: each retargeter's robot hand for a few human poses (PNG)"
    )
    qualitative.add_argument(
        "--out",
        type=Path,
        default=Path("build/evaluation/qualitative.png"),
        help="PNG to write (default build/evaluation/qualitative.png)",
    )
    qualitative.add_argument("--methods", nargs="+", choices=EVALUATED_METHODS, help="a subset of the eight (default: all)")
    qualitative.add_argument("--quick", action="store_true", help="train the neural baselines for 1,000 instead of 5,000 epochs")
    add_hand_options(qualitative)
    qualitative.set_defaults(run=_cmd_qualitative)

    demo = commands.add_parser(
        "demo", help="the main job: calibrate an operator, compare the retargeters, time them, write a report"
    )
    demo.add_argument("--out", type=Path, default=Path("build/demo"), help="report folder")
    demo.add_argument("--quick", action="store_true", help="train the neural baselines for 1,000 instead of 5,000 epochs")
    demo.add_argument("--frames", type=int, default=2000, help="benchmark trajectory length")
    demo.add_argument("--methods", nargs="+", choices=EVALUATED_METHODS, help="compare only these methods (default: all eight)")
    add_hand_options(demo)
    demo.set_defaults(run=_cmd_demo)

    hands = commands.add_parser("hands", help="list the built-in robot hands")
    hands.set_defaults(run=_cmd_hands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args))
    except RespilotError as error:
        print(f"respilot {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
