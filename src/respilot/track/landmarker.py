"""The camera hand landmarker: frames from a camera or a video file in, one JSON line per frame out.

Where this sits: the first stage of ``respilot track``. It runs as its own process in the tracker's own
environment (``make track-env``: MediaPipe 0.10.21, numpy<2, protobuf<5, which respilot's environment
cannot hold), so it imports only the standard library, numpy, OpenCV and MediaPipe, never respilot.
:mod:`respilot.track.tracker` starts it, reads its lines and turns them into hand frames.

It runs MediaPipe's hand tracking (``solutions.hands.Hands``, whose palm-detection and landmark models
ship inside the wheel, so nothing is downloaded) on each frame, for one hand, and writes to stdout:

- first ``{"kind": "ready", ...}``: the source, its frame rate and size, the MediaPipe version;
- per frame ``{"kind": "frame", "frame": i, "t_capture_s", "t_wall_s", "t_video_s", "found", ...}``:
  ``t_capture_s`` is this process's ``time.monotonic()`` when the frame was read, ``t_wall_s`` its
  ``time.time()`` (the clock every process of the machine shares), ``t_video_s`` the frame's time in the
  video (None for a camera). With a hand: ``handedness`` (MediaPipe's ``Left``/``Right`` label, which
  assumes a mirrored selfie image) and ``handedness_score``, ``world_landmarks_m`` (21 x 3, metres,
  origin near the hand's centre, axes along the image's x right, y down and the depth), and
  ``image_landmarks`` (21 x 3: x, y as fractions of the image width and height, z relative to the wrist
  on about the scale of x); ``image_size`` is ``[width, height]``; ``process_ms`` the model's time;
- at the end of a video (or after ``--max-frames``) ``{"kind": "ended", "frames": n, "reason": ...}``;
- on an error (a camera or file that cannot be opened, a camera that stops delivering frames)
  ``{"kind": "error", "message": ...}`` and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import cv2  # type: ignore[import-not-found,unused-ignore]  # the tracker environment has it, respilot's does not
import mediapipe as mp  # type: ignore[import-not-found,unused-ignore]
import numpy as np

EXIT_ERROR = 2


def emit(record: dict[str, Any]) -> None:
    """One JSON line on stdout, flushed (the tracker reads line by line)."""
    sys.stdout.write(json.dumps(record, separators=(",", ":")) + "\n")
    sys.stdout.flush()


def fail(message: str) -> int:
    emit({"kind": "error", "message": message})
    return EXIT_ERROR


def open_capture(args: argparse.Namespace) -> tuple[Any, str]:
    """The OpenCV capture of ``--camera`` or ``--video``, and how to name it; raises OSError if it cannot be opened."""
    if args.video is not None:
        capture = cv2.VideoCapture(args.video)
        name = f"video file {args.video}"
    else:
        capture = cv2.VideoCapture(args.camera)
        name = f"camera {args.camera}"
        if args.width:
            capture.set(cv2.CAP_PROP_FRAME_WIDTH, args.width)
        if args.height:
            capture.set(cv2.CAP_PROP_FRAME_HEIGHT, args.height)
    if not capture.isOpened():
        capture.release()
        what = "it does not exist or is not a video OpenCV can decode" if args.video is not None else "no such device or busy"
        raise OSError(f"cannot open {name} ({what})")
    return capture, name


def landmarks(points: Any) -> list[list[float]]:
    return [[float(p.x), float(p.y), float(p.z)] for p in points.landmark]


def frame_record(
    index: int, t_capture_s: float, t_wall_s: float, t_video_s: float | None, result: Any, size: list[int]
) -> dict[str, Any]:
    record: dict[str, Any] = {
        "kind": "frame",
        "frame": index,
        "t_capture_s": t_capture_s,
        "t_wall_s": t_wall_s,
        "t_video_s": t_video_s,
        "found": False,
        "image_size": size,
    }
    if result.multi_hand_world_landmarks:
        category = result.multi_handedness[0].classification[0]
        record.update(
            found=True,
            handedness=str(category.label),
            handedness_score=float(category.score),
            world_landmarks_m=landmarks(result.multi_hand_world_landmarks[0]),
            image_landmarks=landmarks(result.multi_hand_landmarks[0]),
        )
    return record


def run(args: argparse.Namespace) -> int:
    try:
        capture, name = open_capture(args)
    except OSError as error:
        return fail(str(error))
    is_video = args.video is not None
    hands = mp.solutions.hands.Hands(
        static_image_mode=args.static,
        max_num_hands=1,
        model_complexity=args.model_complexity,
        min_detection_confidence=args.min_detection_confidence,
        min_tracking_confidence=args.min_tracking_confidence,
    )
    size = [int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))]
    fps = float(capture.get(cv2.CAP_PROP_FPS))
    emit({"kind": "ready", "source": name, "fps": fps if fps > 0 else None, "image_size": size, "mediapipe": mp.__version__})
    index = 0
    start_s = time.monotonic()
    try:
        while args.max_frames is None or index < args.max_frames:
            ok, image = capture.read()
            t_capture_s, t_wall_s = time.monotonic(), time.time()
            if not ok:
                if is_video:
                    emit({"kind": "ended", "frames": index, "reason": "end of video"})
                    return 0
                return fail(f"{name} stopped delivering frames after {index} frames")
            t_video_s = float(capture.get(cv2.CAP_PROP_POS_MSEC)) / 1000.0 if is_video else None
            if args.realtime and t_video_s is not None:  # deliver the video at its own rate, as a camera would
                time.sleep(max(0.0, start_s + t_video_s - time.monotonic()))
                t_capture_s, t_wall_s = time.monotonic(), time.time()
            rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
            rgb.flags.writeable = False
            start = time.perf_counter()
            result = hands.process(np.ascontiguousarray(rgb))
            record = frame_record(index, t_capture_s, t_wall_s, t_video_s, result, [image.shape[1], image.shape[0]])
            record["process_ms"] = 1000.0 * (time.perf_counter() - start)
            emit(record)
            index += 1
        emit({"kind": "ended", "frames": index, "reason": "max frames"})
        return 0
    finally:
        hands.close()
        capture.release()


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description="MediaPipe hand landmarks of a camera or video file, one JSON line per frame.")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--camera", type=int, help="camera index (OpenCV)")
    source.add_argument("--video", help="video file")
    p.add_argument("--model-complexity", type=int, choices=(0, 1), default=1, help="0: lite model, 1: full (default)")
    p.add_argument("--min-detection-confidence", type=float, default=0.5, help="palm detection threshold (default 0.5)")
    p.add_argument("--min-tracking-confidence", type=float, default=0.5, help="tracking threshold (default 0.5)")
    p.add_argument("--static", action="store_true", help="detect afresh in every frame (no tracking between frames)")
    p.add_argument("--realtime", action="store_true", help="read a video at its own frame rate (default: as fast as possible)")
    p.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    p.add_argument("--width", type=int, default=0, help="camera capture width to ask for")
    p.add_argument("--height", type=int, default=0, help="camera capture height to ask for")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    for name in ("min_detection_confidence", "min_tracking_confidence"):
        value = getattr(args, name)
        if not 0.0 <= value <= 1.0:
            return fail(f"--{name.replace('_', '-')} must be in [0, 1], got {value}")
    if args.max_frames is not None and args.max_frames < 1:
        return fail(f"--max-frames must be at least 1, got {args.max_frames}")
    try:
        return run(args)
    except BrokenPipeError:  # the reader went away: nothing left to tell
        return 0
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    sys.exit(main())
