"""The robot hand's shapes and their poses for a configuration: what the live view draws as the robot.

Where it sits in the data path: beside it, read-only. The live view (:mod:`respilot.view.live`) takes each
command's q and asks a :class:`HandGeometry` where every shape is, in the canonical palm frame.

Two sources, one kinematic description (the project's URDF):

- :class:`MujocoHandGeometry`: the simulated hand's MuJoCo model (:mod:`respilot.sim.hand_model`, mounted at
  the palm frame), posed with ``mj_kinematics``: exactly the geoms the simulation collides with.
- :class:`UrdfHandGeometry`: the URDF's collision elements, posed with Pinocchio's forward kinematics
  (for when MuJoCo is not installed).

Each keeps its own model data, so posing runs on the view's thread without touching the
:class:`~respilot.hands.robot.RobotHand` the pipeline uses.
"""

from __future__ import annotations

import importlib.util
import xml.etree.ElementTree as ET
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError, ModelError
from respilot.hands.robot import RobotHand

__all__ = ["HandGeometry", "MujocoHandGeometry", "Shape", "UrdfHandGeometry", "hand_geometry"]

ShapeKind = Literal["box", "sphere", "capsule", "cylinder"]


@dataclass(frozen=True)
class Shape:
    """One primitive of the robot hand, in its own frame.

    Attributes:
        name: the link (body) it belongs to, with an index when a link has several.
        kind: ``box``, ``sphere``, ``capsule`` or ``cylinder`` (capsules and cylinders along their local z).
        size_m: box: full extents (x, y, z); sphere: (radius,); capsule and cylinder: (radius, length), the
            capsule's length without its caps.
        finger: the finger whose joints move it (None for the palm).
        is_tip: whether it belongs to the finger's tip link (the fingertip a constraint acts on).
    """

    name: str
    kind: ShapeKind
    size_m: tuple[float, ...]
    finger: str | None
    is_tip: bool


