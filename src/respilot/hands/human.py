"""Parametric right human hand: glove angles -> 21 keypoints in the canonical palm frame.

The operator side of the data path. When a :class:`~respilot.frames.HandFrame` carries only glove
angles, keypoint-based retargeters get their keypoints from this model; synthetic operators, the
benchmark trajectory and (later) calibration use it to make hands of any size.

Geometry (Buchholz, Armstrong & Goldstein 1992): bone lengths are fractions of
hand length ``HL`` (wrist crease to middle fingertip) and breadth ``HB`` (across the MCP knuckles).
The carpometacarpal (CMC) row lies 0.073 HL distal of the wrist; each finger metacarpal runs from its
CMC (lateral offset given per digit) to its MCP with the longitudinal and lateral components whose
hypotenuse is the tabulated metacarpal length. At all-zero angles the fingers are straight and point
along +z; spread turns a finger about the palm normal (positive toward the thumb), MCP, PIP and DIP flex
about the finger's lateral axis (positive toward +x, the palm). The thumb chain starts at its CMC,
0.1 HB palmar of the palm plane, pointing distally, radially and slightly palmar; CMC spread swings it
radially, away from the index and mostly in the palm plane (toward +y, a little proximal and palmar),
CMC flexion swings it palmar and across the palm (toward +x and -y), MCP and IP curl it in a plane
turned 30 deg about the metacarpal (the pronated thumb), so a flexed thumb crosses the palm toward its
ulnar side, can lie on the palm and opposes every fingertip, the little finger's included.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.frames import N_KEYPOINTS
from respilot.glove import DIGITS, HUMAN_RANGE_RAD, N_GLOVE_ANGLES

# Fractions of hand length / breadth (Buchholz, Armstrong & Goldstein 1992).
_CMC_ROW_HL = 0.073
_CMC_LATERAL_HB = {"thumb": 0.196, "index": 0.126, "middle": 0.0, "ring": -0.129, "pinky": -0.223}
# (longitudinal [HL], lateral [HB]) components of each finger metacarpal.
_METACARPAL = {"index": (0.374, 0.126), "middle": (0.373, 0.0), "ring": (0.336, -0.077), "pinky": (0.295, -0.179)}
# (proximal, middle, distal) phalanx lengths [HL].
_PHALANGES = {
    "index": (0.143 * 2.39 / 1.29, 0.143, 0.097),
    "middle": (0.170 * 1.99 / 1.22, 0.170, 0.108),
    "ring": (0.165 * 1.90 / 1.21, 0.165, 0.107),
    "pinky": (0.117 * 2.27 / 1.29, 0.117, 0.093),
}
# Thumb metacarpal, proximal and distal phalanx [HL].
_THUMB_BONES_HL = (0.251, 0.196, 0.158)
_THUMB_CMC_PALMAR_HB = 0.1

# Thumb rest orientation: the metacarpal direction at zero angles (distal, radial, a little palmar),
# and the direction it flexes toward (palmar and across the palm).
_THUMB_REST_DIRECTION = np.array([0.2, 0.6, 0.75])
_THUMB_FLEX_HINT = np.array([1.0, -0.6, 0.0])
# The thumb's phalanges flex in a plane turned about the metacarpal's long axis against the CMC's
# flexion plane (the metacarpal is pronated), so MCP and IP flexion curl the tip across the palm
# toward its ulnar side rather than straight out of it (negative: from +x toward -y). Without it the
# fully flexed, adducted thumb stayed 3 cm in front of the palm and could not reach the little finger;
# at 30 deg it reaches the palm's centre and base within about 1 cm and every fingertip, and still
# meets a finger held nearly straight at 90 deg MCP flexion within 1.6 cm (at 45 deg the palm is
# closer but the ring finger's far pinch opens to 2.7 cm: a fixed angle stands in for the thumb's
# conjunct rotation, which grows with opposition).
_THUMB_PRONATION_RAD = float(np.deg2rad(-30.0))


def _thumb_base_rotation() -> NDArray[np.float64]:
    z = _THUMB_REST_DIRECTION / np.linalg.norm(_THUMB_REST_DIRECTION)
    x = _THUMB_FLEX_HINT - (_THUMB_FLEX_HINT @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def _rot_x(angle: NDArray[np.float64]) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((*angle.shape, 3, 3))
    out[..., 0, 0] = 1.0
    out[..., 1, 1], out[..., 1, 2] = c, -s
    out[..., 2, 1], out[..., 2, 2] = s, c
    return out


def _rot_z(angle: float) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(angle: NDArray[np.float64]) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((*angle.shape, 3, 3))
    out[..., 1, 1] = 1.0
    out[..., 0, 0], out[..., 0, 2] = c, s
    out[..., 2, 0], out[..., 2, 2] = -s, c
    return out


@dataclass(frozen=True)
class HumanHand:
    """A right human hand of a given size.

    Attributes:
        hand_length_m: wrist crease to middle fingertip [m] (adults: about 0.17-0.20).
        hand_breadth_m: across the MCP knuckles [m] (adults: about 0.08-0.09).
    """

    hand_length_m: float = 0.19
    hand_breadth_m: float = 0.085
    _base_m: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _bones_m: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("hand_length_m", "hand_breadth_m"):
            value = getattr(self, name)
            if not np.isfinite(value) or not 0.05 <= value <= 0.4:
                raise InvalidInputError(f"{name} = {value} is not a plausible human hand size (0.05-0.4 m)")
        hl, hb = self.hand_length_m, self.hand_breadth_m
        base = np.zeros((5, 3))  # first keypoint of each digit chain: thumb CMC, finger MCPs
        bones = np.zeros((5, 3))
        base[0] = (_THUMB_CMC_PALMAR_HB * hb, _CMC_LATERAL_HB["thumb"] * hb, _CMC_ROW_HL * hl)
        bones[0] = np.array(_THUMB_BONES_HL) * hl
        for i, digit in enumerate(DIGITS[1:], start=1):
            longitudinal, lateral = _METACARPAL[digit]
            base[i] = (0.0, _CMC_LATERAL_HB[digit] * hb + lateral * hb, _CMC_ROW_HL * hl + longitudinal * hl)
            bones[i] = np.array(_PHALANGES[digit]) * hl
        object.__setattr__(self, "_base_m", base)
        object.__setattr__(self, "_bones_m", bones)

    @property
    def bone_lengths_m(self) -> dict[str, NDArray[np.float64]]:
        """Per digit the three bones after its chain base [m]: thumb metacarpal/proximal/distal,
        fingers proximal/middle/distal."""
        return {digit: self._bones_m[i].copy() for i, digit in enumerate(DIGITS)}

    @property
    def metacarpal_lengths_m(self) -> dict[str, float]:
        """Finger metacarpal lengths (CMC to MCP) [m]."""
        hl, hb = self.hand_length_m, self.hand_breadth_m
        return {d: float(np.hypot(_METACARPAL[d][0] * hl, _METACARPAL[d][1] * hb)) for d in DIGITS[1:]}

    @staticmethod
    def range_of_motion_rad() -> NDArray[np.float64]:
        """(20, 2) human range of motion per glove channel [rad]."""
        return HUMAN_RANGE_RAD.copy()

    def keypoints(self, glove_angles_rad: object) -> NDArray[np.float64]:
        """Forward kinematics: glove angles -> keypoints in the canonical palm frame.

        Args:
            glove_angles_rad: (20,) or (N, 20) glove angles [rad].

        Returns:
            (21, 3) or (N, 21, 3) keypoints [m], MediaPipe order.
        """
        angles = np.asarray(glove_angles_rad, dtype=np.float64)
        if angles.shape[-1:] != (N_GLOVE_ANGLES,) or angles.ndim > 2:
            raise InvalidInputError(f"glove angles must have shape (20,) or (N, 20), got {angles.shape}")
        if not np.isfinite(angles).all():
            raise InvalidInputError("glove angles contain non-finite values")
        batch = angles.reshape(-1, N_GLOVE_ANGLES)
        out = np.zeros((batch.shape[0], N_KEYPOINTS, 3))
        thumb_base = _thumb_base_rotation()
        for i in range(5):
            a = batch[:, 4 * i : 4 * i + 4]
            if i == 0:
                # CMC spread about the local x (flex direction) axis, then flexion about local y.
                # The pronation turns the phalanges' flexion plane; it does not move the metacarpal.
                frame = thumb_base @ _rot_x(-a[:, 0]) @ _rot_y(a[:, 1]) @ _rot_z(_THUMB_PRONATION_RAD)
                flex = a[:, 2:]
            else:
                frame = _rot_x(-a[:, 0]) @ _rot_y(a[:, 1])
                flex = a[:, 2:]
            point = np.broadcast_to(self._base_m[i], (batch.shape[0], 3)).copy()
            first = 1 + 4 * i
            out[:, first] = point
            for k in range(3):
                point = point + frame[:, :, 2] * self._bones_m[i, k]
                out[:, first + 1 + k] = point
                if k < 2:
                    frame = frame @ _rot_y(flex[:, k])
        return out.reshape(*angles.shape[:-1], N_KEYPOINTS, 3)
