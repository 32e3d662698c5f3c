"""The 3D scene of the live view: the operator's keypoints and the robot hand, side by side.

Where it sits in the data path: at the end of the view's own thread (:mod:`respilot.view.live`), which hands
it the newest values; it never runs on the control loop's thread. Both hands are drawn in the canonical palm
frame (:mod:`respilot.frames`: +z toward the fingers, +y toward the thumb, +x the palm normal), with the
world's z up, the operator on the left and the robot on the right, both wrists at the same height.

The robot's shapes (:mod:`respilot.view.hand_geometry`) are drawn as a few batched meshes (a unit box, sphere
and cylinder, scaled per instance), so posing the whole hand is two messages per batch, not two per link.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.frames import KEYPOINT_NAMES, N_KEYPOINTS, keypoint_index
from respilot.view.hand_geometry import HandGeometry, Shape

__all__ = ["BONES", "HandScene"]

_CHAINS = (
    ("wrist", "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip"),
    ("wrist", "index_mcp", "index_pip", "index_dip", "index_tip"),
    ("middle_mcp", "middle_pip", "middle_dip", "middle_tip"),
    ("ring_mcp", "ring_pip", "ring_dip", "ring_tip"),
    ("wrist", "pinky_mcp", "pinky_pip", "pinky_dip", "pinky_tip"),
    ("index_mcp", "middle_mcp", "ring_mcp", "pinky_mcp"),
)
BONES: tuple[tuple[int, int], ...] = tuple(
    (keypoint_index(a), keypoint_index(b)) for chain in _CHAINS for a, b in itertools.pairwise(chain)
)
"""The human hand's bones as (parent, child) MediaPipe keypoint indices: the five fingers and the knuckle line."""

# colours [0-255]
_FINGER_RGB = {
    "thumb": (214, 69, 65),
    "index": (230, 145, 30),
    "middle": (60, 160, 90),
    "ring": (50, 110, 200),
    "pinky": (140, 80, 180),
    None: (90, 90, 100),
}
_LINK_RGB = (52, 55, 64)
_TARGET_LINK_RGB = (70, 110, 190)  # a calibration target pose
_TIP_RGB = (165, 168, 178)
_CONSTRAINED_RGB = (255, 120, 0)
_HELD_OPEN_RGB = (0, 170, 190)  # pinch intent: a finger held open by a press (teal)
_JOINT_RGB = (40, 40, 48)

_SPACING_M = 0.14
"""Half the distance between the two hands' palm frames along the world's y [m]."""


def _finger_of_keypoint(name: str) -> str | None:
    prefix = name.split("_")[0]
    return prefix if prefix in _FINGER_RGB else None


def _unit_mesh(kind: str, shape: Shape) -> Any:
    import trimesh  # viser's own dependency

    if kind == "box":
        return trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    if kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    if kind == "cylinder":
        return trimesh.creation.cylinder(radius=1.0, height=1.0, sections=24)
    radius, length = shape.size_m  # a capsule does not scale: one mesh of its own size
    return trimesh.creation.capsule(height=length, radius=radius, count=(12, 12))


def _unit_scale(shape: Shape) -> tuple[float, float, float]:
    if shape.kind == "box":
        return (shape.size_m[0], shape.size_m[1], shape.size_m[2])
    if shape.kind == "sphere":
        return (shape.size_m[0],) * 3
    if shape.kind == "cylinder":
        return (shape.size_m[0], shape.size_m[0], shape.size_m[1])
    return (1.0, 1.0, 1.0)


