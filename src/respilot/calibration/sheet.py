"""The calibration contact sheet: one picture of every pose in a library, for the operator.

Each cell shows one calibration pose twice: the robot configuration beside the nominal human
configuration (the 21-keypoint skeleton of the library's human hand). The fingers the pose calibrates
are drawn in green, the others in light grey, so the operator sees which fingers to place and how.

The robot is drawn in one of two styles (``style``):

- ``render``: shaded 3D renders of the simulated hand (:func:`respilot.sim.render.render_configurations`,
  MuJoCo offscreen, the same URDF the retargeters use) from two views, onto the palm from the wrist side
  (fingers up, thumb to the right) and from the thumb side, every pose at the same scale.
- ``sticks``: a stick figure through the robot's joint origins, the fingertip spheres to scale and the
  palm's front face, seen from the human drawing's oblique viewpoint on the palm side.

``auto`` (the default) renders when :func:`~respilot.sim.render.rendering_available` (MuJoCo installed and
an offscreen OpenGL context, e.g. ``MUJOCO_GL=egl`` headless) and falls back to the stick figures otherwise.
The human hand is always the stick figure: projected orthographically by this module (a fixed camera, +z
up the page, one scale for every drawing) and drawn far to near, so nearer bones cover farther ones.

matplotlib is an optional dependency (``pip install 'respilot[viz]'``); it is imported only when a sheet
is rendered, and rendering uses the Agg (file-only) canvas.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from respilot.calibration.poses import CalibrationPose, PoseLibrary, load_pose_library
from respilot.errors import ConfigError
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.io.atomic import write_atomic

ACTIVE_COLOUR = "#12a336"
INACTIVE_COLOUR = "#c6c6c6"
PALM_COLOUR = "#3c3c3c"
_ACTIVE_EDGE = "#0a5c1e"
_INACTIVE_EDGE = "#9c9c9c"

ROBOT_TIP_RADIUS_M = 0.012  # the Allegro's fingertip spheres; its tip frames sit at their centres
HUMAN_TIP_RADIUS_M = 0.006  # half the pad-to-pad distance of a human pinch (keypoints lie on the bones)

# Palm box of the robot hands we know, in the palm frame: (x_min, x_max), (y_min, y_max), (z_min, z_max) [m].
# Its front face (x = x_max) is drawn; +x is the palm normal, the side the fingers flex toward.
PALM_BOXES_M: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "allegro_right": ((-0.0297, 0.0111), (-0.0565, 0.0565), (-0.095, 0.0)),
}

# Human keypoint chains (MediaPipe indices) from the wrist; the first segment of each lies in the palm.
HUMAN_CHAINS: dict[str, tuple[int, ...]] = {
    "thumb": (0, 1, 2, 3, 4),
    "index": (0, 5, 6, 7, 8),
    "middle": (0, 9, 10, 11, 12),
    "ring": (0, 13, 14, 15, 16),
    "pinky": (0, 17, 18, 19, 20),
}
HUMAN_PALM_OUTLINE: tuple[int, ...] = (5, 9, 13, 17)

VIEW_ELEVATION_DEG = 20.0
VIEW_AZIMUTH_DEG = 40.0  # camera on the palm side (+x), turned toward the thumb (+y); +z up the page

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

_Segment = tuple[NDArray[np.float64], NDArray[np.float64], str, float]  # from, to, colour, line width [pt]
_Tip = tuple[NDArray[np.float64], float, str]  # centre, radius [m], colour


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
    from respilot.sim.render import render_configurations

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


# ----------------------------------------------------------------------------------------- geometry
@dataclass
class _Drawing:
    """What to draw of one hand in one pose, in its palm frame [m]."""

    segments: list[_Segment] = field(default_factory=list)
    tips: list[_Tip] = field(default_factory=list)
    palm: list[NDArray[np.float64]] = field(default_factory=list)  # (k, 3) closed polygons

    def points(self) -> NDArray[np.float64]:
        out: list[NDArray[np.float64]] = []
        for a, b, _, _ in self.segments:
            out += [a, b]
        for centre, _, _ in self.tips:
            out.append(centre)
        for polygon in self.palm:
            out += list(polygon)
        return np.array(out)

    def max_tip_radius(self) -> float:
        return max((radius for _, radius, _ in self.tips), default=0.0)


@dataclass(frozen=True)
class _Camera:
    """An orthographic camera: screen right, screen up and the direction toward the viewer (palm frame)."""

    right: NDArray[np.float64]
    up: NDArray[np.float64]
    toward: NDArray[np.float64]

    @classmethod
    def looking(cls, elevation_deg: float, azimuth_deg: float) -> _Camera:
        """A camera at ``azimuth_deg`` about +z from +x, ``elevation_deg`` above the x-y plane; +z stays up."""
        elevation, azimuth = np.deg2rad(elevation_deg), np.deg2rad(azimuth_deg)
        toward = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
        right = np.cross([0.0, 0.0, 1.0], toward)
        right /= np.linalg.norm(right)
        return cls(right, np.cross(toward, right), toward)

    def project(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """(..., 3) points -> (..., 2) screen coordinates [m]."""
        return np.stack([points @ self.right, points @ self.up], axis=-1)

    def depth(self, point: NDArray[np.float64]) -> float:
        """Distance toward the viewer [m]: larger is nearer."""
        return float(point @ self.toward)


def _colour(finger: str, pose: CalibrationPose, palette: Mapping[str, str] | None = None) -> str:
    """A finger's colour: from ``palette`` when it names the finger, else green when active, light grey when not."""
    if palette is not None and finger in palette:
        return palette[finger]
    return ACTIVE_COLOUR if finger in pose.active_fingers else INACTIVE_COLOUR


