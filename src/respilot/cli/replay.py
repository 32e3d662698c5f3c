"""``respilot replay``: a recording published over Zenoh at its own rate, as a glove or tracker would send it.

The other end is anything that subscribes to ``respilot/<robot>/hand_frame``: ``respilot teleop --source zenoh``
(into any retargeter, or the simulated hand with ``--sim``), a recorder, your own node.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from respilot.cli.network import add_network_options, open_network_session
from respilot.errors import ConfigError, InvalidInputError


def run(args: argparse.Namespace) -> int:
    from respilot.hands.human import HumanHand
    from respilot.io.recording import check_side, check_timeline, load_recording
    from respilot.transport.sinks import ZenohFramePublisher, wait_for_subscribers

    if not (args.speed > 0):
        raise ConfigError(f"--speed must be positive, got {args.speed}")
    source = load_recording(args.recording)
    check_timeline(source, args.recording)
    check_side(source, args.side, args.recording)
    recording = source.completed(HumanHand(), side=args.side, derive_angles=True)
    frames = []
    for i in range(len(recording)):
        try:
            frames.append(recording.frame(i, side=args.side))
        except InvalidInputError as error:
            raise InvalidInputError(f"{args.recording}: frame {i}: {error}") from None
    session = open_network_session(args)
    try:
        publisher = ZenohFramePublisher(session, args.robot, side="right", block=True)
        if not wait_for_subscribers(publisher.publisher, args.wait):
            print(
                f"warning: nobody subscribed to {publisher.key_expr} within {args.wait:g} s; publishing anyway", file=sys.stderr
            )
        t0 = frames[0].timestamp_s
        start = time.monotonic()
        for frame in frames:
            delay = start + (frame.timestamp_s - t0) / args.speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publisher.publish(frame)
        publisher.close()
    finally:
        session.close()
    duration = frames[-1].timestamp_s - t0
    print(f"published {len(frames)} frames of {args.recording} on {publisher.key_expr} over {duration / args.speed:.2f} s")
    return 0


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    replay = commands.add_parser(
        "replay",
        help="publish a recording over Zenoh at its own rate (a stand-in glove for teleop --source zenoh)",
        description="Publishes the recording's frames (glove angles and keypoints, completed with the human hand model) "
        "on respilot/<robot>/hand_frame at the recording's own timing. Needs respilot[net].",
    )
    replay.add_argument("recording", type=Path, help="operator recording (.npz or .npy, as for retarget)")
    replay.add_argument("--speed", type=float, default=1.0, help="playback speed factor (default 1: the recording's own rate)")
    replay.add_argument(
        "--side", choices=("right", "left"), default="right", help="which hand the keypoints show (default right)"
    )
    replay.add_argument("--wait", type=float, default=5.0, help="seconds to wait for a subscriber before starting (default 5)")
    add_network_options(replay)
    replay.set_defaults(run=run)
