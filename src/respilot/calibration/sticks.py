"""Stick figures of hands: a robot through its joint origins, a human through its 21 keypoints, for the figures.

Where it sits: beside the data path. The calibration contact sheet (:mod:`respilot.calibration.sheet`) and the
qualitative comparison draw the human hand this way, and the robot where no renderer exists: projected
orthographically from a fixed camera (+z up the page, one scale for every drawing) and drawn far to near, so
nearer bones cover farther ones.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from respilot.calibration.poses import CalibrationPose
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand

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

_Segment = tuple[NDArray[np.float64], NDArray[np.float64], str, float]  # from, to, colour, line width [pt]
_Tip = tuple[NDArray[np.float64], float, str]  # centre, radius [m], colour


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
