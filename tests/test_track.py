"""Camera hand tracking (respilot.track): the landmark conversion on hands made by the human hand model, and
the real MediaPipe landmarker process on a video drawn here (a cartoon hand MediaPipe does detect).

The conversion tests always run. The process tests need the tracker's environment (`make track-env`) and
skip without it; the video is written with PyAV (respilot[sim]).
"""

from __future__ import annotations

import argparse
import itertools
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from respilot.errors import ConfigError, InvalidInputError, RespilotError
from respilot.frames import HandFrame, palm_frame_rotation
from respilot.hands.human import HumanHand
from respilot.io.recording import check_side, check_timeline, load_recording
from respilot.track.landmarks import (
    LandmarkConverter,
    image_landmarks_in_metres,
    landmarks_from_record,
    operator_side,
    parse_record,
)
from respilot.track.tracker import LandmarkerOptions, LandmarkerProcess, find_track_python

REPO = Path(__file__).resolve().parents[1]
MIRROR_X = np.array([-1.0, 1.0, 1.0])


def _pose() -> np.ndarray:
    angles = np.zeros(20)
    angles[[1, 2, 3]] = 0.3, 0.2, 0.2  # thumb
    angles[[5, 9, 13, 17]] = 0.4  # MCP flexion
    angles[[6, 10, 14, 18]] = 0.7  # PIP
    angles[[7, 11, 15, 19]] = 0.3  # DIP
    angles[[4, 16]] = 0.1, -0.1  # spread
    return angles


def _rotation(axis: tuple[float, float, float], angle_rad: float) -> np.ndarray:
    k = np.asarray(axis) / np.linalg.norm(axis)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * cross + (1 - np.cos(angle_rad)) * cross @ cross


CANONICAL = HumanHand().keypoints(_pose())  # a right hand in the canonical palm frame
CAMERA_R = _rotation((0.3, -0.8, 0.5), 2.1)


def _mediapipe_record(side: str, *, mirrored: bool, label: str | None = None, frame: int = 0) -> dict[str, Any]:
    """What MediaPipe reports for the operator's ``side`` hand: world landmarks in the camera's axes (origin at the
    hand's centre; x negated when the image is mirrored) and the label it would give, for a mirrored image."""
    hand = CANONICAL * (MIRROR_X if side == "left" else 1.0)  # a left hand is a mirrored right one
    world = (hand - hand.mean(axis=0)) @ CAMERA_R.T
    if mirrored:
        world = world * MIRROR_X
    apparent = side if not mirrored else {"left": "right", "right": "left"}[side]
    default_label = "Left" if apparent == "right" else "Right"  # MediaPipe names the hand as if the image were mirrored
    return {
        "kind": "frame",
        "frame": frame,
        "t_capture_s": 10.0 + frame / 30,
        "t_wall_s": 1.7e9,
        "t_video_s": None,
        "found": True,
        "handedness": label or default_label,
        "handedness_score": 0.97,
        "world_landmarks_m": world.tolist(),
        "image_landmarks": np.full((21, 3), 0.5).tolist(),
        "image_size": [640, 480],
    }


@pytest.mark.parametrize("mirrored", [False, True])
@pytest.mark.parametrize("side", ["right", "left"])
def test_world_landmarks_give_the_model_hand(side: str, mirrored: bool) -> None:
    record = _mediapipe_record(side, mirrored=mirrored)
    conversion = LandmarkConverter(mirrored=mirrored, side="auto").convert(landmarks_from_record(record), 1.25)
    assert conversion.status == "ok" and conversion.side == side
    assert conversion.frame is not None and conversion.frame.timestamp_s == 1.25
    np.testing.assert_allclose(conversion.frame.keypoints_palm_m, CANONICAL, atol=1e-9)
    # expecting that hand gives the same frame; expecting the other gives a status, not a frame
    same = LandmarkConverter(mirrored=mirrored, side=side).convert(landmarks_from_record(record), 1.25)
    assert same.frame is not None
    np.testing.assert_allclose(same.frame.keypoints_palm_m, CANONICAL, atol=1e-9)
    other = {"left": "right", "right": "left"}[side]
    wrong = LandmarkConverter(mirrored=mirrored, side=other).convert(landmarks_from_record(record), 1.25)
    assert wrong.frame is None and wrong.status == "wrong_side" and wrong.side == side
    assert f"a {side} hand" in wrong.message and f"the {other} hand is expected" in wrong.message
    assert f"--side {side}" in wrong.message and "frame 0" in wrong.message


