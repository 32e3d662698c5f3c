"""`LiveView`: the operator and the robot hand in the browser while the control loop runs (viser).

Where it sits in the data path: beside the control loop, never in it. The loop hands it each new frame
(``on_frame``), each pipeline result (``on_result``) and each command (it is a command sink: ``write``);
each of those only stores a reference to the newest value. The view's own thread wakes at ``rate_hz``
(30 by default), takes the newest values and pushes what changed to the browser: the operator's 21
keypoints and bones, the robot hand posed by forward kinematics at the commanded q, R_c (fingertip colours
and a panel), with pinch intent each finger's intent state (a panel; held-open fingertips teal), the stage
timings and the status. A slow browser, or a slow forward kinematics, only makes the picture older; the
300 Hz loop never waits for it.

Guided calibration uses the same page: :meth:`LiveView.show_calibration_pose` draws the target robot pose
and the instruction, and the panel's Redo and Skip buttons arrive as callbacks (:meth:`LiveView.on_command`)
and as polled events (:meth:`LiveView.poll_commands`).
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from respilot.errors import ConfigError, InvalidInputError, RespilotError
from respilot.frames import N_KEYPOINTS, HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.pipeline.controller import Command
from respilot.pipeline.core import PipelineResult
from respilot.pipeline.latency import LatencyHistogram
from respilot.pipeline.worker import SWITCH_INTERVAL_S
from respilot.view.hand_geometry import HandGeometry, hand_geometry
from respilot.view.panels import calibration_text, constraints_text, intent_text, status_text, timings_text
from respilot.view.scene import HandScene

__all__ = ["COMMANDS", "CalibrationPose", "LiveView"]

COMMANDS = ("redo", "skip")
"""What the calibration panel's buttons send."""

MAX_QUEUED_COMMANDS = 100
"""Button presses kept for :meth:`LiveView.poll_commands` (older ones are dropped)."""


@dataclass(frozen=True)
class CalibrationPose:
    """What the calibration mode shows: pose ``index`` (from 0) of ``total``."""

    index: int
    total: int
    pose_id: str
    instruction: str
    robot_q_rad: NDArray[np.float64]
    human_keypoints_m: NDArray[np.float64] | None
    state_text: str


