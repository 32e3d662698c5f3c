"""`HandFrame`, the one input value of every retargeter, and the canonical palm frame.

An input source (glove, camera tracker, recording, synthetic operator) turns each sample into a
:class:`HandFrame`: a timestamp plus the 20 glove angles (radians, :mod:`respilot.glove` layout) and/or
21 keypoints (MediaPipe order) in the canonical palm frame. Everything downstream reads only this value.

Canonical palm frame (human and robot alike, right hand): origin at the wrist; +z from the wrist
toward the middle-finger MCP; +y toward the thumb/index side (from the ring MCP toward the index MCP,
made orthogonal to z); +x = y cross z, the palm normal, the direction the fingers flex. Metres.
A left hand is mirrored into the same frame (x flipped), so it needs no second code path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError, UnknownNameError
from respilot.glove import validate_glove_angles

FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring")
"""The four fingers a four-fingered robot hand shares with the operator, in this order."""

KEYPOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "thumb_cmc",
    "thumb_mcp",
    "thumb_ip",
    "thumb_tip",
    "index_mcp",
    "index_pip",
    "index_dip",
    "index_tip",
    "middle_mcp",
    "middle_pip",
    "middle_dip",
    "middle_tip",
    "ring_mcp",
    "ring_pip",
    "ring_dip",
    "ring_tip",
    "pinky_mcp",
    "pinky_pip",
    "pinky_dip",
    "pinky_tip",
)
"""The 21 human keypoints in MediaPipe order."""

N_KEYPOINTS = len(KEYPOINT_NAMES)
_KEYPOINT_INDEX = {name: i for i, name in enumerate(KEYPOINT_NAMES)}
WRIST, INDEX_MCP, MIDDLE_MCP, RING_MCP = 0, 5, 9, 13

# How far a frame's keypoints may sit from an exactly canonical placement [m].
_CANONICAL_TOL_M = 1e-6


def keypoint_index(name: str) -> int:
    """MediaPipe index of a human keypoint name (``"index_tip"`` -> 8)."""
    try:
        return _KEYPOINT_INDEX[name]
    except KeyError:
        raise UnknownNameError("human keypoint", name, KEYPOINT_NAMES) from None


def _check_keypoint_array(keypoints_m: object) -> NDArray[np.float64]:
    points = np.asarray(keypoints_m, dtype=np.float64)
    if points.ndim < 2 or points.shape[-2:] != (N_KEYPOINTS, 3):
        raise InvalidInputError(f"keypoints must have shape (..., {N_KEYPOINTS}, 3), got {points.shape}")
    finite = np.isfinite(points).all(axis=-1)
    if not finite.all():
        where = np.argwhere(~finite)[0]
        raise InvalidInputError(f"keypoint {KEYPOINT_NAMES[where[-1]]} is not finite (at index {tuple(int(i) for i in where)})")
    _check_hand_scale(points)
    return points


# The wrist to middle-knuckle distance of a human hand [m]: about 8.5 cm for an adult (0.45 hand
# length); anything outside these bounds is a unit mistake (millimetres, centimetres, normalised image
# coordinates), not a hand. A zero distance is left to the degenerate-palm check.
PALM_LENGTH_RANGE_M = (0.02, 0.3)


def _check_hand_scale(points: NDArray[np.float64]) -> None:
    palm = np.linalg.norm(points[..., MIDDLE_MCP, :] - points[..., WRIST, :], axis=-1)
    low, high = PALM_LENGTH_RANGE_M
    bad = (palm > 1e-9) & ((palm < low) | (palm > high))
    if not bad.any():
        return
    where = np.argwhere(bad)[0] if bad.ndim else ()
    value = float(palm[tuple(where)])
    hint = " (are they in millimetres?)" if 1e3 * low <= value <= 1e3 * high else ""
    hint = hint or (" (are they in centimetres?)" if 1e2 * low <= value <= 1e2 * high else "")
    at = f" at index {tuple(int(i) for i in where)}" if len(where) else ""
    raise InvalidInputError(
        f"keypoints must be in metres: the wrist is {value:.4g} units from the middle knuckle{at}, but a hand's "
        f"is {100 * low:g}-{100 * high:g} cm{hint}"
    )


def check_not_image_landmarks(keypoints: NDArray[np.float64], source: object = "keypoints") -> None:
    """Refuse MediaPipe's image-normalised landmarks: x and y are fractions of the image and z is measured
    from the wrist (so the wrist's z is exactly 0 in every frame); only its world landmarks are in metres."""
    points = np.asarray(keypoints, dtype=np.float64)
    if points.ndim < 2 or points.shape[-2:] != (N_KEYPOINTS, 3):
        return  # the shape check says what is wrong
    points = points.reshape(-1, N_KEYPOINTS, 3)
    points = points[np.isfinite(points).all(axis=(1, 2))]
    if not len(points):
        return
    wrist_z_zero = np.all(points[:, 0, 2] == 0.0)
    in_image = np.all((points[..., :2] >= 0.0) & (points[..., :2] <= 1.0))
    if wrist_z_zero and in_image and np.any(points[:, 0, :2] != 0.0):
        raise InvalidInputError(
            f"{source}: these keypoints look like MediaPipe's image-normalised landmarks (x, y fractions of the image, "
            "the wrist's z exactly 0 in every frame); give its world landmarks (metres) instead"
        )


def palm_frame_rotation(keypoints_m: object, *, side: str = "right") -> NDArray[np.float64]:
    """Rotation (columns x, y, z) of the canonical palm frame in the keypoints' frame.

    Args:
        keypoints_m: (..., 21, 3) keypoints in any frame, MediaPipe order.
        side: ``"right"`` or ``"left"``; a left hand gets a mirrored (det = -1) basis so that its
            canonical keypoints look like a right hand's.

    Returns:
        (..., 3, 3) matrices whose columns are the canonical x, y, z axes.
    """
    points = _check_keypoint_array(keypoints_m)
    if side not in ("right", "left"):
        raise InvalidInputError(f"side must be 'right' or 'left', got {side!r}")
    z = points[..., MIDDLE_MCP, :] - points[..., WRIST, :]
    z_norm = np.linalg.norm(z, axis=-1, keepdims=True)
    lateral = points[..., INDEX_MCP, :] - points[..., RING_MCP, :]
    scale = max(float(np.max(np.linalg.norm(lateral, axis=-1), initial=0.0)), 1e-12)
    if np.any(z_norm < 1e-9 * max(scale, 1.0)):
        raise InvalidInputError("keypoints are degenerate: the wrist and the middle MCP coincide")
    z = z / z_norm
    y = lateral - np.sum(lateral * z, axis=-1, keepdims=True) * z
    y_norm = np.linalg.norm(y, axis=-1, keepdims=True)
    if np.any(y_norm < 1e-6 * z_norm):
        raise InvalidInputError(
            "keypoints are degenerate: the ring MCP -> index MCP line is parallel to the wrist -> middle MCP line"
        )
    y = y / y_norm
    x = np.cross(y, z) if side == "right" else np.cross(z, y)
    return np.stack([x, y, z], axis=-1)


def canonicalize_keypoints(keypoints_m: object, *, side: str = "right") -> NDArray[np.float64]:
    """Express keypoints given in any frame in the canonical palm frame.

    Args:
        keypoints_m: (..., 21, 3) keypoints in metres, MediaPipe order, any frame.
        side: ``"right"`` or ``"left"`` (mirrored into a right hand).

    Returns:
        (..., 21, 3) keypoints in the canonical palm frame (wrist at the origin).
    """
    points = _check_keypoint_array(keypoints_m)
    rotation = palm_frame_rotation(points, side=side)
    centred = points - points[..., WRIST : WRIST + 1, :]
    return np.einsum("...kj,...jc->...kc", centred, rotation)


@dataclass(frozen=True, slots=True)
class HandFrame:
    """One sample of operator data.

    Attributes:
        timestamp_s: time of the sample [s].
        glove_angles_rad: (20,) glove angles [rad] in :data:`respilot.glove.GLOVE_CHANNELS` order, or None.
        keypoints_palm_m: (21, 3) keypoints [m] in the canonical palm frame, MediaPipe order, or None.

    At least one of the two must be given. Construction validates shapes, finiteness, the human range of
    the angles and that the keypoints really are canonical; use :meth:`from_keypoints` for keypoints in
    any other frame. Arrays are copied and made read-only.
    """

    timestamp_s: float
    glove_angles_rad: NDArray[np.float64] | None = None
    keypoints_palm_m: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        if not np.isfinite(self.timestamp_s):
            raise InvalidInputError(f"timestamp_s is {self.timestamp_s} (not finite)")
        if self.glove_angles_rad is None and self.keypoints_palm_m is None:
            raise InvalidInputError("a HandFrame needs glove_angles_rad, keypoints_palm_m or both")
        if self.glove_angles_rad is not None:
            angles = validate_glove_angles(self.glove_angles_rad).copy()
            angles.flags.writeable = False
            object.__setattr__(self, "glove_angles_rad", angles)
        if self.keypoints_palm_m is not None:
            points = _check_keypoint_array(self.keypoints_palm_m)
            if points.shape != (N_KEYPOINTS, 3):
                raise InvalidInputError(f"keypoints_palm_m must have shape ({N_KEYPOINTS}, 3), got {points.shape}")
            _check_canonical(points)
            points = points.copy()
            points.flags.writeable = False
            object.__setattr__(self, "keypoints_palm_m", points)

    @classmethod
    def from_keypoints(
        cls,
        keypoints_m: object,
        timestamp_s: float = 0.0,
        *,
        glove_angles_rad: object | None = None,
        side: str = "right",
    ) -> HandFrame:
        """A frame from 21 keypoints in any frame (a camera's, a glove's world), canonicalised here."""
        check_not_image_landmarks(np.asarray(keypoints_m, dtype=np.float64), "HandFrame.from_keypoints")
        points = canonicalize_keypoints(keypoints_m, side=side)
        if points.shape != (N_KEYPOINTS, 3):
            raise InvalidInputError(f"keypoints must have shape ({N_KEYPOINTS}, 3), got {points.shape}")
        angles = None if glove_angles_rad is None else np.asarray(glove_angles_rad, dtype=np.float64)
        return cls(float(timestamp_s), angles, points)


def _check_canonical(points: NDArray[np.float64]) -> None:
    wrist = points[WRIST]
    middle = points[MIDDLE_MCP]
    lateral = points[INDEX_MCP] - points[RING_MCP]
    if (
        np.max(np.abs(wrist)) > _CANONICAL_TOL_M
        or np.max(np.abs(middle[:2])) > _CANONICAL_TOL_M
        or middle[2] <= 0.0
        or abs(lateral[0]) > _CANONICAL_TOL_M
        or lateral[1] <= 0.0
    ):
        raise InvalidInputError(
            "keypoints_palm_m are not in the canonical palm frame (wrist at the origin, middle MCP on +z, "
            f"index MCP toward +y; got wrist {wrist.round(6).tolist()}, middle MCP {middle.round(6).tolist()}); "
            "use HandFrame.from_keypoints() for keypoints in another frame"
        )