def _robot_drawing(hand: RobotHand, pose: CalibrationPose, palette: Mapping[str, str] | None = None) -> _Drawing:
    """Each finger: joint origins base to tip, then its tip keypoint (a sphere centre); the palm's front face."""
    model = hand.pinocchio_model
    data = model.createData()
    pin.framesForwardKinematics(model, data, hand.to_pinocchio(pose.robot_q_rad))
    tip_specs = {spec.finger: spec for spec in hand.description.keypoints if spec.finger is not None}
    drawing = _Drawing()
    for finger, joints in hand.fingers.items():
        colour = _colour(finger, pose, palette)
        chain = [np.array(data.oMf[model.getFrameId(name)].translation) for name in hand.joint_names[joints]]
        spec = tip_specs.get(finger)
        if spec is not None:
            tip = np.asarray(data.oMf[model.getFrameId(spec.frame)].act(np.asarray(spec.offset_m, dtype=np.float64)))
            chain.append(tip)
            drawing.tips.append((tip, ROBOT_TIP_RADIUS_M, colour))
        drawing.segments += [(a, b, colour, 4.0) for a, b in pairwise(chain)]
    box = PALM_BOXES_M.get(hand.name)
    if box is not None:
        (_, x), (y0, y1), (z0, z1) = box
        drawing.palm.append(np.array([[x, y0, z0], [x, y1, z0], [x, y1, z1], [x, y0, z1]]))
    return drawing


def _human_drawing(human: HumanHand, pose: CalibrationPose, palette: Mapping[str, str] | None = None) -> _Drawing:
    """The keypoint skeleton: palm rays and knuckle line dark, digits in their finger's colour."""
    keypoints = human.keypoints(pose.human_angles_rad)
    drawing = _Drawing()
    for finger, chain in HUMAN_CHAINS.items():
        colour = _colour(finger, pose, palette)
        for i, (a, b) in enumerate(pairwise(chain)):
            if i == 0:
                drawing.segments.append((keypoints[a], keypoints[b], PALM_COLOUR, 1.5))
            else:
                drawing.segments.append((keypoints[a], keypoints[b], colour, 3.2))
        drawing.tips.append((keypoints[chain[-1]], HUMAN_TIP_RADIUS_M, colour))
    for a, b in pairwise(HUMAN_PALM_OUTLINE):
        drawing.segments.append((keypoints[a], keypoints[b], PALM_COLOUR, 1.5))
    drawing.palm.append(keypoints[[0, *HUMAN_PALM_OUTLINE]])
    return drawing


