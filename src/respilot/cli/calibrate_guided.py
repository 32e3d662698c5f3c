"""``respilot calibrate --source zenoh`` (a live, guided calibration) and ``respilot calibration-operator``.

``calibrate --source zenoh --operator NAME --out op.json``: the operator is prompted through the library's
poses in the terminal (and on remote screens following ``respilot/<robot>/status``) while their glove or
tracker streams ``respilot/<robot>/hand_frame``; each hold is taken live (:mod:`respilot.calibration.guided`),
then Res-GP is fitted and the calibration file written. ``calibration-operator``: a synthetic operator who
follows such a session over the network (:mod:`respilot.calibration.synthetic_stream`), for trying it out
without a glove and for tests.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from respilot.cli.common import add_hand_options
from respilot.cli.network import add_network_options, open_network_session
from respilot.cli.view_options import close_view, open_view

__all__ = ["add_guided_options", "register", "run_guided", "run_operator"]


def add_guided_options(parser: argparse.ArgumentParser) -> None:
    """The options of ``calibrate --source zenoh`` (the network's, the operator's name, pose pictures)."""
    guided = parser.add_argument_group("guided calibration (--source zenoh)")
    guided.add_argument("--operator", dest="operator_name", help="who is calibrated (stored in the calibration file)")
    guided.add_argument(
        "--pose-images", type=Path, metavar="DIR", help="write each prompted pose's picture here (and current.png)"
    )
    guided.add_argument(
        "--pose-style",
        choices=("auto", "render", "sticks"),
        default="auto",
        help="pose pictures: the robot rendered (MuJoCo offscreen) or as sticks; auto (default): render where possible",
    )
    guided.add_argument(
        "--no-keys", action="store_true", help="do not read r/s/q from the terminal (commands only from the network)"
    )
    guided.add_argument(
        "--session-timeout-s", type=float, default=1800.0, help="give up when the session has not ended after this long [s]"
    )
    if not any(action.dest == "listen" for action in parser._actions):
        add_network_options(guided)  # type: ignore[arg-type]


def run_guided(args: argparse.Namespace) -> int:
    """Run a guided calibration over Zenoh, fit Res-GP, write ``args.out``; prints the session's duration."""
    from respilot.calibration.file import save_calibration
    from respilot.calibration.fit import calibrate
    from respilot.calibration.guided_link import CalibrationCommandSource, CalibrationStatusPublisher
    from respilot.calibration.guided_session import GuidedSession
    from respilot.calibration.pose_image import PoseImageWriter
    from respilot.calibration.poses import load_pose_library
    from respilot.calibration.prompt import TerminalPrompter
    from respilot.cli.calibrate import _settings
    from respilot.cli.common import load_hand
    from respilot.cli.glove_sim import build_live_source

    hand = load_hand(args)
    library = load_pose_library(args.library, hand=hand)
    settings = _settings(args)
    quiet = getattr(args, "quiet", False)

    def say(text: str) -> None:
        if not quiet:
            print(text, file=sys.stderr, flush=True)

    images = (
        None if args.pose_images is None else PoseImageWriter(args.pose_images, hand=hand, library=library, style=args.pose_style)
    )
    prompter = TerminalPrompter(read_keys=not args.no_keys and sys.stdin.isatty())
    view = open_view(args, hand)  # the browser shows each target pose with Redo / Skip, and the operator's hand
    prompters = (prompter,) if view is None else (prompter, view)
    session = open_network_session(args)
    try:
        publisher = CalibrationStatusPublisher(session, args.robot, len(library))
        commands = CalibrationCommandSource(session, args.robot)
        guided = GuidedSession(library, prompters=prompters, publisher=publisher, commands=(commands,), images=images, say=say)
        source = build_live_source(args, session)
        source.on_frame = guided.on_received if view is None else _both(guided.on_received, view)
        say(
            f"guided calibration of {args.operator_name or 'the operator'} on {library.id} ({len(library)} poses): "
            f"waiting for hand frames on {source.description}"
        )
        try:
            result = guided.run(timeout_s=args.session_timeout_s, first_frame=lambda: publisher.wait_for_listeners(1.0))
        finally:
            source.close()
            commands.close()
            prompter.close()
            close_view(view)
            if images is not None:
                images.close()
                for error in images.errors:
                    say(f"warning: {error}")
        if source.malformed:
            say(f"{source.malformed} malformed frames ignored; last: {source.last_error}")
        publisher.close()
    finally:
        session.close()
    print(
        f"session {result.duration_s:.1f} s (source time) for {len(result.samples)} poses; "
        f"{result.rejected} holds rejected, {len(result.skipped)} skipped, {result.timeouts} timeouts; "
        f"at most {guided.max_lag_s:.2f} s behind the frames"
    )
    if result.quit:
        print("quit: nothing written", file=sys.stderr)
        return 1
    if result.skipped:
        print(f"warning: skipped {', '.join(result.skipped)}: calibrating on missing poses is weaker", file=sys.stderr)
    who: dict[str, Any] = {
        "name": args.operator_name or "operator",
        "synthetic": False,
        "guided": {
            "source": args.source,
            "robot": args.robot,
            "duration_s": result.duration_s,
            "rejected": result.rejected,
            "redos": result.redos,
            "timeouts": result.timeouts,
            "max_lag_s": guided.max_lag_s,
            "skipped": list(result.skipped),
            "attempts": result.attempts,
            "spread_deg": result.spread_deg,
        },
    }
    say(f"fitting one GP per finger ({settings.gp.fitter}) ...")
    calibration = calibrate(result.samples, hand, library, operator=who, settings=settings, progress=lambda t: say("  " + t))
    save_calibration(calibration, args.out)
    for warning in calibration.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    print(f"calibrated {who['name']} on {len(result.samples)} poses in a {result.duration_s:.1f} s session")
    print(f"wrote {args.out}")
    return 0


