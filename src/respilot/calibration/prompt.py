"""What the operator sees and presses during guided calibration: the prompter contract and the terminal one.

Where this sits: at the operator's end of :class:`~respilot.calibration.guided_session.GuidedSession`, which
shows every prompt and state change on each prompter (:meth:`CalibrationPrompter.show_calibration_pose`) and
collects the operator's commands from them (:meth:`CalibrationPrompter.poll_commands`: ``redo``, ``skip``,
``quit``). :class:`TerminalPrompter` prints to a terminal and reads single keys without Enter (``r`` redo,
``s`` skip, ``q`` quit, through :class:`~respilot.io.devices.TerminalToggles`); a browser view implements the
same two methods.
"""

from __future__ import annotations

import sys
import time
from typing import IO, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["KEYS", "CalibrationPrompter", "TerminalPrompter"]

KEYS = {"r": "redo", "s": "skip", "q": "quit"}
"""The terminal's single keys and the commands they send."""


@runtime_checkable
class CalibrationPrompter(Protocol):
    """Something that shows the operator the current pose and state, and hands back their commands."""

    def show_calibration_pose(
        self,
        index: int,
        total: int,
        pose_id: str,
        instruction: str,
        robot_q_rad: NDArray[np.float64],
        human_keypoints_m: NDArray[np.float64],
        state_text: str,
    ) -> None:
        """Show pose ``index`` (0-based) of ``total``: its id, the instruction, the robot configuration [rad]
        (the hand's joint order), the nominal human keypoints (21, 3) [m] and what is happening now
        (``state_text``, e.g. ``"holding 0.4/1.0 s"`` or ``"rejected: unsteady ...: hold again"``). Called at
        every change and, while a hold is collected, a few times a second; the end (``done: ...``,
        ``quit: ...``) comes with the last pose shown."""
        ...

    def poll_commands(self) -> list[str]:
        """Commands given since the last call (``redo``, ``skip``, ``quit``), oldest first; never blocks."""
        ...


class TerminalPrompter:
    """Prints prompts and states to ``out``; reads ``r``/``s``/``q`` from ``keys_stream`` (None: no keys).

    With a TTY ``out``, hold progress is redrawn on one line; otherwise only state changes are printed.
    """

    def __init__(self, out: IO[str] | None = None, *, keys_stream: IO[str] | None = None, read_keys: bool = True) -> None:
        self.out = sys.stdout if out is None else out
        self._shown: tuple[int, str] | None = None
        self._last_state = ""
        self._progress_line = False
        try:
            self._tty = self.out.isatty()
        except (AttributeError, ValueError):
            self._tty = False
        self._keys = None
        if read_keys:
            from respilot.io.devices import TerminalToggles

            self._keys = TerminalToggles(KEYS, stream=keys_stream)
            self._print("keys: r = redo the previous pose, s = skip this pose, q = quit")

    def _print(self, text: str) -> None:
        if self._progress_line:
            self.out.write("\n")
            self._progress_line = False
        self.out.write(text + "\n")
        self.out.flush()

    def show_calibration_pose(
        self,
        index: int,
        total: int,
        pose_id: str,
        instruction: str,
        robot_q_rad: NDArray[np.float64],
        human_keypoints_m: NDArray[np.float64],
        state_text: str,
    ) -> None:
        if index >= 0 and self._shown != (index, pose_id):
            self._shown, self._last_state = (index, pose_id), ""
            self._print(f"pose {index + 1}/{total} {pose_id}: {instruction}")
        if state_text == self._last_state:
            return
        self._last_state = state_text
        if state_text.startswith("holding "):
            if self._tty:
                self.out.write("\r  " + state_text.ljust(40))
                self.out.flush()
                self._progress_line = True
            return
        self._print("  " + state_text)

    def poll_commands(self) -> list[str]:
        if self._keys is None:
            return []
        return [event.finger for event in self._keys.poll(time.monotonic())]

    def close(self) -> None:
        if self._keys is not None:
            self._keys.close()
            self._keys = None
