"""MediaPipe hand landmarks -> :class:`~respilot.frames.HandFrame`, with the camera's mirroring and the hand's side.

Where this sits: :mod:`respilot.track.landmarker` (a process in the tracker's own environment) writes one
JSON line per camera frame; :func:`parse_record` reads a line into :class:`Landmarks`, and
:class:`LandmarkConverter` turns those into a hand frame or says, per frame, why there is none. The
tracker (:mod:`respilot.track.tracker`) publishes the frames and the reasons.

What the conversion has to get right:

- **Units.** MediaPipe gives two sets of 21 landmarks. Its *world* landmarks are metres (origin near the
  hand's centre, axes along the image's x right, y down and the depth away from the camera: a right-handed
  frame); those are used. Its *image* landmarks are fractions of the image (x, y) and a depth relative
  to the wrist; :meth:`HandFrame.from_keypoints` refuses them
  (:func:`~respilot.frames.check_not_image_landmarks`), and :func:`image_landmarks_in_metres` converts
  them only when asked, scaling the hand to a given palm length (a weak-perspective guess).
- **Mirroring and handedness.** MediaPipe labels the hand as if the image were mirrored (a selfie
  view): in a plain camera image a right hand is labelled ``Left``. With ``mirrored=False`` (a plain
  camera) the label is swapped to name the operator's hand; with ``mirrored=True`` it is taken as it is
  and the landmarks are mirrored back (x negated), so that they show the operator's real hand.
- **Side.** ``side="auto"`` takes each frame's hand as the label says (a left hand is mirrored into the
  canonical right-hand frame, as everywhere in respilot). ``side="right"`` or ``"left"`` expects that
  hand: a frame of the other hand gets the status ``wrong_side``, never a frame built as the wrong hand.
- **Plausibility.** A hand read as the wrong side (a wrong label, or the wrong ``mirrored``) bends its
  fingers backwards; a frame whose middle finger joints bend backwards on average by more than 20 deg is
  refused with the status ``bends_backwards``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.frames import MIDDLE_MCP, N_KEYPOINTS, WRIST, HandFrame
from respilot.hands.human_inverse import glove_angles_from_keypoints

__all__ = [
    "SIDES",
    "Conversion",
    "LandmarkConverter",
    "Landmarks",
    "image_landmarks_in_metres",
    "operator_side",
    "parse_record",
]

SIDES = ("auto", "right", "left")
"""What ``side`` may be: the label decides, or the hand expected."""

_LABELS = {"Left": "left", "Right": "right"}
_OTHER = {"left": "right", "right": "left"}

# Mean PIP flexion of index..pinky below which a hand bends its fingers backwards (its range starts at 0).
_BACKWARDS_PIP_RAD = float(np.deg2rad(-20.0))
_PIP_CHANNELS = [6, 10, 14, 18]


@dataclass(frozen=True)
class Landmarks:
    """One frame of the landmarker.

    Attributes:
        frame: the landmarker's frame index (from 0).
        t_capture_s: the landmarker's ``time.monotonic()`` when it read the frame [s].
        t_wall_s: its ``time.time()`` then [s].
        t_video_s: the frame's time in the video [s], None for a camera.
        found: whether a hand was found; the fields below are None when not.
        handedness: MediaPipe's label, ``Left`` or ``Right`` (for a mirrored image).
        handedness_score: its confidence, 0..1.
        world_landmarks_m: (21, 3) metres, as MediaPipe gives them (in the image's axes).
        image_landmarks: (21, 3) x, y fractions of the image, z relative to the wrist.
        image_size: (width, height) [px].
    """

    frame: int
    t_capture_s: float
    t_wall_s: float
    t_video_s: float | None
    found: bool
    handedness: str | None
    handedness_score: float | None
    world_landmarks_m: NDArray[np.float64] | None
    image_landmarks: NDArray[np.float64] | None
    image_size: tuple[int, int]


def _points(record: dict[str, Any], key: str) -> NDArray[np.float64]:
    points = np.asarray(record.get(key), dtype=np.float64)
    if points.shape != (N_KEYPOINTS, 3):
        raise InvalidInputError(
            f"landmarker frame {record.get('frame')}: {key} must be {N_KEYPOINTS} x 3, got shape {points.shape}"
        )
    return points


def parse_record(line: str | bytes) -> dict[str, Any]:
    """One landmarker line as a dict with a ``kind`` (``ready``, ``frame``, ``ended``, ``error``)."""
    try:
        record = json.loads(line)
    except json.JSONDecodeError as error:
        text = line.decode(errors="replace") if isinstance(line, bytes) else line
        raise InvalidInputError(f"the landmarker wrote a line that is not JSON ({error}): {text[:200]!r}") from None
    if not isinstance(record, dict) or record.get("kind") not in ("ready", "frame", "ended", "error"):
        raise InvalidInputError(f"the landmarker wrote an unknown record: {str(record)[:200]}")
    return record


def landmarks_from_record(record: dict[str, Any]) -> Landmarks:
    """The :class:`Landmarks` of a ``frame`` record; raises InvalidInputError naming a missing or bad field."""
    try:
        found = bool(record["found"])
        label = record.get("handedness") if found else None
        if found and label not in _LABELS:
            raise InvalidInputError(f"landmarker frame {record['frame']}: handedness must be Left or Right, got {label!r}")
        video = record.get("t_video_s")
        width, height = record["image_size"]
        return Landmarks(
            frame=int(record["frame"]),
            t_capture_s=float(record["t_capture_s"]),
            t_wall_s=float(record["t_wall_s"]),
            t_video_s=None if video is None else float(video),
            found=found,
            handedness=label,
            handedness_score=float(record["handedness_score"]) if found else None,
            world_landmarks_m=_points(record, "world_landmarks_m") if found else None,
            image_landmarks=_points(record, "image_landmarks") if found else None,
            image_size=(int(width), int(height)),
        )
    except (KeyError, TypeError, ValueError) as error:
        if isinstance(error, InvalidInputError):
            raise
        raise InvalidInputError(f"landmarker frame record lacks or garbles {error}: {str(record)[:200]}") from None


def operator_side(label: str, *, mirrored: bool) -> str:
    """The operator's hand (``right``/``left``) behind MediaPipe's ``label``, which assumes a mirrored image."""
    if label not in _LABELS:
        raise InvalidInputError(f"a MediaPipe handedness label is 'Left' or 'Right', got {label!r}")
    side = _LABELS[label]
    return side if mirrored else _OTHER[side]


def image_landmarks_in_metres(
    image_landmarks: object, image_size: tuple[int, int], *, palm_length_m: float
) -> NDArray[np.float64]:
    """MediaPipe's image landmarks as a hand in metres, by explicit choice: x, y to pixels, z on the scale of x,
    then scaled so that the wrist sits ``palm_length_m`` from the middle knuckle (about 0.085 m for an adult).

    The shape is MediaPipe's depth guess seen without perspective; prefer the world landmarks.
    """
    points = np.asarray(image_landmarks, dtype=np.float64)
    if points.shape != (N_KEYPOINTS, 3):
        raise InvalidInputError(f"image landmarks must be {N_KEYPOINTS} x 3, got shape {points.shape}")
    width, height = image_size
    if width <= 0 or height <= 0:
        raise InvalidInputError(f"image size must be positive, got {image_size}")
    if not 0.02 <= palm_length_m <= 0.3:
        raise InvalidInputError(
            f"palm_length_m is the wrist to middle-knuckle distance in metres (0.02-0.3), got {palm_length_m}"
        )
    pixels = points * np.array([width, height, width], dtype=np.float64)
    palm_px = float(np.linalg.norm(pixels[MIDDLE_MCP] - pixels[WRIST]))
    if not palm_px > 1e-9:
        raise InvalidInputError("image landmarks are degenerate: the wrist and the middle knuckle coincide")
    return (pixels - pixels[WRIST]) * (palm_length_m / palm_px)


@dataclass(frozen=True)
class Conversion:
    """What one landmarker frame became.

    Attributes:
        frame: the hand frame, or None.
        status: ``ok``, ``no_hand``, ``wrong_side``, ``bends_backwards`` or ``invalid``.
        message: why there is no frame ("" when ``ok``).
        side: the operator's hand (``right``/``left``) when one was found, else None.
        keypoints_m: (21, 3) the landmarks used, mirrored back when the image was mirrored [m], or None.
    """

    frame: HandFrame | None
    status: str
    message: str = ""
    side: str | None = None
    keypoints_m: NDArray[np.float64] | None = None


class LandmarkConverter:
    """Landmarks -> hand frames for one camera setup.

    Args:
        mirrored: the camera image is mirrored (a selfie view; MediaPipe's labels then name the real hand).
        side: ``auto`` (each frame's hand, as labelled), ``right`` or ``left`` (only that hand).
        check_fingers: refuse frames whose fingers bend backwards (a hand read as the wrong side).
    """

    def __init__(self, *, mirrored: bool = False, side: str = "auto", check_fingers: bool = True) -> None:
        if side not in SIDES:
            raise InvalidInputError(f"side must be one of {', '.join(SIDES)}, got {side!r}")
        self.mirrored = bool(mirrored)
        self.side = side
        self.check_fingers = bool(check_fingers)

    def convert(self, landmarks: Landmarks, timestamp_s: float) -> Conversion:
        """The frame of ``landmarks`` stamped ``timestamp_s``, or the status saying why there is none."""
        at = f"frame {landmarks.frame}"
        if not landmarks.found or landmarks.world_landmarks_m is None or landmarks.handedness is None:
            return Conversion(None, "no_hand", f"{at}: no hand in view")
        side = operator_side(landmarks.handedness, mirrored=self.mirrored)
        label = f"MediaPipe label {landmarks.handedness!r}, score {landmarks.handedness_score or 0.0:.2f}"
        if self.side != "auto" and side != self.side:
            view = "mirrored" if self.mirrored else "not mirrored"
            flip = "drop --mirrored" if self.mirrored else "pass --mirrored"
            return Conversion(
                None,
                "wrong_side",
                f"{at}: a {side} hand ({label}, camera image {view}), but the {self.side} hand is expected; show the "
                f"{self.side} hand, pass --side {side} or --side auto, or, if the image is mirrored the other way, {flip}",
                side,
            )
        points = landmarks.world_landmarks_m * (np.array([-1.0, 1.0, 1.0]) if self.mirrored else 1.0)
        try:
            frame = HandFrame.from_keypoints(points, timestamp_s, side=side)
        except InvalidInputError as error:
            return Conversion(None, "invalid", f"{at}: {error}", side, points)
        if self.check_fingers:
            assert frame.keypoints_palm_m is not None
            pip_rad = float(np.mean(glove_angles_from_keypoints(frame.keypoints_palm_m, canonical=True)[_PIP_CHANNELS]))
            if pip_rad < _BACKWARDS_PIP_RAD:
                return Conversion(
                    None,
                    "bends_backwards",
                    f"{at}: read as a {side} hand ({label}) its fingers bend backwards ({np.rad2deg(pip_rad):.0f} deg at "
                    "the middle joints): the label or --mirrored is wrong for this frame",
                    side,
                    points,
                )
        return Conversion(frame, "ok", "", side, points)
