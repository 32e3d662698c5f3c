"""The calibration contact sheet: one picture of every pose in a library, for the operator.

Each cell shows one calibration pose twice: the robot configuration beside the nominal human
configuration (the 21-keypoint skeleton of the library's human hand). The fingers the pose calibrates
are drawn in green, the others in light grey, so the operator sees which fingers to place and how.

The robot is drawn in one of two styles (``style``):

- ``render``: shaded 3D renders of the simulated hand (:func:`respilot.sim.pictures.render_configurations`,
  MuJoCo offscreen, the same URDF the retargeters use) from two views, onto the palm from the wrist side
  (fingers up, thumb to the right) and from the thumb side, every pose at the same scale.
- ``sticks``: a stick figure through the robot's joint origins, the fingertip spheres to scale and the
  palm's front face, seen from the human drawing's oblique viewpoint on the palm side.

``auto`` (the default) renders when :func:`~respilot.sim.render.rendering_available` (MuJoCo installed and
an offscreen OpenGL context, e.g. ``MUJOCO_GL=egl`` headless) and falls back to the stick figures otherwise.
The human hand is always the stick figure (:mod:`respilot.calibration.sticks`: projected orthographically from a
fixed camera, +z up the page, one scale for every drawing, drawn far to near).

matplotlib is an optional dependency (``pip install 'respilot[viz]'``); it is imported only when a sheet
is rendered, and rendering uses the Agg (file-only) canvas.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.poses import CalibrationPose, PoseLibrary, load_pose_library
from respilot.calibration.sticks import (
    ACTIVE_COLOUR,
    PALM_COLOUR,
    VIEW_AZIMUTH_DEG,
    VIEW_ELEVATION_DEG,
    _Camera,
    _colour,
    _draw_hand,
    _Drawing,
    _frames,
    _human_drawing,
    _robot_drawing,
)
from respilot.errors import ConfigError
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.io.atomic import write_atomic

COLUMNS = 4
CELL_SIZE_IN = 4.0  # each pose's cell is square; 4 x 6 cells at DPI make 2400 x 3600 px
HEADER_IN = 0.6
DPI = 150
_TITLE_FRACTION = 0.24  # of a cell's height, above the drawings
_LABEL_FRACTION = 0.05  # of a cell's height, below them ("robot", "human")
_WRAP_CHARS = 64

STYLES = ("auto", "render", "sticks")
"""How the robot is drawn: ``render`` (shaded 3D, needs MuJoCo rendering), ``sticks``, or ``auto`` (render if possible)."""
RENDER_VIEWS = ("palm", "side")  # the robot's views in render style, top to bottom
_RENDER_SPLIT = 0.6  # of the robot's picture height, the first view's share


def resolve_style(style: str) -> str:
    """``render`` or ``sticks`` for a requested style (``auto``: render where MuJoCo can render offscreen).

    Raises:
        ConfigError: an unknown style, or ``render`` where no offscreen renderer can be made.
    """
    if style not in STYLES:
        raise ConfigError(f"unknown drawing style {style!r}; known: {', '.join(STYLES)}")
    if style == "sticks":
        return style
    try:
        from respilot.sim.render import rendering_available, rendering_unavailable_reason
    except ImportError as error:  # pragma: no cover - the module itself imports without MuJoCo
        available, reason = False, str(error)
    else:
        available = rendering_available()
        reason = rendering_unavailable_reason()
    if available:
        return "render"
    if style == "render":
        raise ConfigError(f"style 'render' needs MuJoCo and an offscreen OpenGL context (pip install 'respilot[sim]'): {reason}")
    return "sticks"


def render_contact_sheet(
    path: str | Path, *, library: PoseLibrary | None = None, hand: RobotHand | None = None, style: str = "auto"
) -> Path:
    """Draw every pose of ``library`` (robot beside human, active fingers in green) into a PNG at ``path``.

    Args:
        path: the PNG to write (atomically; parent folders are created).
        library: the pose library; by default ``load_pose_library(hand=hand)``.
        hand: the robot hand the library is for; by default the Allegro right hand.
        style: how the robot is drawn: ``auto`` (default: 3D renders where possible), ``render`` or ``sticks``.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ConfigError: matplotlib is not installed, the library has no poses, an unknown style, or
            ``render`` where no offscreen renderer can be made.
        HandDescriptionError: ``library`` is for another robot hand.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise ConfigError("the contact sheet needs matplotlib: pip install 'respilot[viz]'") from None
    # The Agg canvas is attached to the figure directly instead of through matplotlib.use("Agg"):
    # that would switch the backend of (and close every figure in) a caller's interactive pyplot session.
    hand = hand if hand is not None else RobotHand.load("allegro_right")
    library = library if library is not None else load_pose_library(hand=hand)
    library.check_hand(hand)
    if not library.poses:
        raise ConfigError(f"pose library {library.id!r} has no poses to draw")
    style = resolve_style(style)
    human = HumanHand(library.human_hand_length_m, library.human_hand_breadth_m)
    camera = _Camera.looking(VIEW_ELEVATION_DEG, VIEW_AZIMUTH_DEG)
    human_drawings = [_human_drawing(human, pose) for pose in library.poses]

    rows = max(1, -(-len(library.poses) // COLUMNS))
    width_in, height_in = CELL_SIZE_IN * COLUMNS, CELL_SIZE_IN * rows + HEADER_IN
    figure = Figure(figsize=(width_in, height_in), dpi=DPI, facecolor="white")
    FigureCanvasAgg(figure)
    cell_w, cell_h = 1.0 / COLUMNS, CELL_SIZE_IN / height_in
    top = 1.0 - HEADER_IN / height_in
    axes_h = (1.0 - _TITLE_FRACTION - _LABEL_FRACTION) * cell_h
    robot: list[Any]  # per pose: a _Drawing (sticks) or an (H, W, 3) picture (render)
    if style == "render":
        # the robot's pictures take half the cell, at the figure's own pixel size
        robot_width_in = CELL_SIZE_IN / 2
        robot = robot_pictures(hand, library.poses, round(robot_width_in * DPI), round(axes_h * height_in * DPI))
        (human_frame,) = _frames(camera, (human_drawings,), CELL_SIZE_IN - robot_width_in, axes_h * height_in)
        frames = [(robot_width_in, (np.zeros(2), np.zeros(2))), human_frame]
        view_text = "Robot: onto the palm (top) and from the thumb side.  Human: from the palm side, thumb to the right."
    else:
        robot = [_robot_drawing(hand, pose) for pose in library.poses]
        frames = _frames(camera, (robot, human_drawings), CELL_SIZE_IN, axes_h * height_in)
        view_text = "Seen from the palm side, thumb to the right."

    figure.text(
        0.5,
        1.0 - 0.24 / height_in,
        f"Calibration poses {library.id} for the {hand.name} hand: the robot (left of each pair) and your hand (right)",
        ha="center",
        va="center",
        fontsize=15,
        fontweight="bold",
    )
    figure.text(
        0.5,
        1.0 - 0.46 / height_in,
        f"{view_text}  Green: the fingers this pose calibrates.  "
        f"Light grey: relax them.  Dark grey: palm.  (Library file sha256 {library.digest[:12]}.)",
        ha="center",
        va="center",
        fontsize=11 if style == "sticks" else 9.5,
        color="#333333",
    )
    for k, pose in enumerate(library.poses):
        row, column = divmod(k, COLUMNS)
        left, bottom = column * cell_w, top - (row + 1) * cell_h
        _draw_titles(figure, (left, bottom, cell_w, cell_h), pose)
        offset = left
        for drawing, (axes_width_in, frame), label in (
            (robot[k], frames[0], "robot"),
            (human_drawings[k], frames[1], "human"),
        ):
            axes_w = axes_width_in / width_in
            ax = figure.add_axes((offset, bottom + _LABEL_FRACTION * cell_h, axes_w, axes_h))
            if isinstance(drawing, _Drawing):
                _draw_hand(ax, drawing, camera, frame)
            else:
                _show_picture(ax, drawing)
            figure.text(
                offset + 0.5 * axes_w,
                bottom + 0.55 * _LABEL_FRACTION * cell_h,
                label,
                ha="center",
                va="center",
                fontsize=9,
                color="#555555",
            )
            offset += axes_w
        if column > 0:
            figure.add_artist(_rule(figure, [left, left], [bottom + 0.04 * cell_h, bottom + 0.96 * cell_h]))
        if row > 0:
            figure.add_artist(_rule(figure, [left + 0.04 * cell_w, left + 0.96 * cell_w], [bottom + cell_h] * 2))

    path = Path(path)
    write_atomic(path, lambda file: figure.savefig(file, format="png", dpi=DPI, facecolor="white"))
    figure.clear()
    return path


# ------------------------------------------------------------------------------------------ renders
def _rgba(colour: str) -> tuple[float, float, float, float]:
    value = int(colour[1:], 16)
    return ((value >> 16) / 255, ((value >> 8) & 0xFF) / 255, (value & 0xFF) / 255, 1.0)


def finger_colours(
    hand: RobotHand, pose: CalibrationPose, palette: Mapping[str, str] | None = None
) -> dict[str, tuple[float, float, float, float]]:
    """Render colours of the robot's parts for a pose: its active fingers green, the others light grey (or
    ``palette``'s colour per finger), the palm dark."""
    colours = {finger: _rgba(_colour(finger, pose, palette)) for finger in hand.fingers}
    colours["palm"] = _rgba(PALM_COLOUR)
    return colours


def robot_pictures(
    hand: RobotHand,
    poses: Sequence[CalibrationPose],
    width_px: int,
    height_px: int,
    *,
    views: Sequence[str] = RENDER_VIEWS,
    split: float = _RENDER_SPLIT,
    palette: Mapping[str, str] | None = None,
) -> list[NDArray[np.uint8]]:
    """Per pose one (height_px, width_px, 3) picture: the simulated robot at the pose's configuration from
    ``views`` stacked top to bottom (the first takes ``split`` of the height, the others share the rest),
    coloured by :func:`finger_colours` (with ``palette``), on white."""
    from respilot.sim.pictures import render_configurations

    if len(views) == 1:
        heights = [height_px]
    else:
        first = round(split * height_px)
        rest = height_px - first
        heights = [first] + [rest // (len(views) - 1) + (1 if k < rest % (len(views) - 1) else 0) for k in range(len(views) - 1)]
    configurations = np.array([pose.robot_q_rad for pose in poses], dtype=np.float64)
    colours = [finger_colours(hand, pose, palette) for pose in poses]
    per_view = [
        render_configurations(
            hand,
            configurations,
            views=(view,),
            width=width_px,
            height=height,
            colours=colours,
            backdrop_rgba=(1.0, 1.0, 1.0, 1.0),
        )
        for view, height in zip(views, heights, strict=True)
    ]
    return [np.concatenate([per_view[v][k][0] for v in range(len(views))], axis=0) for k in range(len(poses))]


def _show_picture(ax: Any, picture: NDArray[np.uint8]) -> None:
    ax.imshow(picture, interpolation="nearest", aspect="auto")
    ax.set_axis_off()


# ----------------------------------------------------------------------------------------- drawing
def _draw_titles(figure: Any, rect: tuple[float, float, float, float], pose: CalibrationPose) -> None:
    left, bottom, width, height = rect
    centre, ceiling = left + 0.5 * width, bottom + height
    figure.text(centre, ceiling - 0.03 * height, pose.id, ha="center", va="top", fontsize=12, fontweight="bold")
    figure.text(
        centre,
        ceiling - 0.09 * height,
        textwrap.fill(pose.instruction, _WRAP_CHARS),
        ha="center",
        va="top",
        fontsize=7.5,
        linespacing=1.3,
    )
    figure.text(
        centre,
        ceiling - _TITLE_FRACTION * height,
        "calibrates: " + ", ".join(pose.active_fingers),
        ha="center",
        va="bottom",
        fontsize=8,
        fontweight="bold",
        color=ACTIVE_COLOUR,
    )


def _rule(figure: Any, xs: list[float], ys: list[float]) -> Any:
    from matplotlib.lines import Line2D

    return Line2D(xs, ys, transform=figure.transFigure, color="#dddddd", linewidth=1.0)
