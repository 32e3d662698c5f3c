"""Inverse of the parametric human hand: 21 keypoints -> the 20 glove angles.

Where it sits in the data path: an input source that sees only keypoints (a camera hand tracker, a
keypoint data set, a recording without glove channels) yields :class:`~respilot.frames.HandFrame` values
that carry no glove angles. Res-GP and GP read glove angles; this module computes them from the
keypoints, so those methods also run on camera trackers and keypoint data sets. It is the geometric
inverse of :meth:`respilot.hands.human.HumanHand.keypoints` and needs no hand size: only the directions
of the bones are used, never their lengths.

Method. The keypoints (any frame, metres, MediaPipe order) are first expressed in the canonical palm
frame with :func:`~respilot.frames.canonicalize_keypoints` (a left hand is mirrored into a right one).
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
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.frames import KEYPOINT_NAMES, N_KEYPOINTS, canonicalize_keypoints
from respilot.glove import DIGIT_SLICES, DIGITS, N_GLOVE_ANGLES
from respilot.hands.human import _THUMB_PRONATION_RAD, _thumb_base_rotation

# A segment shorter than this has no usable direction [m].
_MIN_SEGMENT_M = 1e-9


def glove_angles_from_keypoints(keypoints_m: object, *, side: str = "right") -> NDArray[np.float64]:
    """Glove angles from 21 hand keypoints, geometrically (the inverse of ``HumanHand.keypoints``).

    Args:
        keypoints_m: (21, 3) or (N, 21, 3) keypoints [m], MediaPipe order, in any frame (they are
            canonicalised here). Any hand size; bone lengths do not matter.
        side: ``"right"`` or ``"left"`` (a left hand is mirrored into a right one, so both give the
            same angles for the same pose).

    Returns:
        (20,) or (N, 20) angles [rad] in :data:`respilot.glove.GLOVE_CHANNELS` order. Not range-checked:
        noisy keypoints can give angles somewhat outside the human range. See the module docstring for
        what the spread is at +-90 deg flexion (gimbal lock).

    Raises:
        InvalidInputError: wrong shape, a non-finite keypoint, a bad ``side``, a degenerate palm
            (wrist on the middle MCP, or the knuckle line along the wrist -> middle MCP line) or two
            coinciding consecutive keypoints of a digit chain.
    """
    points = np.asarray(keypoints_m, dtype=np.float64)
    if points.ndim not in (2, 3) or points.shape[-2:] != (N_KEYPOINTS, 3):
        raise InvalidInputError(f"keypoints must have shape ({N_KEYPOINTS}, 3) or (N, {N_KEYPOINTS}, 3), got {points.shape}")
    canonical = canonicalize_keypoints(points, side=side).reshape(-1, N_KEYPOINTS, 3)
    out = np.empty((canonical.shape[0], N_GLOVE_ANGLES))
    thumb_base = _thumb_base_rotation()
    for i, digit in enumerate(DIGITS):
        first = 1 + 4 * i
        segments = np.diff(canonical[:, first : first + 4], axis=1)  # (N, 3 segments, 3)
        _check_segments(segments, first)
        if i == 0:
            segments = _unpronate(segments @ thumb_base)  # row vectors: (B.T d).T = d.T B
        out[:, DIGIT_SLICES[digit]] = _chain_angles(segments)
    return out.reshape(*points.shape[:-2], N_GLOVE_ANGLES)


def _unpronate(segments: NDArray[np.float64]) -> NDArray[np.float64]:
    """Undo the thumb's pronation: turn the phalanx segments back by the pronation angle about the
    metacarpal, which makes the chain planar as a finger's (the forward model's ``F Rz(p) F.T`` is a
    turn by ``p`` about the metacarpal direction ``F e_z``)."""
    axis = segments[:, 0] / np.linalg.norm(segments[:, 0], axis=-1, keepdims=True)
    c, s = np.cos(-_THUMB_PRONATION_RAD), np.sin(-_THUMB_PRONATION_RAD)
    out = segments.copy()
    for k in (1, 2):
        v = segments[:, k]
        along = np.einsum("nc,nc->n", axis, v)[:, None] * axis
        out[:, k] = v * c + np.cross(axis, v) * s + along * (1.0 - c)
    return out


def _check_segments(segments: NDArray[np.float64], first: int) -> None:
    short = np.linalg.norm(segments, axis=-1) < _MIN_SEGMENT_M
    if short.any():
        frame, k = np.argwhere(short)[0]
        where = "" if segments.shape[0] == 1 else f" in frame {frame}"
        raise InvalidInputError(
            f"keypoints {KEYPOINT_NAMES[first + k]} and {KEYPOINT_NAMES[first + k + 1]} coincide{where}: "
            "the bone between them has no direction"
        )


def _chain_angles(segments: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 3, 3) segment directions in the digit's base frame -> (N, 4) spread, flex, flex, flex.

    The flexion axis y' = (0, cos s, -sin s) is found from two kinds of evidence, each weighted by how
    well it determines y': the first segment's direction (its y-z part is perpendicular to y'; strong
    when the first flexion is far from 90 deg) and the bend-plane normals u_k x u_k+1 of consecutive
    segments (parallel to y'; strong when the digit is curled). A curled digit whose first flexion
    passes 90 deg (a fist) is then still read with the right spread and positive flexions.
    """
    directions = segments / np.linalg.norm(segments, axis=-1, keepdims=True)
    d0 = directions[:, 0]
    from_first = np.stack([np.zeros(len(d0)), d0[:, 2], -d0[:, 1]], axis=-1)  # +-|cos f| y'
    bend = np.cross(directions[:, :-1], directions[:, 1:]).sum(axis=1)  # ~ (sin t1 + sin t2) y'
    bend[:, 0] = 0.0  # y' is perpendicular to the palm normal in the model
    first_strength = np.linalg.norm(from_first, axis=-1)
    bend_strength = np.linalg.norm(bend, axis=-1)
    # Trust the bend's sign of y' only where it is the stronger evidence (hyperextended joints bend the
    # other way, but then the first segment is well conditioned).
    flip = (np.einsum("nc,nc->n", from_first, bend) < 0.0) & (bend_strength > first_strength)
    from_first[flip] *= -1.0
    axis = from_first * first_strength[:, None] + bend * bend_strength[:, None]
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    axis = np.where(norm > 1e-12, axis / np.maximum(norm, 1e-300), np.array([0.0, 1.0, 0.0]))
    spread = np.arctan2(-axis[:, 2], axis[:, 1])
    spread_direction = np.stack([np.zeros_like(spread), np.sin(spread), np.cos(spread)], axis=-1)  # Rx(-s) e_z
    flex = np.arctan2(d0[:, 0], np.einsum("nc,nc->n", d0, spread_direction))
    # Project every segment onto the plane normal to the flexion axis (real data is not planar).
    planar = directions - np.einsum("nkc,nc->nk", directions, axis)[..., None] * axis[:, None, :]
    u, v = planar[:, :-1], planar[:, 1:]
    sine = np.einsum("nkc,nc->nk", np.cross(u, v), axis)
    cosine = np.einsum("nkc,nkc->nk", u, v)
    joints = np.arctan2(sine, cosine)
    # (s + pi, pi - f, -joints) places every segment exactly where (s, f, joints) does. Where the axis
    # is poorly determined (a straight digit at 90 deg first flexion) the estimate can land on that
    # twin, with a spread near 180 deg that no hand has: take the twin whose spread lies within +-90 deg.
    twin = np.abs(spread) > 0.5 * np.pi
    spread = np.where(twin, spread - np.copysign(np.pi, spread), spread)
    flex = np.where(twin, np.pi - flex, flex)
    flex = np.where(flex > np.pi, flex - 2.0 * np.pi, flex)
    joints = np.where(twin[:, None], -joints, joints)
    return np.column_stack([spread, flex, joints])