class HandScene:
    """The scene nodes of both hands on a viser server, and how to update them.

    Args:
        server: the ``viser.ViserServer``.
        geometry: the robot's shapes.
        rest_q_rad: the robot pose drawn before the first command.
    """

    def __init__(self, server: Any, geometry: HandGeometry, rest_q_rad: NDArray[np.float64]) -> None:
        self.server = server
        self.geometry = geometry
        hand = geometry.hand
        # a left robot hand is drawn as it is (its URDF), and the operator's canonical (right-looking) keypoints
        # are mirrored back into a left hand beside it (y -> -y, as respilot.frames mirrors a left hand)
        self._mirrored = getattr(hand, "side", "right") == "left"
        self._human_mirror = np.array([1.0, -1.0, 1.0]) if self._mirrored else np.ones(3)
        scene = server.scene
        scene.set_up_direction("+z")
        # looking at both palms (the palm normal +x toward the camera), the operator left, the robot right
        server.initial_camera.position = (0.34, 0.07, 0.17)
        server.initial_camera.look_at = (0.0, 0.07, 0.09)
        server.initial_camera.up = (0.0, 0.0, 1.0)
        scene.add_grid("/grid", width=0.5, height=0.4, cell_size=0.05, section_size=0.1, plane="xy", position=(0.0, 0.0, -0.005))
        # the operator: wrist at its frame's origin
        self.human = scene.add_frame("/human", show_axes=False, position=(0.0, -_SPACING_M, 0.0))
        # the canonical palm frame's axes (x red, y green, z blue); not for a mirrored (left) operator
        scene.add_frame("/human/palm_frame", axes_length=0.03, axes_radius=0.0015, visible=not self._mirrored)
        scene.add_label("/human/label", "operator", position=(0.0, 0.0, -0.03))
        bone_colours = np.array([[_FINGER_RGB[_finger_of_keypoint(KEYPOINT_NAMES[b])]] * 2 for _, b in BONES], dtype=np.uint8)
        self._bones = scene.add_line_segments(
            "/human/bones", np.zeros((len(BONES), 2, 3)), bone_colours, thickness=0.005, visible=False
        )
        self._joints = scene.add_point_cloud(
            "/human/keypoints",
            np.zeros((N_KEYPOINTS, 3)),
            self.keypoint_colours(frozenset()),
            point_size=0.006,
            point_shape="circle",
            precision="float32",
            visible=False,
        )
        # the robot: its wrist keypoint (when it has one) level with the operator's
        names = hand.keypoint_names
        wrist_m = hand.keypoint_positions(rest_q_rad)[names.index("wrist")] if "wrist" in names else np.zeros(3)
        self.robot = scene.add_frame("/robot", show_axes=False, position=(0.0, _SPACING_M, 0.0))
        self._palm_in_world_m = np.array([0.0, _SPACING_M, 0.0]) - np.asarray(wrist_m)
        self._robot_palm = scene.add_frame("/robot/palm", show_axes=False, position=tuple(-np.asarray(wrist_m)))
        scene.add_frame("/robot/palm/palm_frame", axes_length=0.03, axes_radius=0.0015)
        scene.add_label("/robot/label", f"robot ({hand.name}, {geometry.source})", position=(0.0, 0.0, -0.03))
        self._batches: list[tuple[Any, NDArray[np.intp]]] = []
        groups: dict[str, list[int]] = {}
        for i, shape in enumerate(geometry.shapes):
            key = shape.kind if shape.kind != "capsule" else f"capsule{i}"
            groups.setdefault(key, []).append(i)
        positions, wxyzs = geometry.poses(rest_q_rad)
        colours = self.robot_colours(frozenset(), target=False)
        for key, members in groups.items():
            index = np.array(members, dtype=np.intp)
            mesh = _unit_mesh(geometry.shapes[members[0]].kind, geometry.shapes[members[0]])
            handle = scene.add_batched_meshes_simple(
                f"/robot/palm/{key}",
                np.asarray(mesh.vertices, dtype=np.float32),
                np.asarray(mesh.faces, dtype=np.uint32),
                batched_wxyzs=wxyzs[index],
                batched_positions=positions[index],
                batched_scales=np.array([_unit_scale(geometry.shapes[i]) for i in members]),
                batched_colors=colours[index],
                lod="off",
                flat_shading=key == "box",
            )
            self._batches.append((handle, index))
        self.instruction = scene.add_label(
            "/calibration/instruction", "", position=(0.0, 0.0, 0.30), visible=False, font_screen_scale=1.2
        )

    def keypoint_colours(self, constrained: frozenset[str], held_open: frozenset[str] = frozenset()) -> NDArray[np.uint8]:
        """(21, 3) colours of the operator's keypoints: the fingertips of R_c's fingers (and the thumb's) orange,
        those of fingers the pinch intent holds open teal."""
        colours = np.array([_JOINT_RGB] * N_KEYPOINTS, dtype=np.uint8)
        anchored = constrained | ({"thumb"} if constrained else set())
        for finger, rgb in [(f, _HELD_OPEN_RGB) for f in held_open - anchored] + [(f, _CONSTRAINED_RGB) for f in anchored]:
            name = f"{finger}_tip"
            if name in KEYPOINT_NAMES:
                colours[keypoint_index(name)] = rgb
        return colours

    def robot_colours(
        self, constrained: frozenset[str], *, target: bool, held_open: frozenset[str] = frozenset()
    ) -> NDArray[np.uint8]:
        """(S, 3) colours of the robot's shapes: R_c's fingertips (and the thumb's) orange, held-open ones teal."""
        anchored = constrained | ({"thumb"} if constrained else set())
        link = _TARGET_LINK_RGB if target else _LINK_RGB

        def tip(finger: str | None) -> tuple[int, int, int]:
            if finger in anchored:
                return _CONSTRAINED_RGB
            return _HELD_OPEN_RGB if finger in held_open else _TIP_RGB

        return np.array([tip(shape.finger) if shape.is_tip else link for shape in self.geometry.shapes], dtype=np.uint8)

    def robot_world_points_m(self, q_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """(S, 3) where the robot's shapes are drawn in the scene's world frame [m] (their centres, at ``q_rad``)."""
        return self.geometry.poses(q_rad)[0] + self._palm_in_world_m

    def human_world_points_m(self, keypoints_palm_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """(21, 3) where the operator's keypoints are drawn in the scene's world frame [m]."""
        return np.asarray(keypoints_palm_m) * self._human_mirror + np.array([0.0, -_SPACING_M, 0.0])

    def set_human(self, keypoints_palm_m: NDArray[np.float64] | None) -> None:
        """Show the operator's keypoints ((21, 3) [m], canonical palm frame), or hide them (None)."""
        if keypoints_palm_m is None:
            self._bones.visible = False
            self._joints.visible = False
            return
        points = np.asarray(keypoints_palm_m * self._human_mirror, dtype=np.float32)
        self._bones.points = np.stack([points[[a for a, _ in BONES]], points[[b for _, b in BONES]]], axis=1)
        self._joints.points = points
        self._bones.visible = True
        self._joints.visible = True

    def set_human_colours(self, constrained: frozenset[str], held_open: frozenset[str] = frozenset()) -> None:
        self._joints.colors = self.keypoint_colours(constrained, held_open)

    def set_robot(self, q_rad: NDArray[np.float64]) -> None:
        """Pose the robot's shapes for ``q_rad`` ((n,) [rad], the hand's joint order)."""
        positions, wxyzs = self.geometry.poses(q_rad)
        for handle, index in self._batches:
            handle.batched_positions = positions[index]
            handle.batched_wxyzs = wxyzs[index]

    def set_robot_colours(self, constrained: frozenset[str], *, target: bool, held_open: frozenset[str] = frozenset()) -> None:
        colours = self.robot_colours(constrained, target=target, held_open=held_open)
        for handle, index in self._batches:
            handle.batched_colors = colours[index]

    def set_instruction(self, text: str | None) -> None:
        """A label above the hands (calibration), or none."""
        if text:
            self.instruction.text = text
        self.instruction.visible = bool(text)
