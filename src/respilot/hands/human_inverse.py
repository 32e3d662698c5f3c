"""Inverse of the parametric human hand: 21 keypoints -> the 20 glove angles.

Where it sits in the data path: an input source that sees only keypoints (a camera hand tracker, a
keypoint data set, a recording without glove channels) yields :class:`~respilot.frames.HandFrame` values
that carry no glove angles. Res-GP and GP read glove angles; this module computes them from the
keypoints, so those methods also run on camera trackers and keypoint data sets. It is the geometric
inverse of :meth:`respilot.hands.human.HumanHand.keypoints` and needs no hand size: only the directions
of the bones are used, never their lengths.

Method. The keypoints (any frame, metres, MediaPipe order) are first expressed in the canonical palm
frame with :func:`~respilot.frames.canonicalize_keypoints` (a left hand is mirrored into a right one);
keypoints that are canonical already, as every HandFrame's are, skip this with ``canonical=True``.
Per digit the three segment directions of its chain are taken (fingers: MCP->PIP, PIP->DIP, DIP->TIP;
thumb: CMC->MCP, MCP->IP, IP->TIP, first rotated into the thumb base frame ``B`` of the forward model,
i.e. multiplied by ``B.T``, and the phalanges turned back about the metacarpal by the thumb's pronation,
which leaves a planar chain like a finger's). The forward model points the first segment along
``d0 = Rx(-s) Ry(f) e_z = (sin f, sin s cos f, cos s cos f)``, so

* the flexion axis after those two rotations is ``y' = Rx(-s) e_y = (0, cos s, -sin s)`` (estimated as
  below), the spread ``s = atan2(-y'_z, y'_y)`` (MCP spread; thumb CMC spread), the first flexion the
  signed angle of d0 from ``Rx(-s) e_z`` about ``y'`` (MCP flexion; thumb CMC flexion), and each
  following joint angle (PIP and DIP; thumb MCP and IP) is the signed angle from one segment to the next
  about ``y'``, ``atan2((u x v) . y', u . v)``, after projecting both onto the plane normal to ``y'``
  (real tracker data is not planar; the out-of-plane part is ignored).

Gimbal lock. The forward model's first rotation pair Rx(-s) Ry(f) loses the spread when the first
segment is perpendicular to the spread plane (a finger's MCP flexion at 90 deg, as in a fist or a table
top). The flexion axis y' is therefore estimated from the first segment *and* from the bend-plane
normals of the curled digit (``_chain_angles``), each weighted by how well it determines y'; the flexion
is then measured about y' and may pass 90 deg. A curled finger keeps its spread under tracker noise
(2 mm noise on a fist: no spread error above 1 rad in 500 trials). What stays undefined is the spread
of a finger that is both straight and flexed 90 deg at the MCP (a table top): the spread then moves no
keypoint, and whatever the noise suggests is returned, within +-90 deg (of the two exact twins
``(s, f, joints)`` and ``(s + pi, pi - f, -joints)`` the one with the human spread).

Consecutive keypoints of a chain that coincide (a zero-length segment) have no direction and are
rejected, as are wrong shapes, non-finite values and a degenerate palm.

Cost. Res-GP calls this once per frame for a camera-only operator (``canonical=True``), so a single
frame must be cheap, and at (21, 3) the cost is numpy call overhead, not arithmetic. Hence no loop over
digits: one constant matrix turns the flattened keypoints into all 15 segments (the thumb's already in
its base frame ``B``) and the angles are computed on (segment, digit, frame) arrays of each vector
component, one numpy call serving all digits and frames. The flexion axis keeps the roundings of the
plain np.linalg.norm / np.cross formulation (hence no np.hypot): for a finger flexed near 90 deg at the
MCP with hyperextended distal joints its two kinds of evidence nearly cancel, and one ulp more or less
would move the spread by far more than the rest of the computation does.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.frames import KEYPOINT_NAMES, N_KEYPOINTS, canonicalize_keypoints
from respilot.glove import DIGITS, N_GLOVE_ANGLES
from respilot.hands.human import _THUMB_PRONATION_RAD, _thumb_base_rotation

# A segment shorter than this has no usable direction [m].
_MIN_SEGMENT_M = 1e-9
_N_DIGITS = len(DIGITS)


def _segment_matrix() -> NDArray[np.float64]:
    """(45, 63): flattened canonical keypoints -> the 3 segments of each digit as (component, segment,
    digit), the thumb's already in its base frame ``B`` (``d.T B`` per segment). A finger's entries are
    +-1 and 0, so its segments are exact differences, rounded as np.diff's (see the module docstring)."""
    weights = np.zeros((N_KEYPOINTS, 3, 3, 3, _N_DIGITS))  # (keypoint, coordinate, component, segment, digit)
    for digit in range(_N_DIGITS):
        basis = _thumb_base_rotation() if digit == 0 else np.eye(3)
        for k in range(3):
            start = 1 + 4 * digit + k
            weights[start + 1, :, :, k, digit] += basis
            weights[start, :, :, k, digit] -= basis
    return np.ascontiguousarray(weights.reshape(3 * N_KEYPOINTS, 3 * 3 * _N_DIGITS).T)