def _frames(
    camera: _Camera, hands: Sequence[Sequence[_Drawing]], cell_width_in: float, axes_height_in: float
) -> list[tuple[float, tuple[NDArray[np.float64], NDArray[np.float64]]]]:
    """Per hand the width of its axes [in] and its screen limits (low, high) [m].

    One scale for every drawing, as large as the cell allows; each hand is framed on its extent over all
    poses (so its palm sits at the same place in every cell) and gets a share of the cell's width in
    proportion to that extent.
    """
    extents = []
    for drawings in hands:
        screen = np.concatenate([camera.project(d.points()) for d in drawings])
        margin = max(d.max_tip_radius() for d in drawings) + 0.004
        extents.append((screen.min(axis=0) - margin, screen.max(axis=0) + margin))
    sizes = np.array([high - low for low, high in extents])
    metres_per_inch = max(float(sizes[:, 0].sum()) / cell_width_in, float(sizes[:, 1].max()) / axes_height_in)
    spare_in = cell_width_in - float(sizes[:, 0].sum()) / metres_per_inch
    out = []
    for (low, high), size in zip(extents, sizes, strict=True):
        width_in = float(size[0]) / metres_per_inch + spare_in / len(extents)
        half = 0.5 * metres_per_inch * np.array([width_in, axes_height_in])
        out.append((width_in, (0.5 * (low + high) - half, 0.5 * (low + high) + half)))
    return out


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


def _draw_hand(ax: Any, drawing: _Drawing, camera: _Camera, frame: tuple[NDArray[np.float64], NDArray[np.float64]]) -> None:
    from matplotlib.patches import Circle, Polygon

    for polygon in drawing.palm:
        ax.add_patch(
            Polygon(camera.project(polygon), closed=True, facecolor=PALM_COLOUR, alpha=0.12, edgecolor="none", zorder=0.5)
        )
        ax.add_patch(Polygon(camera.project(polygon), closed=True, fill=False, edgecolor=PALM_COLOUR, linewidth=1.5, zorder=0.6))
    # Far to near: a segment at its midpoint's depth, a fingertip at its sphere's front.
    for a, b, colour, width in drawing.segments:
        line = camera.project(np.stack([a, b]))
        ax.plot(
            line[:, 0],
            line[:, 1],
            color=colour,
            linewidth=width,
            solid_capstyle="round",
            zorder=_zorder(camera.depth(0.5 * (a + b)), colour),
        )
    for centre, radius, colour in drawing.tips:
        edge = _ACTIVE_EDGE if colour == ACTIVE_COLOUR else _INACTIVE_EDGE
        zorder = _zorder(camera.depth(centre) + radius, colour)
        ax.add_patch(
            Circle(tuple(camera.project(centre)), radius, facecolor=colour, edgecolor=edge, linewidth=0.8, zorder=zorder)
        )
    low, high = frame
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_axis_off()


def _zorder(depth_m: float, colour: str) -> float:
    """Nearer draws later; where depths tie, an active finger covers a grey one."""
    return 10.0 + 100.0 * depth_m + (0.001 if colour == ACTIVE_COLOUR else 0.0)


def _rule(figure: Any, xs: list[float], ys: list[float]) -> Any:
    from matplotlib.lines import Line2D

    return Line2D(xs, ys, transform=figure.transFigure, color="#dddddd", linewidth=1.0)
