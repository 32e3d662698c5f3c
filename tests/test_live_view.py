"""The live view, looked at as a user would: a real viser server fed by a real control loop (HKVM and the
constraint projection on a simulated clock), opened in headless Chromium over the DevTools protocol.

Checks: the browser connects and gets the scene (the robot is drawn where the camera says it is); a new
command q changes the robot's pixels and not the operator's; R_c shows as orange fingertips and in the panel
with the stage timings; with pinch intent, a pinch engages the index (orange, "engaged by intent" in the panel)
and a press holds it open (teal tips); the calibration mode shows the instruction and delivers Redo / Skip
presses. The screenshots are kept in ``build/test-artifacts/live_view_*.png``. Skipped without Chromium or viser.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from respilot.errors import ConfigError, InvalidInputError
from respilot.factory import build_pipeline, build_retargeter
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.human_poses import RELAXED, pinch_pose
from respilot.hands.robot import RobotHand
from respilot.io.toggles import ScriptedToggles
from respilot.optim.report import Status
from respilot.pipeline import Controller, ControllerConfig, FanOutSink, InMemorySink, LoopRunner, RecordedFrames
from respilot.pipeline.controller import Command
from respilot.pipeline.intent import PinchIntent
from respilot.transport.session import free_tcp_port
from tests.cdp_browser import Browser, chromium_path

pytest.importorskip("viser", reason="the live view needs respilot[view] (viser)")
from respilot.view import LiveView, MujocoHandGeometry, UrdfHandGeometry, hand_geometry

ARTIFACTS = Path(__file__).resolve().parents[1] / "build" / "test-artifacts"
WAIT_S = 60.0  # a liveness bound (software WebGL on a loaded machine), not a speed figure
ORANGE = np.array([255, 120, 0])
TEAL = np.array([0, 170, 190])


@pytest.fixture(scope="module")
def hand() -> RobotHand:
    return RobotHand.load("allegro_right")


@pytest.fixture(scope="module")
def view(hand: RobotHand) -> Iterator[LiveView]:
    with LiveView(hand, port=free_tcp_port(), host="127.0.0.1") as live:
        yield live


@pytest.fixture(scope="module")
def browser(view: LiveView) -> Iterator[Browser]:
    executable = chromium_path()
    if executable is None:
        pytest.skip("headless Chromium is not installed (apt-get install chromium)")
    page = Browser(executable, width=1280, height=720)
    try:
        page.open(view.url)
        yield page
    finally:
        page.close()


def _wait(condition: Any, what: str) -> Any:
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        value = condition()
        if value is not None and value is not False and not (isinstance(value, (dict, list)) and not value):
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def _frames(angles_rad: np.ndarray, n: int = 20) -> list[HandFrame]:
    keypoints = HumanHand().keypoints(angles_rad)
    return [HandFrame(0.01 * i, angles_rad, keypoints) for i in range(n)]


def _pinch_frames(gaps_mm: list[float]) -> list[HandFrame]:
    """Keypoint frames at 100 Hz of an open model hand whose thumb tip is ``gaps_mm`` beyond the index tip (a tip
    pinch; the middle and ring tips far away)."""
    frames = []
    for k, gap in enumerate(gaps_mm):
        points = HumanHand().keypoints(np.zeros(20)).copy()
        axis = points[8] - points[6]
        points[4] = points[8] + 1e-3 * gap * axis / np.linalg.norm(axis)
        points[12] += (0.0, 0.0, 0.2)
        points[16] += (0.0, 0.0, 0.2)
        frames.append(HandFrame(0.01 * k, None, points))
    return frames


def _run_loop(
    hand: RobotHand,
    view: LiveView,
    frames: list[HandFrame],
    constrained: tuple[str, ...] = (),
    intent: PinchIntent | None = None,
    presses: tuple[float, ...] = (),
) -> InMemorySink:
    """The control loop with the view as its callbacks and one of its sinks, on a simulated clock."""
    pipeline = build_pipeline(build_retargeter("hkvm", hand), constrained=constrained, intent=intent)
    commands = InMemorySink()
    runner = LoopRunner(
        Controller(hand, ControllerConfig(filter_alpha=0.5)),
        pipeline,
        RecordedFrames(frames),
        FanOutSink(commands, view),
        toggles=[ScriptedToggles([(t, "index") for t in presses])],
        on_frame=view.on_frame,
        on_result=view.on_result,
    )
    stats = runner.run(duration_s=max(0.25, 0.01 * len(frames) + 0.05), realtime=False)
    assert stats.error_count == 0, stats.errors
    return commands


def _client(view: LiveView) -> Any:
    clients = _wait(lambda: view.server.get_clients(), "the browser to connect")
    client = next(iter(clients.values()))
    initial = view.server.initial_camera.position
    _wait(
        lambda: client.camera.update_timestamp > 0 and np.allclose(client.camera.position, initial, atol=1e-4),
        "the browser to report the view's camera",
    )
    return client


def _box(client: Any, points_world_m: np.ndarray, pad_px: int, shape: tuple[int, int]) -> tuple[slice, slice]:
    """The pixel box (rows, columns) around world points seen by the client's camera (OpenCV convention)."""
    camera = client.camera
    w, x, y, z = camera.wxyz
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    in_camera = (points_world_m - camera.position) @ rotation
    assert (in_camera[:, 2] > 0).all(), "the points are behind the camera"
    height, width = shape
    focal_px = 0.5 * height / np.tan(0.5 * camera.fov)
    u = 0.5 * width + focal_px * in_camera[:, 0] / in_camera[:, 2]
    v = 0.5 * height + focal_px * in_camera[:, 1] / in_camera[:, 2]
    rows = slice(max(int(v.min()) - pad_px, 0), min(int(v.max()) + pad_px, height))
    columns = slice(max(int(u.min()) - pad_px, 0), min(int(u.max()) + pad_px, width))
    assert rows.stop > rows.start and columns.stop > columns.start, "the points are off screen"
    return rows, columns