def run_operator(args: argparse.Namespace) -> int:
    """A synthetic operator following a guided calibration over Zenoh until it is done."""
    import time

    from respilot.calibration.operator import SyntheticOperator
    from respilot.calibration.poses import load_pose_library
    from respilot.calibration.synthetic_stream import StreamingOperator, stream_operator
    from respilot.cli.common import load_hand

    library = load_pose_library(args.library, hand=load_hand(args))
    operator = SyntheticOperator(
        name=f"synthetic-{args.operator_seed}",
        hand_length_m=args.hand_length,
        hand_breadth_m=args.hand_breadth,
        seed=args.operator_seed,
        matching_error_deg=args.matching_error_deg,
    )
    streaming = StreamingOperator(
        operator,
        library,
        rate_hz=args.rate_hz,
        t0_s=time.time(),
        unsteady_pose=args.unsteady_pose,
        redo_pose=args.redo_pose,
        keypoints=not args.angles_only,
    )
    say = None if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    session = open_network_session(args)
    try:
        sent = stream_operator(session, args.robot, streaming, speed=args.speed, wait_s=args.wait_s, say=say)
    finally:
        session.close()
    print(f"synthetic operator {operator.name}: {sent} frames, {streaming.attempts} prompts followed")
    return 0 if streaming.finished else 1


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    command = commands.add_parser("calibration-operator", help="a synthetic operator following a guided calibration over Zenoh")
    command.add_argument(
        "--library", default=None, help="calibration pose library (default: the hand's own, allegro_right_v2 for allegro_right)"
    )
    command.add_argument("--operator-seed", type=int, default=0, help="personal range and matching errors")
    command.add_argument("--hand-length", type=float, default=0.19, help="hand length [m]")
    command.add_argument("--hand-breadth", type=float, default=0.085, help="hand breadth [m]")
    command.add_argument("--matching-error-deg", type=float, default=3.0, help="per-pose matching error [deg]")
    command.add_argument("--rate-hz", type=float, default=120.0, help="frame rate of the simulated glove (default 120)")
    command.add_argument(
        "--speed", type=float, default=1.0, help="run this many times faster than real time (source times stay real)"
    )
    command.add_argument(
        "--unsteady-pose", metavar="POSE_ID", help="hold this pose unsteadily the first time (its hold is rejected)"
    )
    command.add_argument("--redo-pose", metavar="POSE_ID", help="ask for a redo (over the network) after this pose is taken")
    command.add_argument("--angles-only", action="store_true", help="send glove angles without keypoints")
    command.add_argument("--wait-s", type=float, default=60.0, help="how long to wait for a calibration to subscribe [s]")
    command.add_argument("--quiet", action="store_true", help="no progress output")
    add_network_options(command)
    add_hand_options(command)
    command.set_defaults(run=run_operator)


def _both(on_received: Any, view: Any) -> Any:
    """The guided session's frame callback, and the live view's (it draws the operator's hand)."""

    def call(received: Any) -> None:
        on_received(received)
        view.on_frame(received.frame)

    return call