def test_the_label_names_the_hand_as_if_mirrored() -> None:
    assert operator_side("Left", mirrored=False) == "right"
    assert operator_side("Right", mirrored=False) == "left"
    assert operator_side("Left", mirrored=True) == "left"
    assert operator_side("Right", mirrored=True) == "right"
    with pytest.raises(InvalidInputError, match="'Left' or 'Right'"):
        operator_side("left", mirrored=False)


def test_a_wrong_label_bends_the_fingers_backwards_and_is_refused() -> None:
    record = _mediapipe_record("right", mirrored=False, label="Right")  # MediaPipe got the hand wrong this frame
    conversion = LandmarkConverter(mirrored=False, side="auto").convert(landmarks_from_record(record), 0.0)
    assert conversion.frame is None and conversion.status == "bends_backwards" and conversion.side == "left"
    assert "bend backwards" in conversion.message and "label" in conversion.message
    unchecked = LandmarkConverter(mirrored=False, side="auto", check_fingers=False).convert(landmarks_from_record(record), 0.0)
    assert unchecked.frame is not None  # the check is what stops it


def test_a_wrong_mirrored_option_names_the_other_hand() -> None:
    record = _mediapipe_record("right", mirrored=False)
    conversion = LandmarkConverter(mirrored=True, side="right").convert(landmarks_from_record(record), 0.0)
    assert conversion.status == "wrong_side" and conversion.side == "left" and "drop --mirrored" in conversion.message


def test_no_hand_is_a_status() -> None:
    record = {
        "kind": "frame",
        "frame": 7,
        "t_capture_s": 1.0,
        "t_wall_s": 2.0,
        "t_video_s": 0.7,
        "found": False,
        "image_size": [640, 480],
    }
    conversion = LandmarkConverter().convert(landmarks_from_record(record), 0.7)
    assert conversion.frame is None and conversion.status == "no_hand" and conversion.message == "frame 7: no hand in view"


def _image_landmarks() -> np.ndarray:
    """MediaPipe-style image landmarks of the model hand seen without perspective: x, y fractions of a 640 x 480
    image, z relative to the wrist on the scale of x."""
    camera = CANONICAL @ CAMERA_R.T
    px_per_m = 1500.0
    x = 0.5 + px_per_m * camera[:, 0] / 640
    y = 0.5 + px_per_m * camera[:, 1] / 480
    z = px_per_m * (camera[:, 2] - camera[0, 2]) / 640
    return np.stack([x, y, z], axis=1)


def test_image_landmarks_are_refused_unless_converted() -> None:
    image = _image_landmarks()
    with pytest.raises(InvalidInputError, match="image-normalised"):
        HandFrame.from_keypoints(image, side="right")
    record = _mediapipe_record("right", mirrored=False)
    record["world_landmarks_m"] = image.tolist()  # image landmarks where world landmarks belong
    conversion = LandmarkConverter().convert(landmarks_from_record(record), 0.0)
    assert conversion.frame is None and conversion.status == "invalid" and "image-normalised" in conversion.message
    palm_m = float(np.linalg.norm(CANONICAL[9] - CANONICAL[0]))
    metres = image_landmarks_in_metres(image, (640, 480), palm_length_m=palm_m)
    frame = HandFrame.from_keypoints(metres, side="right")
    np.testing.assert_allclose(frame.keypoints_palm_m, CANONICAL, atol=1e-9)
    with pytest.raises(InvalidInputError, match="palm_length_m"):
        image_landmarks_in_metres(image, (640, 480), palm_length_m=85.0)