def _changed(a: np.ndarray, b: np.ndarray, box: tuple[slice, slice], block_px: int = 1) -> float:
    """Fraction of the box's pixels (or ``block_px``-square blocks of them, averaged) that changed visibly.

    Blocks make the measure blind to how sharply a shape is drawn: on a slow machine the page lowers its render
    resolution, which softens every edge (about 5 % of a still hand's pixels change), while a hand that moved by
    a few pixels still changes about a third of its 8 px blocks."""

    def blocks(image: np.ndarray) -> np.ndarray:
        x = image[box].astype(float)
        rows, columns = (x.shape[0] // block_px) * block_px, (x.shape[1] // block_px) * block_px
        return x[:rows, :columns].reshape(rows // block_px, block_px, columns // block_px, block_px, -1).mean(axis=(1, 3))

    diff = np.abs(blocks(a) - blocks(b)).sum(axis=-1)
    return float((diff > 40).mean())


def _dark(image: np.ndarray, box: tuple[slice, slice]) -> float:
    """Fraction of the box's pixels as dark as the robot's links (the background and grid are light)."""
    return float((image[box].max(axis=-1) < 110).mean())


def _orange(image: np.ndarray, box: tuple[slice, slice]) -> int:
    return int((np.abs(image[box].astype(int) - ORANGE).max(axis=-1) < 60).sum())


def test_the_page_shows_both_hands_and_follows_the_loop(hand: RobotHand, view: LiveView, browser: Browser) -> None:
    relaxed = np.asarray(RELAXED)
    commands = _run_loop(hand, view, _frames(relaxed))
    client = _client(view)
    size = (browser.height, browser.width)
    q_a = commands.commands[-1].q
    robot_box = _box(client, view.scene.robot_world_points_m(q_a), 40, size)
    human_box = _box(client, view.scene.human_world_points_m(HumanHand().keypoints(relaxed)), 15, size)
    assert robot_box[1].start > human_box[1].stop, "the robot is drawn right of the operator"

    previous: list[np.ndarray] = []

    def robot_drawn() -> np.ndarray | None:  # and the page settled (it fades the scene in)
        image = browser.screenshot(ARTIFACTS / "live_view.png")
        settled = bool(previous) and np.array_equal(previous[-1], image)
        previous.append(image)
        return image if settled and _dark(image, robot_box) > 0.05 and "converged" in browser.text() else None

    before = _wait(robot_drawn, "the robot to be drawn")  # the client received the scene and the first command
    text = browser.text()
    assert "frames: 20" in text and "every finger free" in text and "total" in text, text
    assert _dark(before, human_box) > 0.002, "the operator's keypoints are drawn"

    # a new command (the sink's side): only the robot moves
    q_b = q_a.copy()
    q_b[hand.finger_slice("index")] = hand.clip(np.full(16, 1.2))[hand.finger_slice("index")]
    q_b[hand.finger_slice("middle")] = hand.clip(np.full(16, 1.0))[hand.finger_slice("middle")]
    view.write(Command(commands.commands[-1].time_s, q_b, Status.CONVERGED, ""))

    def robot_moved() -> np.ndarray | None:
        image = browser.screenshot(ARTIFACTS / "live_view_q.png")
        return image if _changed(before, image, robot_box) > 0.03 else None

    after = _wait(robot_moved, "the robot to move")
    assert _changed(before, after, human_box, block_px=8) < 0.01, "the operator did not change"

    # an index pinch with the index constrained: orange tips on both hands, R_c and timings in the panel
    _run_loop(hand, view, _frames(np.asarray(pinch_pose("index"))), constrained=("index",))

    def constrained_shown() -> np.ndarray | None:
        image = browser.screenshot(ARTIFACTS / "live_view_pinch.png")
        return image if "index to the thumb" in browser.text() and _orange(image, robot_box) > 30 else None

    pinched = _wait(constrained_shown, "R_c to show")
    assert _orange(pinched, human_box) > 5, "the operator's constrained tips are orange"
    assert _orange(before, robot_box) == 0, "nothing was orange while every finger was free"
    assert view.errors == [] and view.pushes > 0


def test_calibration_mode_shows_the_target_and_delivers_button_presses(hand: RobotHand, view: LiveView, browser: Browser) -> None:
    pressed: list[str] = []
    view.on_command(pressed.append)
    view.poll_commands()
    target_q = hand.clip(np.r_[np.zeros(4), np.full(4, 0.9), np.zeros(8)])
    view.show_calibration_pose(
        1, 5, "middle_curl", "Curl the middle finger like the robot", target_q, None, state_text="hold still"
    )
    _wait(lambda: "pose 2 of 5: middle_curl" in browser.text(), "the calibration panel")
    text = browser.text()
    assert "Curl the middle finger like the robot" in text and "hold still" in text
    for label in ("Redo", "Skip"):
        clicked = browser.evaluate(
            f"(() => {{ const b = [...document.querySelectorAll('button')].find(e => e.innerText.trim() === '{label}');"
            " if (!b) return false; b.click(); return true; })()"
        )
        assert clicked, f"no {label} button on the page"
    _wait(lambda: len(pressed) == 2, "the presses to arrive")
    assert pressed == ["redo", "skip"]
    assert view.poll_commands() == ["redo", "skip"] and view.poll_commands() == []
    browser.screenshot(ARTIFACTS / "live_view_calibration.png")
    view.show_live()
    _wait(lambda: "pose 2 of 5" not in browser.text(), "the calibration panel to close")


def _teal(image: np.ndarray, box: tuple[slice, slice]) -> int:
    return int((np.abs(image[box].astype(int) - TEAL).max(axis=-1) < 60).sum())


PINCH_MM = [*np.linspace(60.0, 5.0, 23), *[5.0] * 20]  # closing to a held 5 mm pinch: engaged at about 29 mm


def test_the_page_shows_the_pinch_intent(hand: RobotHand, view: LiveView, browser: Browser) -> None:
    commands = _run_loop(hand, view, _pinch_frames(PINCH_MM), intent=PinchIntent.default())
    client = _client(view)
    size = (browser.height, browser.width)
    robot_box = _box(client, view.scene.robot_world_points_m(commands.commands[-1].q), 40, size)

    def engaged() -> np.ndarray | None:
        image = browser.screenshot(ARTIFACTS / "live_view_intent.png")
        text = browser.text()
        return image if "engaged by intent" in text and "index: intent 5 mm" in text and _orange(image, robot_box) > 30 else None

    image = _wait(engaged, "the pinch intent to show")
    assert "Pinch intent" in browser.text() and _teal(image, robot_box) == 0
    # a press while the pinch is held: the index is held open, its tips teal, nothing orange
    commands = _run_loop(hand, view, _pinch_frames(PINCH_MM), intent=PinchIntent.default(), presses=(0.33,))

    def held() -> np.ndarray | None:
        image = browser.screenshot(ARTIFACTS / "live_view_intent_held.png")
        return image if "held open by the pedal" in browser.text() and _teal(image, robot_box) > 30 else None

    assert _orange(_wait(held, "the held-open finger to show"), robot_box) == 0
    assert view.errors == []


def test_mujoco_and_urdf_geometry_agree(hand: RobotHand) -> None:
    pytest.importorskip("mujoco")
    mujoco_shapes, urdf_shapes = MujocoHandGeometry(hand), UrdfHandGeometry(hand)
    assert mujoco_shapes.shapes == urdf_shapes.shapes
    tips = [i for i, s in enumerate(urdf_shapes.shapes) if s.is_tip]
    assert sorted(urdf_shapes.shapes[i].finger or "" for i in tips) == sorted(hand.fingertips)
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = rng.uniform(hand.lower_rad, hand.upper_rad)
        (p_m, r_m), (p_u, r_u) = mujoco_shapes.poses(q), urdf_shapes.poses(q)
        np.testing.assert_allclose(p_m, p_u, atol=1e-9)
        np.testing.assert_allclose(np.abs(np.sum(r_m * r_u, axis=1)), 1.0, atol=1e-9)  # same rotation, q or -q
        # the fingertip spheres sit at the hand's fingertip keypoints (tip convention: sphere centre)
        keypoints = hand.keypoint_positions(q)
        for i in tips:
            finger = urdf_shapes.shapes[i].finger
            np.testing.assert_allclose(p_u[i], keypoints[hand.keypoint_names.index(f"{finger}_tip")], atol=1e-9)


def test_bad_input_is_refused(hand: RobotHand, view: LiveView) -> None:
    q = hand.clip(np.zeros(hand.n_joints))
    with pytest.raises(InvalidInputError, match="index must be in 0..4"):
        view.show_calibration_pose(5, 5, "fist", "make a fist", q)
    with pytest.raises(InvalidInputError, match="robot_q_rad must be 16 finite angles"):
        view.show_calibration_pose(0, 5, "fist", "make a fist", np.zeros(15))
    with pytest.raises(InvalidInputError, match=r"human_keypoints_m must be finite with shape \(21, 3\)"):
        view.show_calibration_pose(0, 5, "fist", "make a fist", q, np.zeros((20, 3)))
    with pytest.raises(InvalidInputError, match="q must have shape"):
        UrdfHandGeometry(hand).poses(np.zeros(3))
    with pytest.raises(InvalidInputError, match="hand geometry source must be 'auto', 'mujoco' or 'urdf'"):
        hand_geometry(hand, "stl")
    with pytest.raises(ConfigError, match="rate_hz"):
        LiveView(hand, port=free_tcp_port(), host="127.0.0.1", rate_hz=0.0)


def test_view_options_open_a_view_and_chain_callbacks(hand: RobotHand) -> None:
    import argparse

    from respilot.cli.view_options import add_view_options, chain, close_view, open_view, with_view

    parser = argparse.ArgumentParser()
    add_view_options(parser)
    assert open_view(parser.parse_args([]), hand) is None
    with pytest.raises(ConfigError, match="--view-port must be 1-65535"):
        open_view(parser.parse_args(["--view", "--view-port", "0"]), hand)
    port = free_tcp_port()
    view = open_view(parser.parse_args(["--view", "--view-port", str(port), "--view-host", "127.0.0.1"]), hand)
    try:
        assert view.port == port and view.url == f"http://127.0.0.1:{port}"
        seen: list[object] = []
        frame = _frames(np.asarray(RELAXED), n=1)[0]
        callback = chain(seen.append, None, view.on_frame)
        assert callback is not None
        callback(frame)
        assert seen == [frame] and view._frame is frame
        sink = with_view(InMemorySink(), view)
        sink.write(Command(0.0, hand.clip(np.zeros(16)), Status.CONVERGED, ""))
        assert view._command is not None and chain(None) is None
    finally:
        close_view(view)


def test_teleop_serves_the_view_while_it_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from respilot.bench.trajectory import benchmark_trajectory
    from respilot.cli import main
    from respilot.pipeline import load_command_recording

    t, angles = benchmark_trajectory(60, seed=2)
    recording = tmp_path / "session.npz"
    np.savez(recording, t=t, glove_angles=angles, keypoints=HumanHand().keypoints(angles))
    port = free_tcp_port()
    argv = ["teleop", "--recording", str(recording), "--out", str(tmp_path / "c.npz"), "--realtime", "--worker", "thread"]
    assert main([*argv, "--view", "--view-port", str(port), "--view-host", "127.0.0.1"]) == 0
    err = capsys.readouterr().err
    assert f"live view: http://127.0.0.1:{port}" in err or "the view uses" in err
    assert len(load_command_recording(tmp_path / "c.npz").t) > 100
    assert main([*argv, "--view", "--view-port", "0"]) == 2
    assert "--view-port must be 1-65535" in capsys.readouterr().err


def test_a_glove_only_frame_is_drawn_on_a_model_hand(hand: RobotHand) -> None:
    from tests.waiting import wait_until

    angles = pinch_pose("index")
    with LiveView(hand, port=free_tcp_port(), host="127.0.0.1") as live:
        live.on_frame(HandFrame(0.0, np.asarray(angles)))
        joints = live.scene._joints
        assert wait_until(lambda: joints.visible and np.asarray(joints.points).shape == (21, 3), 10.0)
        np.testing.assert_allclose(joints.points, HumanHand().keypoints(np.asarray(angles)), atol=1e-6)
