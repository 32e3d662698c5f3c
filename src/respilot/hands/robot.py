"""`RobotHand`: a robot hand's kinematics on Pinocchio, in the hand's declared joint order.

The robot side of the data path: every retargeter asks this object for keypoint positions in the
palm frame and their Jacobians; constraints, evaluation and the simulator use the same names, limits
and finger slices. A configuration ``q`` is always a vector in :attr:`RobotHand.joint_names` order;
the permutation to Pinocchio's tree order happens here and nowhere else.

Positions, Jacobians and axes are given in the canonical palm frame, which looks like a right hand's
(:mod:`respilot.frames`). A ``side: left`` hand's URDF palm frame is the mirror image (thumb toward -y):
its keypoints are mirrored here (:data:`respilot.hands.mirror.LEFT_FROM_RIGHT`), as a left operator's are in
:func:`respilot.frames.canonicalize_keypoints`, so nothing downstream knows the side.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from respilot.errors import InvalidInputError, ModelError, UnknownNameError
from respilot.hands.description import HandDescription
from respilot.hands.mirror import LEFT_FROM_RIGHT

_PACKAGE = "respilot.hands"
_IDENTITY = np.eye(3)
_IDENTITY.flags.writeable = False


DEFAULT_HAND = "allegro_right"


def builtin_hands() -> tuple[str, ...]:
    """Names of the robot hands shipped with respilot: the default ``"allegro_right"`` first, then the others sorted."""
    folder = resources.files(_PACKAGE).joinpath("data")
    names = sorted(p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml"))
    return tuple(sorted(names, key=lambda name: name != DEFAULT_HAND))


@dataclass(frozen=True)
class KeypointKinematics:
    """Keypoints of one configuration, in the palm frame.

    Attributes:
        positions_m: (K, 3) keypoint positions [m], in :attr:`RobotHand.keypoint_names` order.
        jacobians: (K, 3, n) d position / d q [m/rad], columns in declared joint order.
    """

    positions_m: NDArray[np.float64]
    jacobians: NDArray[np.float64]


class RobotHand:
    """A robot hand: joint names and order, limits, fingers, keypoints and their kinematics.

    Build one with :meth:`load` (a built-in hand by name) or :meth:`from_files` (any URDF plus a hand
    description YAML, see :mod:`respilot.hands.description`).
    """

    def __init__(self, description: HandDescription) -> None:
        self.description = description
        urdf = description.urdf_path
        if not urdf.is_file():
            raise ModelError(f"URDF {urdf} for hand {description.name!r} does not exist")
        try:
            model = pin.buildModelFromUrdf(str(urdf))
        except (RuntimeError, ValueError) as error:
            raise ModelError(f"Pinocchio could not read URDF {urdf}: {error}") from None
        self._model = model
        self._data = model.createData()

        pin_joints = [model.names[i] for i in range(1, model.njoints)]
        self._q_index = np.empty(len(description.joint_names), dtype=np.intp)
        self._v_index = np.empty(len(description.joint_names), dtype=np.intp)
        lower = np.empty(len(description.joint_names))
        upper = np.empty(len(description.joint_names))
        for i, name in enumerate(description.joint_names):
            if not model.existJointName(name):
                raise ModelError(
                    f"hand {description.name!r} declares joint {name!r}, which URDF {urdf} lacks; it has: {', '.join(pin_joints)}"
                )
            joint_id = model.getJointId(name)
            if model.nqs[joint_id] != 1 or model.nvs[joint_id] != 1:
                raise ModelError(f"joint {name!r} of {urdf} is not a 1-DoF revolute/prismatic joint")
            self._q_index[i] = model.idx_qs[joint_id]
            self._v_index[i] = model.idx_vs[joint_id]
            lower[i] = model.lowerPositionLimit[self._q_index[i]]
            upper[i] = model.upperPositionLimit[self._q_index[i]]
            if name in description.limits_rad:
                low, high = description.limits_rad[name]
                if low < lower[i] - 1e-9 or high > upper[i] + 1e-9:
                    raise ModelError(
                        f"limits of {name} in the hand description [{low}, {high}] exceed the URDF's [{lower[i]}, {upper[i]}]"
                    )
                lower[i], upper[i] = low, high
        if model.nq != len(description.joint_names):
            undeclared = sorted(set(pin_joints) - set(description.joint_names))
            raise ModelError(f"URDF {urdf} has joints the hand description does not declare: {undeclared}")
        if not (np.isfinite(lower).all() and np.isfinite(upper).all() and (lower < upper).all()):
            raise ModelError(f"URDF {urdf} lacks finite joint limits for some declared joints")
        self.lower_rad = lower
        self.upper_rad = upper
        self.lower_rad.flags.writeable = False
        self.upper_rad.flags.writeable = False

        if not model.existFrame(description.palm_frame):
            raise ModelError(_missing_frame(model, description.palm_frame, "palm frame", urdf))
        palm = model.frames[model.getFrameId(description.palm_frame)]
        if palm.parentJoint != 0:
            raise ModelError(f"palm frame {description.palm_frame!r} must be fixed to the hand's root, not moved by a joint")

        self._frame_ids = []
        for spec in description.keypoints:
            if not model.existFrame(spec.frame):
                raise ModelError(_missing_frame(model, spec.frame, f"frame of keypoint {spec.name!r}", urdf))
            parent_id = model.getFrameId(spec.frame)
            parent = model.frames[parent_id]
            placement = parent.placement * pin.SE3(np.eye(3), np.array(spec.offset_m))
            frame = pin.Frame(f"respilot/{spec.name}", parent.parentJoint, parent_id, placement, pin.FrameType.OP_FRAME)
            self._frame_ids.append(model.addFrame(frame))
        self._data = model.createData()
        pin.framesForwardKinematics(model, self._data, pin.neutral(model))
        palm_world = self._data.oMf[model.getFrameId(description.palm_frame)]
        self._palm_rotation_t = np.ascontiguousarray(palm_world.rotation.T)
        self._palm_translation = palm_world.translation.copy()
        self._palm_is_world = bool(np.allclose(palm_world.homogeneous, np.eye(4), atol=1e-12))
        self.side: str = description.side
        self._mirrored = description.side == "left"
        self._fixed = [k for k, fid in enumerate(self._frame_ids) if model.frames[fid].parentJoint == 0]
        self._fixed_positions = np.array([self._data.oMf[self._frame_ids[k]].translation for k in self._fixed]).reshape(-1, 3)
        self._moving = [k for k, fid in enumerate(self._frame_ids) if model.frames[fid].parentJoint != 0]
        self._moving_ids = [self._frame_ids[k] for k in self._moving]
        self._moving_sel = _as_slice(self._moving)
        self._fixed_sel = _as_slice(self._fixed)
        # support[k, 0, j] = 1 when joint j (declared order) moves keypoint k.
        supported_by: list[set[int]] = [set() for _ in self._frame_ids]
        for k, fid in enumerate(self._frame_ids):
            walker = model.frames[fid].parentJoint
            while walker != 0:
                supported_by[k].add(walker)
                walker = model.parents[walker]
        joint_ids = [model.getJointId(name) for name in description.joint_names]
        self._keypoint_support = np.array([[[float(j in chain) for j in joint_ids]] for chain in supported_by])
        # positions @ map -> rows of skew(p)^T, so that skew(p)^T @ w = w x p.
        self._skew_t_map = np.zeros((3, 9))
        for row, col, axis, sign in ((0, 1, 2, 1), (0, 2, 1, -1), (1, 0, 2, -1), (1, 2, 0, 1), (2, 0, 1, 1), (2, 1, 0, -1)):
            self._skew_t_map[axis, 3 * row + col] = sign

        self.joint_names: tuple[str, ...] = description.joint_names
        self.keypoint_names: tuple[str, ...] = tuple(spec.name for spec in description.keypoints)
        self._joint_lookup = {name: i for i, name in enumerate(self.joint_names)}
        self._keypoint_lookup = {name: i for i, name in enumerate(self.keypoint_names)}
        self.fingers: dict[str, slice] = {}
        for finger, joints in description.fingers.items():
            start = self._joint_lookup[joints[0]]
            self.fingers[finger] = slice(start, start + len(joints))
        self.fingertips: dict[str, int] = {
            spec.finger: k for k, spec in enumerate(description.keypoints) if spec.finger is not None
        }
        self._ancestor = self._ancestor_mask()
        self._q_pin = pin.neutral(model)

    def __reduce__(self) -> tuple[type[RobotHand], tuple[HandDescription]]:
        """Pickled as its description (the Pinocchio model is rebuilt): a hand can be sent to a worker process."""
        return (RobotHand, (self.description,))

    # ----------------------------------------------------------------------------------------- build
    @classmethod
    def load(cls, name: str = DEFAULT_HAND) -> RobotHand:
        """A built-in hand by name (see :func:`builtin_hands`)."""
        known = builtin_hands()
        if name not in known:
            raise UnknownNameError("robot hand", name, known)
        with resources.as_file(resources.files(_PACKAGE).joinpath("data") / f"{name}.yaml") as path:
            return cls(HandDescription.from_yaml(path))

    @classmethod
    def from_files(cls, urdf_path: str | Path, description_path: str | Path) -> RobotHand:
        """Any hand: a URDF plus a hand description YAML (whose own ``urdf`` entry is then ignored)."""
        return cls(HandDescription.from_yaml(description_path, urdf_path=urdf_path))

    # ----------------------------------------------------------------------------------------- names
    @property
    def name(self) -> str:
        return self.description.name

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def pinocchio_model(self) -> Any:
        """The underlying ``pinocchio.Model`` (its joint order is not the declared order)."""
        return self._model

    @property
    def canonical_from_palm(self) -> NDArray[np.float64]:
        """(3, 3) map from the URDF's palm frame to the canonical one: identity, or the mirror for a left hand.

        Points and Jacobian columns (vectors) map by this matrix; joint axes (pseudovectors) by its
        determinant times it. It is its own inverse.
        """
        return LEFT_FROM_RIGHT if self._mirrored else _IDENTITY

    def joint_index(self, name: str) -> int:
        """Position of a joint in the declared order."""
        try:
            return self._joint_lookup[name]
        except KeyError:
            raise UnknownNameError("joint", name, self.joint_names) from None

    def keypoint_index(self, name: str) -> int:
        """Position of a keypoint in :attr:`keypoint_names`."""
        try:
            return self._keypoint_lookup[name]
        except KeyError:
            raise UnknownNameError("keypoint", name, self.keypoint_names) from None

    def finger_slice(self, finger: str) -> slice:
        """Joint slice of a finger: ``q[hand.finger_slice('index')]``."""
        try:
            return self.fingers[finger]
        except KeyError:
            raise UnknownNameError("finger", finger, tuple(self.fingers)) from None

    def human_keypoint(self, keypoint: str) -> str:
        """The human keypoint (MediaPipe name) a robot keypoint corresponds to."""
        spec = self.description.keypoints[self.keypoint_index(keypoint)]
        if spec.human is None:
            raise UnknownNameError(
                f"human counterpart of robot keypoint {keypoint!r} (none declared); robot keypoints with one",
                keypoint,
                [s.name for s in self.description.keypoints if s.human],
            )
        return spec.human

    # --------------------------------------------------------------------------------------- limits
    def clip(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``q`` clipped into the joint limits (a new array)."""
        return np.clip(q, self.lower_rad, self.upper_rad)

    def check_configuration(self, q: object, *, what: str = "configuration") -> NDArray[np.float64]:
        """Return ``q`` as an (n,) array, or raise naming the joint that is non-finite or out of limits."""
        array = np.asarray(q, dtype=np.float64)
        if array.shape != (self.n_joints,):
            raise InvalidInputError(f"{what} must have shape ({self.n_joints},), got {array.shape}")
        for i in np.flatnonzero(~np.isfinite(array) | (array < self.lower_rad - 1e-12) | (array > self.upper_rad + 1e-12)):
            raise InvalidInputError(
                f"{what}: {self.joint_names[i]} = {array[i]} is outside [{self.lower_rad[i]}, {self.upper_rad[i]}] or not finite"
            )
        return array

    def to_pinocchio(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Declared order -> Pinocchio's configuration order."""
        out = self._q_pin.copy()
        out[self._q_index] = q
        return out

    def from_pinocchio(self, q_pin: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pinocchio's configuration order -> declared order."""
        return np.asarray(q_pin, dtype=np.float64)[self._q_index]

    @property
    def ancestor_mask(self) -> NDArray[np.bool_]:
        """(n, n) ``mask[j, l]`` is True when joint j is joint l or moves it (an ancestor), declared order."""
        return self._ancestor

    def _ancestor_mask(self) -> NDArray[np.bool_]:
        model = self._model
        ids = [model.getJointId(name) for name in self.joint_names]
        mask = np.zeros((len(ids), len(ids)), dtype=bool)
        for col, joint_id in enumerate(ids):
            chain = set()
            walker = joint_id
            while walker != 0:
                chain.add(walker)
                walker = model.parents[walker]
            for row, other in enumerate(ids):
                mask[row, col] = other in chain
        return mask

    # ------------------------------------------------------------------------------------ kinematics
    def keypoint_positions(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """(K, 3) keypoint positions [m] in the palm frame for configuration ``q`` (declared order)."""
        out = np.empty((len(self._frame_ids), 3))
        self.keypoint_positions_into(q, out)
        return out

    def keypoint_kinematics(self, q: NDArray[np.float64]) -> KeypointKinematics:
        """Keypoint positions and Jacobians in the palm frame, in one call."""
        positions = np.empty((len(self._frame_ids), 3))
        jacobians = np.zeros((len(self._frame_ids), 3, self.n_joints))
        self.keypoint_kinematics_into(q, positions, jacobians)
        return KeypointKinematics(positions, jacobians)

    def keypoint_positions_into(self, q: NDArray[np.float64], positions_out: NDArray[np.float64]) -> None:
        """Like :meth:`keypoint_positions`, writing into a preallocated (K, 3) array (per-frame code)."""
        model, data = self._model, self._data
        self._q_pin[self._q_index] = q
        pin.forwardKinematics(model, data, self._q_pin)
        self._read_positions(positions_out)
        if not self._palm_is_world:
            positions_out[:] = (positions_out - self._palm_translation) @ self._palm_rotation_t.T
        if self._mirrored:
            positions_out[:, 1] *= -1.0

    def keypoint_kinematics_into(
        self,
        q: NDArray[np.float64],
        positions_out: NDArray[np.float64],
        jacobians_out: NDArray[np.float64],
        axes_out: NDArray[np.float64] | None = None,
    ) -> None:
        """Positions (K, 3) and Jacobians (K, 3, n) into preallocated arrays (per-frame code).

        ``axes_out`` (K, 3, n), if given, receives the angular rows of each keypoint Jacobian: column j
        is joint j's axis (palm frame) when j moves the keypoint, else zero. Together with
        :attr:`ancestor_mask` they give second derivatives: d2p/dq_j dq_l = a_j x J_l for j ancestor of l.
        """
        model, data = self._model, self._data
        self._q_pin[self._q_index] = q
        pin.computeJointJacobians(model, data, self._q_pin)
        self._read_positions(positions_out)
        # data.J holds each joint's twist in the world frame (linear part at the world origin); the
        # velocity of a point p moved by joint j is v_j + w_j x p. One batched product for all keypoints.
        twists = data.J[:, self._v_index]
        skew_t = (positions_out @ self._skew_t_map).reshape(-1, 3, 3)
        np.matmul(skew_t, twists[3:], out=jacobians_out)
        jacobians_out += twists[:3]
        jacobians_out *= self._keypoint_support
        if axes_out is not None:
            np.multiply(twists[3:], self._keypoint_support, out=axes_out)
        if not self._palm_is_world:
            rotation_t = self._palm_rotation_t
            positions_out[:] = (positions_out - self._palm_translation) @ rotation_t.T
            jacobians_out[:] = np.einsum("ij,kjn->kin", rotation_t, jacobians_out)
            if axes_out is not None:
                axes_out[:] = np.einsum("ij,kjn->kin", rotation_t, axes_out)
        if self._mirrored:
            # y negated for points and velocities (M v); an axis is a pseudovector: -M a negates x and z.
            positions_out[:, 1] *= -1.0
            jacobians_out[:, 1, :] *= -1.0
            if axes_out is not None:
                axes_out[:, 0::2, :] *= -1.0

    def _read_positions(self, positions_out: NDArray[np.float64]) -> None:
        """World positions of the keypoint frames after a joint forward-kinematics pass."""
        model, data = self._model, self._data
        positions_out[self._moving_sel] = [pin.updateFramePlacement(model, data, fid).translation for fid in self._moving_ids]
        positions_out[self._fixed_sel] = self._fixed_positions


def _as_slice(indices: list[int]) -> slice | list[int]:
    """A slice when the indices are contiguous (cheaper to assign through), else the list."""
    if not indices:
        return slice(0, 0)
    if indices == list(range(indices[0], indices[-1] + 1)):
        return slice(indices[0], indices[-1] + 1)
    return indices


def _missing_frame(model: Any, frame: str, role: str, urdf: Path) -> str:
    names = [f.name for f in model.frames if f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME)]
    return f"{role} {frame!r} is not in URDF {urdf}; its links and frames: {', '.join(names)}"