class HandGeometry(ABC):
    """The shapes of a robot hand and their palm-frame poses for a configuration (see the subclasses)."""

    source: str = ""
    shapes: tuple[Shape, ...] = ()

    def __init__(self, hand: RobotHand) -> None:
        self.hand = hand

    def _check_q(self, q_rad: object) -> NDArray[np.float64]:
        q = np.asarray(q_rad, dtype=np.float64)
        if q.shape != (self.hand.n_joints,):
            raise InvalidInputError(f"q must have shape ({self.hand.n_joints},) for hand {self.hand.name!r}, got {q.shape}")
        if not np.isfinite(q).all():
            raise InvalidInputError(f"q is not finite: {q.round(4).tolist()}")
        return q

    @abstractmethod
    def poses(self, q_rad: object) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Where each shape is at ``q_rad`` ((n,) [rad], the hand's joint order), in the palm frame.

        Returns:
            (S, 3) positions [m] and (S, 4) orientations as unit quaternions (w, x, y, z), in :attr:`shapes` order.
        """


def _finger_of_joint(hand: RobotHand) -> dict[str, str]:
    return {joint: finger for finger, joints in hand.description.fingers.items() for joint in joints}


def _tip_frames(hand: RobotHand) -> dict[str, str]:
    """The tip link of each finger (the frame of its fingertip keypoint)."""
    return {k.frame: k.finger for k in hand.description.keypoints if k.finger is not None}


def _shape_name(link: str, index: int) -> str:
    return link if index == 0 else f"{link}#{index}"


class MujocoHandGeometry(HandGeometry):
    """The simulated hand's geoms, posed by MuJoCo's forward kinematics (needs ``respilot[sim]``)."""

    source = "mujoco"

    def __init__(self, hand: RobotHand) -> None:
        super().__init__(hand)
        from respilot.sim import require_mujoco
        from respilot.sim.hand_model import Mounting, build_hand_spec, compile_spec

        mujoco: Any = require_mujoco()
        self._mujoco = mujoco
        # mounted at the world origin with no rotation: the world frame is the palm frame
        spec = build_hand_spec(hand, Mounting("palm_frame", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
        self._model = compile_spec(spec, f"{hand.name} view")
        self._data = mujoco.MjData(self._model)
        model = self._model
        self._qpos_address = np.array([model.jnt_qposadr[model.joint(name).id] for name in hand.joint_names], dtype=np.intp)
        finger_of_joint, tips = _finger_of_joint(hand), _tip_frames(hand)
        finger_of_body: dict[int, str | None] = {0: None}
        for body in range(1, model.nbody):
            parent = int(model.body_parentid[body])
            finger = finger_of_body.get(parent)
            for j in range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body]):
                finger = finger_of_joint.get(model.joint(j).name, finger)
            finger_of_body[body] = finger
        kinds: dict[int, ShapeKind] = {
            int(mujoco.mjtGeom.mjGEOM_BOX): "box",
            int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
            int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
            int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
        }
        shapes, geoms, count = [], [], dict[int, int]()
        for g in range(model.ngeom):
            kind = kinds.get(int(model.geom_type[g]))
            if kind is None:
                continue  # planes, meshes, ellipsoids: none in a URDF's collision primitives
            body = int(model.geom_bodyid[g])
            size = model.geom_size[g]
            size_m: tuple[float, ...]
            if kind == "box":
                size_m = (2 * size[0], 2 * size[1], 2 * size[2])  # MuJoCo: half extents
            elif kind == "sphere":
                size_m = (size[0],)
            else:
                size_m = (size[0], 2 * size[1])  # MuJoCo: radius, half length
            index = count.get(body, 0)
            count[body] = index + 1
            name = model.body(body).name
            shapes.append(
                Shape(_shape_name(name, index), kind, tuple(float(s) for s in size_m), finger_of_body[body], name in tips)
            )
            geoms.append(g)
        if not shapes:
            raise ModelError(f"the MuJoCo model of hand {hand.name!r} has no box, sphere, capsule or cylinder geoms")
        self.shapes = tuple(shapes)
        self._geoms = np.array(geoms, dtype=np.intp)

    def poses(self, q_rad: object) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        q = self._check_q(q_rad)
        self._data.qpos[self._qpos_address] = q
        self._mujoco.mj_kinematics(self._model, self._data)
        positions = self._data.geom_xpos[self._geoms].copy()
        quaternions = np.empty((len(self._geoms), 4))
        for i, g in enumerate(self._geoms):
            self._mujoco.mju_mat2Quat(quaternions[i], self._data.geom_xmat[g])
        return positions, quaternions


def _floats(text: str | None, default: tuple[float, ...]) -> tuple[float, ...]:
    return default if text is None else tuple(float(v) for v in text.split())


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_wxyz(rotation: NDArray[np.float64]) -> NDArray[np.float64]:
    """A rotation matrix as a unit quaternion (w, x, y, z), w >= 0."""
    m = rotation
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = np.empty(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


class UrdfHandGeometry(HandGeometry):
    """The URDF's collision primitives, posed by Pinocchio's forward kinematics (no MuJoCo needed)."""

    source = "urdf"

    def __init__(self, hand: RobotHand) -> None:
        import pinocchio as pin

        super().__init__(hand)
        self._pin = pin
        urdf = hand.description.urdf_path
        try:
            root = ET.parse(urdf).getroot()
        except ET.ParseError as error:
            raise ModelError(f"URDF {urdf} is not valid XML: {error}") from None
        self._model = pin.buildModelFromUrdf(str(urdf))
        self._data = self._model.createData()
        model = self._model
        self._q_index = np.array([model.idx_qs[model.getJointId(name)] for name in hand.joint_names], dtype=np.intp)
        palm = hand.description.palm_frame
        self._palm_id = model.getFrameId(palm, pin.BODY)
        finger_of_joint, tips = _finger_of_joint(hand), _tip_frames(hand)
        shapes, frames, offsets = [], [], []
        for link in root.iter("link"):
            name = link.get("name", "")
            if not model.existFrame(name, pin.BODY):
                continue
            frame_id = model.getFrameId(name, pin.BODY)
            finger = None
            joint_id = model.frames[frame_id].parentJoint
            while joint_id > 0 and finger is None:
                finger = finger_of_joint.get(model.names[joint_id])
                joint_id = model.parents[joint_id]
            for index, collision in enumerate(link.findall("collision")):
                origin = collision.find("origin")
                xyz = _floats(None if origin is None else origin.get("xyz"), (0.0, 0.0, 0.0))
                rpy = _floats(None if origin is None else origin.get("rpy"), (0.0, 0.0, 0.0))
                geometry = collision.find("geometry")
                shape = self._shape(geometry, urdf, name)
                if shape is None:
                    continue
                kind, size_m = shape
                shapes.append(Shape(_shape_name(name, index), kind, size_m, finger, name in tips))
                frames.append(frame_id)
                offsets.append(pin.SE3(_rpy_matrix(*rpy), np.array(xyz)))
        if not shapes:
            raise ModelError(f"URDF {urdf} has no box, sphere or cylinder collision elements to draw")
        self.shapes = tuple(shapes)
        self._frames = frames
        self._offsets = offsets

    @staticmethod
    def _shape(geometry: ET.Element | None, urdf: object, link: str) -> tuple[ShapeKind, tuple[float, ...]] | None:
        if geometry is None or len(geometry) == 0:
            raise ModelError(f"URDF {urdf}: a collision element of link {link!r} has no geometry")
        element = geometry[0]
        if element.tag == "box":
            return "box", _floats(element.get("size"), (0.0, 0.0, 0.0))
        if element.tag == "sphere":
            return "sphere", (float(element.get("radius", "0")),)
        if element.tag == "cylinder":
            return "cylinder", (float(element.get("radius", "0")), float(element.get("length", "0")))
        return None  # meshes: the view draws primitives only

    def poses(self, q_rad: object) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        q = self._check_q(q_rad)
        pin = self._pin
        q_pin = pin.neutral(self._model)
        q_pin[self._q_index] = q
        pin.framesForwardKinematics(self._model, self._data, q_pin)
        palm_inverse = self._data.oMf[self._palm_id].inverse()
        positions = np.empty((len(self.shapes), 3))
        quaternions = np.empty((len(self.shapes), 4))
        for i, (frame_id, offset) in enumerate(zip(self._frames, self._offsets, strict=True)):
            placement = palm_inverse * self._data.oMf[frame_id] * offset
            positions[i] = placement.translation
            quaternions[i] = matrix_to_wxyz(placement.rotation)
        return positions, quaternions


def hand_geometry(hand: RobotHand, source: str = "auto") -> HandGeometry:
    """The robot's shapes for the view: ``mujoco`` (the simulated hand), ``urdf`` (Pinocchio on the URDF's
    collision elements) or ``auto`` (MuJoCo when installed, else the URDF)."""
    if source == "mujoco":
        return MujocoHandGeometry(hand)
    if source == "urdf":
        return UrdfHandGeometry(hand)
    if source != "auto":
        raise InvalidInputError(f"hand geometry source must be 'auto', 'mujoco' or 'urdf', got {source!r}")
    return MujocoHandGeometry(hand) if importlib.util.find_spec("mujoco") is not None else UrdfHandGeometry(hand)