def test_bad_landmarker_lines_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="not JSON"):
        parse_record("INFO: Created TensorFlow Lite XNNPACK delegate")
    with pytest.raises(InvalidInputError, match="unknown record"):
        parse_record('{"kind": "hello"}')
    record = _mediapipe_record("right", mirrored=False)
    record["world_landmarks_m"] = record["world_landmarks_m"][:20]
    with pytest.raises(InvalidInputError, match=r"world_landmarks_m must be 21 x 3, got shape \(20, 3\)"):
        landmarks_from_record(record)
    del record["t_wall_s"]
    with pytest.raises(InvalidInputError, match="t_wall_s"):
        landmarks_from_record(record)


def test_missing_environment_and_bad_options(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="make track-env"):
        find_track_python(tmp_path / "nowhere" / "python")
    with pytest.raises(InvalidInputError, match="does not exist"):
        LandmarkerOptions(video=tmp_path / "missing.mp4")
    with pytest.raises(InvalidInputError, match="exactly one"):
        LandmarkerOptions()
    with pytest.raises(InvalidInputError, match="side must be one of auto, right, left"):
        LandmarkConverter(side="both")


# --- the landmarker process on a drawn video ---------------------------------------------------------------

W, H = 640, 480
SKIN, BACKGROUND = (225, 175, 140), (200, 200, 200)
CHAINS = ([1, 2, 3, 4], [5, 6, 7, 8], [9, 10, 11, 12], [13, 14, 15, 16], [17, 18, 19, 20])
HAND_FRAMES = range(3, 8)  # of 10 frames at 10 fps: 3 empty, 5 with the hand, 2 empty
SCALE_PX_PER_M = 1100.0


def _track_python() -> Path:
    try:
        return find_track_python(None)
    except ConfigError:
        pytest.skip("the tracker's environment .venv-track is absent (run `make track-env`)")


def _hull(points: np.ndarray) -> list[tuple[float, float]]:
    pts = sorted(map(tuple, points.tolist()))

    def half(seq: Any) -> list[Any]:
        out: list[Any] = []
        for p in seq:
            while (
                len(out) >= 2
                and (out[-1][0] - out[-2][0]) * (p[1] - out[-2][1]) - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0]) <= 0
            ):
                out.pop()
            out.append(p)
        return out

    return half(pts)[:-1] + half(reversed(pts))[:-1]


def _hand_picture() -> tuple[np.ndarray, np.ndarray]:
    """A flat cartoon of the model's open right hand, palm to the camera, fingers up; and its keypoints [px]."""
    from PIL import Image, ImageDraw, ImageFilter

    points = HumanHand().keypoints(np.zeros(20))
    px = np.stack([W / 2 + SCALE_PX_PER_M * points[:, 1], H * 0.85 - SCALE_PX_PER_M * points[:, 2]], axis=1)
    image = Image.new("RGB", (W, H), BACKGROUND)
    draw = ImageDraw.Draw(image)
    wrist, arm = px[0], 0.055 * SCALE_PX_PER_M
    draw.polygon(_hull(np.vstack([px[[0, 1, 2, 5, 9, 13, 17]], wrist + [-arm / 2, 40], wrist + [arm / 2, 40]])), fill=SKIN)
    draw.rectangle([wrist[0] - arm / 2, wrist[1] + 20, wrist[0] + arm / 2, H], fill=SKIN)
    for chain in CHAINS:
        width = 0.018 * SCALE_PX_PER_M * (0.85 if chain[0] == 17 else 1.0)
        for a, b in itertools.pairwise(chain):
            draw.line([tuple(px[a]), tuple(px[b])], fill=SKIN, width=round(width))
        for j in chain:
            draw.ellipse([px[j][0] - width / 2, px[j][1] - width / 2, px[j][0] + width / 2, px[j][1] + width / 2], fill=SKIN)
        for j in chain[1:-1]:  # knuckle creases
            d = px[j + 1] - px[j - 1]
            n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
            draw.line([tuple(px[j] + 0.35 * width * n), tuple(px[j] - 0.35 * width * n)], fill=(180, 140, 112), width=2)
    return np.asarray(image.filter(ImageFilter.GaussianBlur(2.0))), px