def _skew_matrix() -> NDArray[np.float64]:
    """(3, 9): ``(a @ E).reshape(3, 3) @ v == np.cross(a, v)``."""
    skew = np.zeros((3, 3, 3))
    for j, (row, col) in enumerate([(2, 1), (0, 2), (1, 0)]):
        skew[j, row, col], skew[j, col, row] = 1.0, -1.0
    return skew.reshape(3, 9)


# The thumb phalanges are turned back by the pronation about the metacarpal (Rodrigues: R = c I + s [a]x
# + (1 - c) a a.T), which leaves a planar chain like a finger's; the forward model's ``F Rz(p) F.T`` is a
# turn by ``p`` about the metacarpal direction ``F e_z``.
_SEGMENTS = _segment_matrix()
_UNPRONATE_COS = float(np.cos(-_THUMB_PRONATION_RAD))
_UNPRONATE_COS_EYE = _UNPRONATE_COS * np.eye(3)
_UNPRONATE_SIN_SKEW = float(np.sin(-_THUMB_PRONATION_RAD)) * _skew_matrix()


def glove_angles_from_keypoints(keypoints_m: object, *, side: str = "right", canonical: bool = False) -> NDArray[np.float64]:
    """Glove angles from 21 hand keypoints, geometrically (the inverse of ``HumanHand.keypoints``).

    Args:
        keypoints_m: (21, 3) or (N, 21, 3) keypoints [m], MediaPipe order, in any frame (they are
            canonicalised here). Any hand size; bone lengths do not matter.
        side: ``"right"`` or ``"left"`` (a left hand is mirrored into a right one, so both give the
            same angles for the same pose). Not used with ``canonical=True``: canonical keypoints are
            mirrored already.
        canonical: the caller promises the keypoints are in the canonical palm frame already, as every
            :class:`~respilot.frames.HandFrame`'s are; canonicalisation (most of a single frame's cost)
            and the palm checks are skipped. Keypoints that are not canonical then give wrong angles.

    Returns:
        (20,) or (N, 20) angles [rad] in :data:`respilot.glove.GLOVE_CHANNELS` order. Not range-checked:
        noisy keypoints can give angles somewhat outside the human range. See the module docstring for
        what the spread is at +-90 deg flexion (gimbal lock).

    Raises:
        InvalidInputError: wrong shape, a non-finite keypoint, a bad ``side``, a degenerate palm
            (wrist on the middle MCP, or the knuckle line along the wrist -> middle MCP line; not checked
            with ``canonical=True``) or two coinciding consecutive keypoints of a digit chain.
    """
    points = np.asarray(keypoints_m, dtype=np.float64)
    if points.ndim not in (2, 3) or points.shape[-2:] != (N_KEYPOINTS, 3):
        raise InvalidInputError(f"keypoints must have shape ({N_KEYPOINTS}, 3) or (N, {N_KEYPOINTS}, 3), got {points.shape}")
    if not canonical:
        points = canonicalize_keypoints(points, side=side)
    elif side not in ("right", "left"):
        raise InvalidInputError(f"side must be 'right' or 'left', got {side!r}")
    flat = points.reshape(-1, 3 * N_KEYPOINTS)
    n_frames = flat.shape[0]
    if n_frames == 0:
        return np.empty((*points.shape[:-2], N_GLOVE_ANGLES))
    # One test for each kind of bad input, over all keypoints, digits and frames; the details only on failure.
    if not math.isfinite(flat.sum()):  # canonicalize_keypoints has checked this unless canonical=True
        _explain_bad_keypoints(points)
    # Frames last: every component, segment and digit is then a cheap leading-axis index or slice.
    segments = (_SEGMENTS @ flat.T).reshape(3, 3, _N_DIGITS, n_frames)  # (component, segment, digit, N)
    x, y, z = segments
    lengths = np.sqrt(x * x + y * y + z * z)  # (segment, digit, N); np.hypot rounds differently
    if not lengths.min() >= _MIN_SEGMENT_M:
        _explain_bad_keypoints(points)
    thumb_axis = (segments[:, 0, 0] / lengths[0, 0]).T  # (N, 3)
    rotation = (
        _UNPRONATE_COS_EYE
        + (thumb_axis @ _UNPRONATE_SIN_SKEW).reshape(n_frames, 3, 3)
        + (1.0 - _UNPRONATE_COS) * (thumb_axis[:, :, None] * thumb_axis[:, None, :])
    )
    phalanges = segments[:, 1:, 0].transpose(2, 0, 1)  # (N, component, segment)
    segments[:, 1:, 0] = (rotation @ phalanges).transpose(1, 2, 0)  # a rotation keeps the lengths
    out = np.empty((n_frames, _N_DIGITS, 4))
    _chain_angles(segments / lengths, out.transpose(2, 1, 0))
    return out.reshape(*points.shape[:-2], N_GLOVE_ANGLES)