class LiveView:
    """A viser page with both hands, R_c, the pinch intent, the stage timings and the status, updated from its own
    thread.

    Args:
        hand: the robot hand the commands are for.
        port: TCP port of the page (``http://host:port``).
        host: address to listen on (``0.0.0.0``: every interface; ``127.0.0.1``: this machine only).
        rate_hz: how often the page is updated.
        geometry: the robot's shapes (default: :func:`~respilot.view.hand_geometry.hand_geometry`, MuJoCo's
            model when installed, else the URDF's collision elements).
        switch_interval_s: the interpreter's thread switch interval while the view runs (None: leave it), as
            for the threaded worker: a short one lets the control loop's thread in soon while this one pushes.
    """

    def __init__(
        self,
        hand: RobotHand,
        *,
        port: int = 8080,
        host: str = "0.0.0.0",
        rate_hz: float = 30.0,
        geometry: HandGeometry | None = None,
        switch_interval_s: float | None = SWITCH_INTERVAL_S,
    ) -> None:
        if not (np.isfinite(rate_hz) and 0 < rate_hz <= 240):
            raise ConfigError(f"the view's rate_hz must be in (0, 240], got {rate_hz}")
        if not 0 <= int(port) <= 65535:
            raise ConfigError(f"the view's port must be 0-65535, got {port}")
        try:
            import viser
        except ImportError:
            raise RespilotError("the live view needs viser: pip install 'respilot[view]'") from None

        self.hand = hand
        self.rate_hz = float(rate_hz)
        self.geometry = geometry if geometry is not None else hand_geometry(hand)
        self._rest_q = hand.clip(np.zeros(hand.n_joints))
        try:
            self.server = viser.ViserServer(host=host, port=int(port), label="respilot", verbose=False)
        except OSError as error:
            raise ConfigError(f"the view cannot listen on {host}:{port}: {error}") from None
        self.server.gui.configure_theme(control_width="medium", show_logo=False)
        self.scene = HandScene(self.server, self.geometry, self._rest_q)
        self._gui()
        # the newest values; the loop's callbacks only replace these references
        self._frame: HandFrame | None = None
        self._hand_model: HumanHand | None = None
        self._result: PipelineResult | None = None
        self._command: Command | None = None
        self._calibration: CalibrationPose | None = None
        self._frames_seen = 0
        self._results_seen = 0
        self._run_ended = False
        self._commands: deque[str] = deque(maxlen=MAX_QUEUED_COMMANDS)
        self._command_callbacks: list[Callable[[str], None]] = []
        self.pushes = 0
        """Updates pushed to the page so far."""
        self.push_ms = LatencyHistogram()
        """How long each push took on the view's thread [ms] (forward kinematics and viser's messages)."""
        self.errors: list[str] = []
        """Why pushes failed (the thread keeps going); the first 20 are kept."""
        self._drawn: dict[str, object] = {}
        self._stop = threading.Event()
        self._previous_interval_s = sys.getswitchinterval()
        self._interval_s = None
        if switch_interval_s is not None and switch_interval_s < self._previous_interval_s:
            self._interval_s = switch_interval_s
            sys.setswitchinterval(switch_interval_s)
        self._thread = threading.Thread(target=self._run, name="respilot-view", daemon=True)
        self._thread.start()

    # -- the loop's side: store the newest value, nothing more --------------------------------------------------

    def on_frame(self, frame: HandFrame) -> None:
        """A ``LoopRunner`` ``on_frame`` callback."""
        self._frame = frame
        self._frames_seen += 1

    def on_result(self, result: PipelineResult) -> None:
        """A ``LoopRunner`` ``on_result`` callback."""
        self._result = result
        self._results_seen += 1

    def write(self, command: Command) -> None:
        """The command sink's side: the robot is drawn at the newest command's q."""
        self._command = command

    def close(self) -> None:
        """The command sink's end: the page says the run ended and stays up until :meth:`stop`."""
        self._run_ended = True

    # -- guided calibration -------------------------------------------------------------------------------------

    def show_calibration_pose(
        self,
        index: int,
        total: int,
        pose_id: str,
        instruction: str,
        robot_q_rad: object,
        human_keypoints_m: object | None = None,
        state_text: str = "",
    ) -> None:
        """Show calibration pose ``index`` (from 0) of ``total``: the robot drawn at the target ``robot_q_rad``
        ((n,) [rad]), the instruction, and ``human_keypoints_m`` ((21, 3) [m], canonical palm frame; None: the
        live frames' keypoints) with ``state_text`` (what the calibration is doing: holding, recorded, ...)."""
        if not (isinstance(total, int) and total > 0 and isinstance(index, int) and 0 <= index < total):
            raise InvalidInputError(f"calibration pose index must be in 0..{total - 1} (of total {total}), got {index}")
        q = np.asarray(robot_q_rad, dtype=np.float64)
        if q.shape != (self.hand.n_joints,) or not np.isfinite(q).all():
            raise InvalidInputError(
                f"calibration pose {pose_id!r}: robot_q_rad must be {self.hand.n_joints} finite angles, got shape {q.shape}"
            )
        points = None
        if human_keypoints_m is not None:
            points = np.asarray(human_keypoints_m, dtype=np.float64)
            if points.shape != (N_KEYPOINTS, 3) or not np.isfinite(points).all():
                raise InvalidInputError(
                    f"calibration pose {pose_id!r}: human_keypoints_m must be finite with shape ({N_KEYPOINTS}, 3), "
                    f"got shape {points.shape}"
                )
        self._calibration = CalibrationPose(
            index, total, str(pose_id), str(instruction), self.hand.clip(q), points, str(state_text)
        )

    def show_live(self) -> None:
        """Leave the calibration mode: back to the commanded robot and the live frames."""
        self._calibration = None

    def on_command(self, callback: Callable[[str], None]) -> None:
        """Call ``callback("redo")`` / ``callback("skip")`` (from the server's thread) on each button press."""
        self._command_callbacks.append(callback)

    def poll_commands(self) -> list[str]:
        """The button presses (``redo``, ``skip``) since the last poll, oldest first."""
        presses = []
        while self._commands:
            presses.append(self._commands.popleft())
        return presses

    def _press(self, command: str) -> None:
        self._commands.append(command)
        for callback in list(self._command_callbacks):
            try:
                callback(command)
            except Exception as error:
                self._error(f"{command} callback: {type(error).__name__}: {error}")

    # -- the page -----------------------------------------------------------------------------------------------

    @property
    def url(self) -> str:
        host = self.server.get_host()
        return f"http://{'localhost' if host in ('0.0.0.0', '::') else host}:{self.server.get_port()}"

    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def client_count(self) -> int:
        """Browsers connected now."""
        return len(self.server.get_clients())

    def stop(self) -> None:
        """Stop the thread and the server (the page shows it lost its connection)."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.server.stop()
        if self._interval_s is not None and sys.getswitchinterval() == self._interval_s:
            sys.setswitchinterval(self._previous_interval_s)

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _gui(self) -> None:
        gui = self.server.gui
        self._status = gui.add_markdown("**waiting for the first frame**")
        with gui.add_folder("Constraints (R_c)"):
            self._constraints = gui.add_markdown("none")
        self._intent_folder = gui.add_folder("Pinch intent", visible=False)  # shown once a result has intent states
        with self._intent_folder:
            self._intent = gui.add_markdown("")
        with gui.add_folder("Stage timings [ms]"):
            self._timings = gui.add_markdown("no result yet")
        self._calibration_folder = gui.add_folder("Calibration", visible=False)
        with self._calibration_folder:
            self._calibration_text = gui.add_markdown("")
            redo = gui.add_button("Redo", hint="record this pose again")
            skip = gui.add_button("Skip", hint="leave this pose out")
        redo.on_click(lambda _: self._press("redo"))
        skip.on_click(lambda _: self._press("skip"))

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        while not self._stop.wait(period):
            start = time.perf_counter()
            try:
                self._push()
                self.push_ms.add((time.perf_counter() - start) * 1e3)
            except Exception as error:  # a bad value or a closing server: say why, keep the page going
                self._error(f"{type(error).__name__}: {error}")

    def _error(self, message: str) -> None:
        if len(self.errors) < 20:
            self.errors.append(message)

    def _changed(self, key: str, value: object) -> bool:
        """Whether ``value`` differs from what was drawn for ``key``: arrays and results by identity (each new
        one is drawn), plain values by equality."""
        drawn = self._drawn.get(key, _NOTHING)
        if drawn is value or (type(value) in (tuple, str) and type(drawn) is type(value) and drawn == value):
            return False
        self._drawn[key] = value
        return True

    def _model_hand(self) -> HumanHand:
        """The human hand model that draws glove-only frames (the default 19 cm hand)."""
        if self._hand_model is None:
            self._hand_model = HumanHand()
        return self._hand_model

    def _push(self) -> None:
        frame, result, command, calibration = self._frame, self._result, self._command, self._calibration
        constrained: frozenset[str] = frozenset()
        if result is not None:
            constrained = result.constrained
        elif command is not None:
            constrained = command.constrained
        states = () if result is None else result.intent_states
        gaps = () if result is None else result.intent_gaps_m
        scene = self.scene
        with self.server.atomic():
            keypoints = None if frame is None else frame.keypoints_palm_m
            if frame is not None and keypoints is None and frame.glove_angles_rad is not None:
                keypoints = self._model_hand().keypoints(frame.glove_angles_rad)  # a glove without a skeleton
            if calibration is not None and calibration.human_keypoints_m is not None:
                keypoints = calibration.human_keypoints_m
            if self._changed("keypoints", keypoints):
                scene.set_human(keypoints)
            shown = frozenset() if calibration is not None else constrained
            shown_states = () if calibration is not None else states
            held = frozenset(f for f, state in shown_states if state == "held_open")
            if self._changed("constrained", (shown, shown_states, calibration is not None)):
                scene.set_human_colours(shown, held)
                scene.set_robot_colours(shown, target=calibration is not None, held_open=held)
                self._constraints.content = constraints_text(self.geometry, shown, shown_states)
            reason = "" if result is None else result.intent
            if self._changed("intent", (states, reason)):
                self._intent_folder.visible = bool(states)
                self._intent.content = intent_text(states, reason, gaps) if states else ""
            q = calibration.robot_q_rad if calibration is not None else (command.q if command is not None else None)
            if q is None and result is not None:
                q = result.q_c
            if q is not None and self._changed("q", q):
                scene.set_robot(np.asarray(q, dtype=np.float64))
            if result is not None and self._changed("result", result):
                self._timings.content = timings_text(result)
            if self._changed("calibration", calibration):
                self._calibration_folder.visible = calibration is not None
                scene.set_instruction(None if calibration is None else calibration.instruction)
                if calibration is not None:
                    self._calibration_text.content = calibration_text(calibration)
            status = status_text(
                frame, result, command, self._frames_seen, self._run_ended, calibration is not None, self.geometry.source
            )
            if self._changed("status", status):
                self._status.content = status
        self.pushes += 1


_NOTHING = object()