@pytest.fixture(scope="module")
def hand_video(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    av = pytest.importorskip("av")
    hand, px = _hand_picture()
    blank = np.full((H, W, 3), BACKGROUND, dtype=np.uint8)
    path = tmp_path_factory.mktemp("track") / "hand.mp4"
    with av.open(str(path), "w") as container:
        stream = container.add_stream("mpeg4", rate=10)
        stream.width, stream.height, stream.pix_fmt = W, H, "yuv420p"
        stream.options = {"qscale": "2"}
        for k in range(10):
            for packet in stream.encode(av.VideoFrame.from_ndarray(hand if k in HAND_FRAMES else blank, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path, px


def test_landmarker_finds_the_drawn_hand(hand_video: tuple[Path, np.ndarray]) -> None:
    python = _track_python()
    path, px = hand_video
    with LandmarkerProcess(LandmarkerOptions(video=path), python=python) as process:
        records = list(process.records(timeout_s=60.0))
        assert process.wait() == 0
    assert records[0]["kind"] == "ready" and records[0]["image_size"] == [W, H] and records[0]["mediapipe"] == "0.10.21"
    assert records[-1] == {"kind": "ended", "frames": 10, "reason": "end of video"}
    frames = [landmarks_from_record(r) for r in records[1:-1]]
    assert [f.frame for f in frames] == list(range(10))
    np.testing.assert_allclose([f.t_video_s for f in frames], np.arange(10) / 10, atol=1e-6)
    assert not any(f.found for f in frames if f.frame not in HAND_FRAMES)  # nothing in the empty frames
    found = [f for f in frames if f.found]
    assert len(found) >= 4, f"MediaPipe found the drawn hand in only {len(found)} of 5 frames"
    converter = LandmarkConverter(mirrored=False, side="right")
    for f in found:
        assert f.handedness == "Left" and f.handedness_score is not None and f.handedness_score > 0.6
        assert f.image_landmarks is not None and f.world_landmarks_m is not None
        image_px = f.image_landmarks[:, :2] * [W, H]
        for k in (0, 4, 8, 12, 16, 20):  # wrist and fingertips where they were drawn, within 4 % of the width
            assert np.linalg.norm(image_px[k] - px[k]) < 25.0, (k, image_px[k], px[k])
        palm_m = float(np.linalg.norm(f.world_landmarks_m[9] - f.world_landmarks_m[0]))
        assert 0.06 < palm_m < 0.13  # metres: a hand's wrist-to-knuckle distance
        conversion = converter.convert(f, float(f.t_video_s or 0.0))
        assert conversion.status == "ok" and conversion.frame is not None and conversion.side == "right"
        normal = palm_frame_rotation(f.world_landmarks_m, side="right")[:, 0]
        assert normal[2] < -0.5  # the palm faces the camera (its normal points back along the depth axis)
        tips = conversion.frame.keypoints_palm_m[[8, 12, 16, 20]]
        assert np.all(tips[:, 2] > 0.1)  # fingers up, straight-ish: the tips far out along the palm's z
        wrong = LandmarkConverter(mirrored=False, side="left").convert(f, 0.0)
        assert wrong.frame is None and wrong.status == "wrong_side" and "a right hand (MediaPipe label 'Left'" in wrong.message


def test_landmarker_reports_a_file_it_cannot_open(tmp_path: Path) -> None:
    python = _track_python()
    bogus = tmp_path / "not_a_video.mp4"
    bogus.write_text("this is no video\n")
    with LandmarkerProcess(LandmarkerOptions(video=bogus), python=python) as process:
        records = list(process.records(timeout_s=60.0))
        assert process.wait() == 2
    assert len(records) == 1 and records[0]["kind"] == "error" and f"cannot open video file {bogus}" in records[0]["message"]


def _track_cli(argv: list[str]) -> int:
    """``respilot track ARGV`` (run in a child process by the test below)."""
    from respilot.cli import track

    parser = argparse.ArgumentParser(prog="respilot")
    track.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["track", *argv])
    try:
        return int(args.run(args))
    except RespilotError as error:  # as respilot's main does
        print(f"respilot track: error: {error}", file=sys.stderr)
        return 2


def test_track_publishes_frames_and_status_to_another_process(hand_video: tuple[Path, np.ndarray], tmp_path: Path) -> None:
    python = _track_python()
    pytest.importorskip("zenoh")
    from respilot.transport import keys
    from respilot.transport.messages import HandFrameMessage, StatusMessage, decode_message, to_hand_frame
    from respilot.transport.session import free_tcp_port, loopback_options, open_session

    path, _ = hand_video
    out = tmp_path / "tracked.npz"
    port = free_tcp_port()
    session = open_session(loopback_options(port, listen=True))
    frames: list[bytes] = []
    statuses: list[bytes] = []
    try:
        session.declare_subscriber(keys.hand_frame_key("allegro_right"), lambda s: frames.append(s.payload.to_bytes()))
        session.declare_subscriber(keys.status_key("allegro_right"), lambda s: statuses.append(s.payload.to_bytes()))
        argv = ["--video", str(path), "--side", "right", "--max-frames", "7", "--out", str(out), "--python", str(python)]
        argv += ["--connect", f"tcp/127.0.0.1:{port}", "--no-multicast", "--wait", "20"]
        code = "import sys; from tests.test_track import _track_cli; sys.exit(_track_cli(sys.argv[1:]))"
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        done = subprocess.run([sys.executable, "-c", code, *argv], cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr[-2000:]
        deadline = time.monotonic() + 5.0
        while not any(b"ended" in s for s in statuses) and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        session.close()
    received = [decode_message(p, HandFrameMessage, "hand_frame") for p in frames]
    status = [decode_message(p, StatusMessage, "status") for p in statuses]
    assert {s.component for s in status} == {"tracker"}
    assert 3 <= len(received) <= 4  # frames 3..6 show the hand
    empty = 7 - len(received)  # frames 0, 1, 2 are empty (and 3, should MediaPipe miss the hand's first frame)
    assert [s.status for s in status] == ["no_hand"] * empty + ["tracking", "ended"]
    assert [s.message for s in status][:empty] == [f"frame {k}: no hand in view" for k in range(empty)]
    assert status[-2].message == f"frame {empty}: tracking the right hand"
    assert "max frames after 7 frames" in status[-1].message
    assert all(m.side == "right" for m in received)
    assert [m.seq for m in received] == list(range(len(received)))
    hand_frames = [to_hand_frame(m) for m in received]
    np.testing.assert_allclose([f.timestamp_s for f in hand_frames], np.arange(7 - len(received), 7) / 10, atol=1e-6)
    assert f"{len(received)} published on respilot/allegro_right/hand_frame" in done.stdout
    recording = load_recording(out)  # what teleop --recording reads
    assert len(recording) == len(received)
    check_timeline(recording, out)
    check_side(recording, "right", out)
    assert recording.keypoints_m is not None
    np.testing.assert_allclose(recording.keypoints_m, [f.keypoints_palm_m for f in hand_frames], atol=1e-12)
    with np.load(out) as archive:
        assert archive["side"].tolist() == ["right"] * len(received)
        assert archive["frame"].tolist() == list(range(7 - len(received), 7))