def _explain_bad_keypoints(points: NDArray[np.float64]) -> None:
    """Raise the error that names the first non-finite keypoint or coinciding pair (the fast tests only
    say that there may be one; nothing is raised when they were off by a rounding or an overflow)."""
    finite = np.isfinite(points).all(axis=-1)
    if not finite.all():
        where = np.argwhere(~finite)[0]
        raise InvalidInputError(f"keypoint {KEYPOINT_NAMES[where[-1]]} is not finite (at index {tuple(int(i) for i in where)})")
    points = points.reshape(-1, N_KEYPOINTS, 3)
    for digit in range(_N_DIGITS):
        first = 1 + 4 * digit
        short = np.linalg.norm(np.diff(points[:, first : first + 4], axis=1), axis=-1) < _MIN_SEGMENT_M
        if short.any():
            frame, k = np.argwhere(short)[0]
            where = "" if points.shape[0] == 1 else f" in frame {frame}"
            raise InvalidInputError(
                f"keypoints {KEYPOINT_NAMES[first + k]} and {KEYPOINT_NAMES[first + k + 1]} coincide{where}: "
                "the bone between them has no direction"
            )


def _chain_angles(directions: NDArray[np.float64], out: NDArray[np.float64]) -> None:
    """(3 components, 3 segments, 5 digits, N) unit segment directions in each digit's base frame ->
    ``out`` (4, 5, N): spread, flex, flex, flex.

    The flexion axis y' = (0, cos s, -sin s) is found from two kinds of evidence, each weighted by how
    well it determines y': the first segment's direction (its y-z part is perpendicular to y'; strong
    when the first flexion is far from 90 deg) and the bend-plane normals u_k x u_k+1 of consecutive
    segments (parallel to y'; strong when the digit is curled). A curled digit whose first flexion
    passes 90 deg (a fist) is then still read with the right spread and positive flexions.

    Written on component arrays rather than (..., 3) vectors: y' has no x part (it is perpendicular to
    the palm normal in the model), and on arrays this small a few multiplies cost less than one
    np.cross, np.einsum or np.linalg.norm call.
    """
    dx, dy, dz = directions  # (segment, digit, N)
    d0x, d0y, d0z = dx[0], dy[0], dz[0]
    # y' from the first segment, up to sign: (0, d0z, -d0y) = +-|cos f| y'.
    first_strength = np.sqrt(d0z * d0z + d0y * d0y)
    # The y and z parts of the summed bend normals, ~ (sin t1 + sin t2) y'.
    ux, uy, uz, vx, vy, vz = dx[:-1], dy[:-1], dz[:-1], dx[1:], dy[1:], dz[1:]
    normal_y, normal_z = uz * vx - ux * vz, ux * vy - uy * vx
    bend_y, bend_z = normal_y[0] + normal_y[1], normal_z[0] + normal_z[1]
    bend_strength = np.sqrt(bend_y * bend_y + bend_z * bend_z)
    # Trust the bend's sign of y' only where it is the stronger evidence (hyperextended joints bend the
    # other way, but then the first segment is well conditioned).
    flip = (d0z * bend_y - d0y * bend_z < 0.0) & (bend_strength > first_strength)
    weight = np.where(flip, -first_strength, first_strength)
    axis_y = d0z * weight + bend_y * bend_strength
    axis_z = bend_z * bend_strength - d0y * weight
    norm = np.sqrt(axis_y * axis_y + axis_z * axis_z)
    if norm.min() > 1e-12:
        axis_y, axis_z = axis_y / norm, axis_z / norm
    else:  # no evidence at all (a straight digit at exactly 90 deg first flexion): y' = e_y
        determined = norm > 1e-12
        safe = np.maximum(norm, 1e-300)
        axis_y, axis_z = np.where(determined, axis_y / safe, 1.0), np.where(determined, axis_z / safe, 0.0)
    spread = np.arctan2(-axis_z, axis_y)
    # Every segment in the plane normal to the flexion axis (real data is not planar: the out-of-plane part
    # is dropped), in the basis e_x, Rx(-s) e_z = (0, -axis_z, axis_y), whose cross product is -y'. The
    # first flexion is d0's angle from Rx(-s) e_z; each joint the angle from one segment to the next.
    along = dz * axis_y - dy * axis_z
    flex = np.arctan2(d0x, along[0])
    u_along, v_along = along[:-1], along[1:]
    joints = np.arctan2(u_along * vx - ux * v_along, ux * vx + u_along * v_along)
    # (s + pi, pi - f, -joints) places every segment exactly where (s, f, joints) does. Where the axis
    # is poorly determined (a straight digit at 90 deg first flexion) the estimate can land on that
    # twin, with a spread near 180 deg that no hand has: take the twin whose spread lies within +-90 deg.
    twin = np.abs(spread) > 0.5 * np.pi
    if twin.any():
        spread = np.where(twin, spread - np.copysign(np.pi, spread), spread)
        flex = np.where(twin, np.pi - flex, flex)
        flex = np.where(flex > np.pi, flex - 2.0 * np.pi, flex)
        joints = np.where(twin, -joints, joints)
    out[0], out[1], out[2:] = spread, flex, joints
