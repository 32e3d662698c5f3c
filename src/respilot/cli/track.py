"""``respilot track``: camera hand tracking (MediaPipe) published as hand frames, as a glove would send them.

The other end is anything that subscribes to ``respilot/<robot>/hand_frame`` (``respilot teleop --source zenoh``);
``--out`` also keeps what was tracked as a recording for ``teleop --recording`` or ``replay``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from respilot.cli.network import add_network_options, open_network_session
from respilot.errors import InvalidInputError

_EPILOG = """\
MediaPipe runs in its own environment and process: run `make track-env` once in the respilot checkout
(it makes .venv-track with MediaPipe 0.10.21, numpy<2, protobuf<5 and a headless OpenCV; the hand models
ship inside the wheel, so nothing is downloaded at run time). --python or $RESPILOT_TRACK_PYTHON name
another Python that has them.

Handedness: MediaPipe labels the hand as if the image were mirrored. A plain camera (the image as the
camera sees it) needs nothing; a mirrored selfie view needs --mirrored. --side right (or left) expects
that hand: frames of the other hand are not published, and a status line says so.

Status on respilot/<robot>/status (component tracker): no_hand, wrong_side, bends_backwards, invalid
(per frame without a usable hand), tracking (a hand found again), ended, error.

examples:
  respilot track --camera 0 --side right --connect tcp/10.0.0.2:7447
  respilot track --video hand.mp4 --no-publish --out hand.npz   (then: respilot teleop --recording hand.npz ...)
  respilot track --video hand.mp4 --realtime --listen tcp/0.0.0.0:7447   (a video as a live camera)
"""


def run(args: argparse.Namespace) -> int:
    from respilot.track.landmarks import LandmarkConverter
    from respilot.track.tracker import LandmarkerOptions, Tracker, TrackerError, find_track_python

    if args.out is not None and args.out.suffix != ".npz":
        raise InvalidInputError(f"--out must be an .npz file (a respilot recording), got {args.out}")
    python = find_track_python(args.python)
    options = LandmarkerOptions(
        camera=args.camera,
        video=args.video,
        max_frames=args.max_frames,
        model_complexity=args.model_complexity,
        min_detection_confidence=args.min_detection_confidence,
        min_tracking_confidence=args.min_tracking_confidence,
        realtime=args.realtime,
    )
    converter = LandmarkConverter(mirrored=args.mirrored, side=args.side)
    session = None if args.no_publish else open_network_session(args)
    frames = status = None
    try:
        if session is not None:
            from respilot.transport.sinks import ZenohFramePublisher, ZenohStatusPublisher, wait_for_subscribers

            frames = ZenohFramePublisher(session, args.robot, side="left" if args.side == "left" else "right")
            status = ZenohStatusPublisher(session, args.robot)
            if args.wait > 0 and not wait_for_subscribers(frames.publisher, args.wait):
                print(f"warning: nobody subscribed to {frames.key_expr} within {args.wait:g} s; tracking anyway", file=sys.stderr)
        tracker = Tracker(
            options, converter, frame_publisher=frames, status_publisher=status, python=python, record=args.out is not None
        )
        try:
            summary = tracker.run()
        except TrackerError:
            if args.out is not None and tracker.recorded:  # keep what was tracked before the landmarker failed
                print(f"recorded {tracker.save_recording(args.out)} frames to {args.out} before the error", file=sys.stderr)
            raise
    finally:
        for publisher in (frames, status):
            if publisher is not None:
                publisher.close()
        if session is not None:
            session.close()
    counts = ", ".join(f"{status} {n}" for status, n in sorted(summary.statuses.items()))
    where = "not published" if frames is None else f"{summary.published} published on {frames.key_expr}"
    print(
        f"tracked {summary.frames} frames of {summary.source} ({counts}; {where}); {summary.ended}; "
        f"landmarker {summary.median_process_ms:.1f} ms per frame (median)"
    )
    if args.out is not None:
        n = tracker.save_recording(args.out)
        print(f"recorded {n} frames to {args.out} (canonical keypoints, side right: teleop --recording {args.out})")
    return 0


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {text}")
    return value


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return value


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    track = commands.add_parser(
        "track",
        help="camera hand tracking (MediaPipe) published as hand frames over Zenoh (needs `make track-env`)",
        description="Tracks one hand in a camera or video with MediaPipe, in its own process and environment, and "
        "publishes each frame's keypoints (world landmarks, metres, in the canonical palm frame) on "
        "respilot/<robot>/hand_frame, with a status message for each frame without a usable hand.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    source = track.add_mutually_exclusive_group(required=True)
    source.add_argument("--camera", type=int, metavar="N", help="camera index (OpenCV, /dev/videoN)")
    source.add_argument("--video", type=Path, metavar="FILE", help="a video file instead of a camera")
    track.add_argument("--mirrored", action="store_true", help="the camera image is mirrored (a selfie view)")
    track.add_argument(
        "--side",
        choices=("auto", "right", "left"),
        default="auto",
        help="which hand to track: auto (each frame's hand, as MediaPipe labels it; default), right or left (only that one)",
    )
    track.add_argument("--out", type=Path, metavar="REC.npz", help="also save what was tracked as a recording (t, keypoints)")
    track.add_argument("--no-publish", action="store_true", help="do not publish (no Zenoh session; with --out, record only)")
    track.add_argument(
        "--python", type=Path, metavar="PATH", help="the tracker environment's Python (default .venv-track/bin/python)"
    )
    track.add_argument("--max-frames", type=_positive, metavar="N", help="stop after N frames")
    track.add_argument("--realtime", action="store_true", help="read a video at its own frame rate, as a camera delivers it")
    track.add_argument("--model-complexity", type=int, choices=(0, 1), default=1, help="0: lite model, 1: full (default)")
    track.add_argument("--min-detection-confidence", type=_fraction, default=0.5, help="palm detection threshold (default 0.5)")
    track.add_argument("--min-tracking-confidence", type=_fraction, default=0.5, help="tracking threshold (default 0.5)")
    track.add_argument(
        "--wait", type=float, default=0.0, metavar="S", help="wait up to S seconds for a subscriber first (default 0)"
    )
    add_network_options(track)
    track.set_defaults(run=run)
