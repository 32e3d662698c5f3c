"""The qualitative comparison figure: what each retargeter makes of a few telling human poses.

Rows: a thumb-index pinch near the palm, the same pinch far from the palm, the thumb down at the base
of the palm, a fist; columns: the operator's hand, then the robot configuration from each of the eight
retargeters (as the paper's qualitative figure). Each pose is retargeted from a cold start, so no
method profits from having tracked its way there. Drawings reuse the contact sheet's: the robot as
shaded 3D renders of the simulated hand from two views (onto the palm, above; from the thumb side,
below) where MuJoCo can render offscreen (``style="auto"`` or ``"render"``), else (or with
``style="sticks"``) as stick figures; the operator's hand as the keypoint skeleton.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.poses import CalibrationPose
from respilot.calibration.sheet import _show_picture, resolve_style, robot_pictures
from respilot.calibration.sticks import (
    VIEW_AZIMUTH_DEG,
    VIEW_ELEVATION_DEG,
    _Camera,
    _draw_hand,
    _frames,
    _human_drawing,
    _robot_drawing,
)
from respilot.errors import ConfigError
from respilot.evaluation.operators import OperatorProfile, paper_operators
from respilot.evaluation.sweep import _opposition, _relaxed, workspace_sweep
from respilot.evaluation.workspace_eval import LABELS, METHODS, build_method, calibrate_profile
from respilot.frames import HandFrame
from respilot.glove import GLOVE_CHANNELS, HUMAN_RANGE_RAD
from respilot.hands.robot import RobotHand
from respilot.io.atomic import write_atomic
from respilot.retarget.base import Retargeter

FINGERS = ("thumb", "index", "middle", "ring")
PALETTE = {"thumb": "#e07b00", "index": "#12a336", "middle": "#1f6fd1", "ring": "#8e44ad", "pinky": "#c6c6c6"}
"""One colour per finger, the same on the operator's hand and on every robot (the robot has no pinky)."""


def qualitative_poses(profile: OperatorProfile) -> list[tuple[str, NDArray[np.float64]]]:
    """(label, glove angles) of the figure's human poses on this operator's hand."""
    near = _opposition(profile, "index", 0.6, 0.75)
    far = _opposition(profile, "index", 0.95, 0.15)
    base = np.zeros(len(GLOVE_CHANNELS))
    base[0:4] = [
        HUMAN_RANGE_RAD[0, 0],
        HUMAN_RANGE_RAD[1, 1],
        HUMAN_RANGE_RAD[2, 1],
        HUMAN_RANGE_RAD[3, 1],
    ]  # thumb to the palm base
    fist = _relaxed()
    for finger in ("index", "middle", "ring", "pinky"):
        s = GLOVE_CHANNELS.index(f"{finger}_mcp_flex")
        fist[s : s + 3] = [HUMAN_RANGE_RAD[s, 1], HUMAN_RANGE_RAD[s + 1, 1], 0.65 * HUMAN_RANGE_RAD[s + 1, 1]]
    fist[0:4] = [-0.1, HUMAN_RANGE_RAD[1, 1], 0.7 * HUMAN_RANGE_RAD[2, 1], 0.6 * HUMAN_RANGE_RAD[3, 1]]
    return [("pinch near the palm", near), ("pinch far from the palm", far), ("thumb at the palm base", base), ("fist", fist)]


def render_qualitative(
    path: str | Path,
    *,
    profile: OperatorProfile | None = None,
    hand: RobotHand | None = None,
    methods: tuple[str, ...] = METHODS,
    nn_epochs: int | None = None,
    retargeters: dict[str, Retargeter] | None = None,
    style: str = "auto",
) -> Path:
    """Draw the grid into a PNG at ``path`` and return the path (``retargeters``: already built ones for
    this operator, e.g. from the workspace evaluation, so nothing is calibrated or trained twice;
    ``style``: the robot as ``render``, ``sticks`` or ``auto``, renders where possible)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise ConfigError("the qualitative figure needs matplotlib: pip install 'respilot[viz]'") from None
    style = resolve_style(style)
    hand = hand if hand is not None else RobotHand.load("allegro_right")
    profile = profile if profile is not None else paper_operators()[2]
    if retargeters is None:
        calibration = calibrate_profile(profile, hand)
        sweep = workspace_sweep(profile)[1]
        retargeters = {m: build_method(m, hand, calibration, sweep, nn_epochs=nn_epochs) for m in methods}
    methods = tuple(retargeters)
    poses = qualitative_poses(profile)
    cells: list[list[CalibrationPose]] = []
    for label, angles in poses:
        frame = HandFrame(0.0, angles, profile.operator.hand.keypoints(angles))
        row = [CalibrationPose(label, "", FINGERS, "", hand.clip(np.zeros(hand.n_joints)), angles)]
        for method, retargeter in retargeters.items():
            retargeter.reset()
            row.append(CalibrationPose(LABELS[method], "", FINGERS, "", retargeter.retarget(frame).q, angles))
        cells.append(row)

    camera = _Camera.looking(VIEW_ELEVATION_DEG, VIEW_AZIMUTH_DEG)
    human_drawings = [_human_drawing(profile.operator.hand, row[0], PALETTE) for row in cells]
    robot_poses = [pose for row in cells for pose in row[1:]]
    cell_in, dpi = 1.9, 110
    robot_drawings: list[Any]  # _Drawing (sticks) or (H, W, 3) pictures (render)
    if style == "render":
        robot_drawings = robot_pictures(hand, robot_poses, round(cell_in * dpi), round(cell_in * 0.85 * dpi), palette=PALETTE)
        frames = [(cell_in, (np.zeros(2), np.zeros(2)))]
    else:
        robot_drawings = [_robot_drawing(hand, pose, PALETTE) for pose in robot_poses]
        frames = _frames(camera, (robot_drawings,), cell_in, cell_in * 0.85)
    human_frames = _frames(camera, (human_drawings,), cell_in, cell_in * 0.85)
    columns = 1 + len(methods)
    figure = Figure(figsize=(cell_in * columns, cell_in * len(cells) + 0.6), dpi=dpi, facecolor="white")
    FigureCanvasAgg(figure)
    height = cell_in * len(cells) + 0.6
    for r, row in enumerate(cells):
        bottom = 1.0 - (0.6 + cell_in * (r + 1)) / height
        for c, pose in enumerate(row):
            ax = figure.add_axes((c / columns, bottom, 1.0 / columns, 0.85 * cell_in / height))
            if c == 0:
                _draw_hand(ax, human_drawings[r], camera, human_frames[0][1])
                ax.set_title(f"operator: {pose.id}", fontsize=8)
            else:
                drawing = robot_drawings[r * len(methods) + c - 1]
                if isinstance(drawing, np.ndarray):
                    _show_picture(ax, drawing)
                else:
                    _draw_hand(ax, drawing, camera, frames[0][1])
                ax.set_title(pose.id, fontsize=9)
    figure.text(
        0.5,
        1.0 - 0.3 / height,
        f"Qualitative comparison ({profile.name}; each pose retargeted from a cold start)",
        ha="center",
        fontsize=13,
    )
    figure.text(
        0.5,
        1.0 - 0.5 / height,
        "thumb orange, index green, middle blue, ring purple"
        + ("; robots seen onto the palm (top) and from the thumb side" if style == "render" else ""),
        ha="center",
        fontsize=8.5,
        color="#444444",
    )
    target = Path(path)
    write_atomic(target, lambda file: figure.savefig(file, format="png", facecolor="white"))
    return target
