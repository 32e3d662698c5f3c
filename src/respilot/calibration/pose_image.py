"""One calibration pose as a picture for the operator: the robot beside the human hand, active fingers green.

Where this sits: beside guided calibration (:mod:`respilot.calibration.prompt`), which writes the current
pose's picture to a folder (``--pose-images DIR``) so a screen next to the operator can show it. The drawing is
the contact sheet's (:mod:`respilot.calibration.sheet`) for a single pose: the robot as a shaded render of the
simulated hand (MuJoCo offscreen) or, where no renderer exists, as a stick figure; the human as a stick figure.
"""

from __future__ import annotations

import queue
import textwrap
import threading
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.poses import CalibrationPose, PoseLibrary
from respilot.calibration.sheet import resolve_style, robot_pictures
from respilot.calibration.sticks import (
    ACTIVE_COLOUR,
    VIEW_AZIMUTH_DEG,
    VIEW_ELEVATION_DEG,
    _Camera,
    _draw_hand,
    _frames,
    _human_drawing,
    _robot_drawing,
)
from respilot.errors import ConfigError
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.io.atomic import write_atomic

__all__ = ["PoseImageWriter", "human_keypoints_m", "render_pose_picture"]

_WIDTH_IN, _HEIGHT_IN, _DPI = 8.0, 5.0, 100
_TITLE_IN = 1.1


def render_pose_picture(
    path: str | Path, pose: CalibrationPose, *, hand: RobotHand, human: HumanHand, style: str, caption: str = ""
) -> Path:
    """Write a PNG of ``pose`` at ``path`` (atomically): title, instruction, the robot (``style``: ``render``
    or ``sticks``) and the human hand. Raises ConfigError without matplotlib."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise ConfigError("pose pictures need matplotlib: pip install 'respilot[viz]'") from None
    figure = Figure(figsize=(_WIDTH_IN, _HEIGHT_IN), dpi=_DPI, facecolor="white")
    FigureCanvasAgg(figure)
    axes_h_in = _HEIGHT_IN - _TITLE_IN - 0.3
    bottom = 0.25 / _HEIGHT_IN
    title = f"{caption}  {pose.id}" if caption else pose.id
    figure.text(0.5, 1 - 0.12 / _HEIGHT_IN, title, ha="center", va="top", fontsize=14, fontweight="bold")
    figure.text(0.5, 1 - 0.45 / _HEIGHT_IN, textwrap.fill(pose.instruction, 90), ha="center", va="top", fontsize=9)
    figure.text(
        0.5,
        1 - (_TITLE_IN - 0.05) / _HEIGHT_IN,
        "calibrates: " + ", ".join(pose.active_fingers),
        ha="center",
        va="bottom",
        fontsize=10,
        fontweight="bold",
        color=ACTIVE_COLOUR,
    )
    camera = _Camera.looking(VIEW_ELEVATION_DEG, VIEW_AZIMUTH_DEG)
    human_drawing = _human_drawing(human, pose)
    half_in = _WIDTH_IN / 2
    if style == "render":
        picture = robot_pictures(hand, [pose], round(half_in * _DPI), round(axes_h_in * _DPI))[0]
        ax = figure.add_axes((0.0, bottom, 0.5, axes_h_in / _HEIGHT_IN))
        ax.imshow(picture, interpolation="nearest", aspect="auto")
        ax.set_axis_off()
        ((_, human_frame),) = _frames(camera, ([human_drawing],), half_in, axes_h_in)
        ax = figure.add_axes((0.5, bottom, 0.5, axes_h_in / _HEIGHT_IN))
        _draw_hand(ax, human_drawing, camera, human_frame)
    else:
        robot_drawing = _robot_drawing(hand, pose)
        offset = 0.0
        for drawing, (width_in, frame) in zip(
            (robot_drawing, human_drawing),
            _frames(camera, ([robot_drawing], [human_drawing]), _WIDTH_IN, axes_h_in),
            strict=True,
        ):
            ax = figure.add_axes((offset, bottom, width_in / _WIDTH_IN, axes_h_in / _HEIGHT_IN))
            _draw_hand(ax, drawing, camera, frame)
            offset += width_in / _WIDTH_IN
    for x, label in ((0.25, "robot"), (0.75, "your hand")):
        figure.text(x, 0.1 / _HEIGHT_IN, label, ha="center", va="bottom", fontsize=9, color="#555555")
    path = Path(path)
    write_atomic(path, lambda file: figure.savefig(file, format="png", dpi=_DPI, facecolor="white"))
    figure.clear()
    return path


class PoseImageWriter:
    """Writes each prompted pose's picture once, as ``DIR/<nn>_<pose_id>.png``, and copies the current one to
    ``DIR/current.png`` (a viewer can watch that one file).

    Drawing a picture takes about half a second (a render, matplotlib), so by default it is done on a
    background thread and the session does not stall at each prompt; :meth:`close` waits for the pictures
    asked for. Errors of the thread are kept in :attr:`errors`.

    Args:
        folder: where the pictures go (created).
        hand, library: the robot and the pose library.
        style: ``auto`` (render where MuJoCo can render offscreen, else sticks), ``render`` or ``sticks``.
        background: draw on a background thread (False: in ``show``).
    """

    def __init__(
        self, folder: str | Path, *, hand: RobotHand, library: PoseLibrary, style: str = "auto", background: bool = True
    ) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.hand, self.library = hand, library
        self.style = resolve_style(style)
        self.human = HumanHand(library.human_hand_length_m, library.human_hand_breadth_m)
        self.written: dict[str, Path] = {}
        self.errors: list[str] = []
        self._asked: queue.Queue[int | None] = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="respilot-pose-images", daemon=True) if background else None
        if self._thread is not None:
            self._thread.start()

    def path_of(self, index: int) -> Path:
        return self.folder / f"{index + 1:02d}_{self.library.poses[index].id}.png"

    def show(self, index: int) -> None:
        """Make pose ``index``'s picture the current one (drawn the first time it is shown)."""
        if self._thread is None:
            self._draw(index)
        else:
            self._asked.put(index)

    def _draw(self, index: int) -> Path:
        pose = self.library.poses[index]
        path = self.written.get(pose.id)
        if path is None:
            caption = f"{index + 1}/{len(self.library)}"
            path = render_pose_picture(
                self.path_of(index), pose, hand=self.hand, human=self.human, style=self.style, caption=caption
            )
            self.written[pose.id] = path
        drawn = path
        write_atomic(self.folder / "current.png", lambda file: file.write(drawn.read_bytes()))
        return path

    def _run(self) -> None:
        while True:
            index = self._asked.get()
            if index is None:
                return
            while not self._asked.empty():  # only the newest of several asked meanwhile matters
                newer = self._asked.get()
                if newer is None:
                    self._safe_draw(index)
                    return
                index = newer
            self._safe_draw(index)

    def _safe_draw(self, index: int) -> None:
        try:
            self._draw(index)
        except Exception as error:  # a picture must not end the session; it is reported
            self.errors.append(f"pose picture {self.library.poses[index].id}: {type(error).__name__}: {error}")

    def close(self) -> None:
        """Wait for the pictures asked for, then stop the thread (idempotent)."""
        if self._thread is not None:
            self._asked.put(None)
            self._thread.join()
            self._thread = None


def human_keypoints_m(library: PoseLibrary, index: int) -> NDArray[np.float64]:
    """(21, 3) keypoints [m] of the nominal human pose ``index`` on the library's human hand."""
    human = HumanHand(library.human_hand_length_m, library.human_hand_breadth_m)
    return np.asarray(human.keypoints(library.poses[index].human_angles_rad))
