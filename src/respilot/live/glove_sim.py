"""A simulated Manus glove: a synthetic operator's motion as the glove's own samples.

Where this sits: in place of a real glove, at the very start of the data path. ``respilot glove-sim``
(:mod:`respilot.cli.glove_sim`) publishes :meth:`SimulatedGlove.sample` at the glove's rate as the vendor's
ROS 2 message (:mod:`respilot.live.manus_ros2`), as JSON lines (:mod:`respilot.live.jsonl`) or as respilot's
own frames, so the live sources and ``teleop`` can be run and tested without the hardware.

The motion: each digit closes and opens smoothly (a raised cosine per digit, its own frequency of
0.2-0.6 Hz and phase drawn from ``seed``), its flexion channels moving together between 20 % and 70 % of
their human range, DIP following PIP; the spread channels and the thumb's swing on slower sinusoids
between 30 % and 70 % of their range. The angles are those of :class:`~respilot.hands.human.HumanHand`,
whose forward kinematics places the skeleton; the wrist sits at ``wrist_position_m`` in the glove's world
frame and turns slowly (a 0.15 Hz wobble of +-0.3 rad about two axes) so that consumers must canonicalise.

The sample is what a glove sends: ergonomics in degrees with the vendor's names and the glove's own spread
sign (``+1`` for a right glove and ``-1`` for a left one by default, the inverse of the default
:class:`~respilot.live.manus.ManusSettings`), and the 25 raw skeleton nodes (ids, parents, joint and chain
types as :mod:`respilot.live.manus_skeleton` reads them; a left glove's skeleton is a mirrored right hand).
Node orientations are the palm's orientation (the converter reads positions only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.glove import GLOVE_CHANNELS, HUMAN_RANGE_RAD, MANUS_NAMES, N_GLOVE_ANGLES
from respilot.hands.human import HumanHand
from respilot.live.manus import ManusSample
from respilot.live.manus_skeleton import FINGER_CHAINS, RawNode

__all__ = ["SimulatedGlove", "rotation_to_quaternion_xyzw"]

_SPREAD = np.array([name.endswith("spread") for name in GLOVE_CHANNELS])
_THUMB_CMC = np.array([name in ("thumb_cmc_spread", "thumb_cmc_flex") for name in GLOVE_CHANNELS])


def _rotation(axis: NDArray[np.float64], angle_rad: float) -> NDArray[np.float64]:
    x, y, z = axis / np.linalg.norm(axis)
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def rotation_to_quaternion_xyzw(rotation: NDArray[np.float64]) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of a 3x3 rotation matrix."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = float(np.trace(m))
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-300))
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (m[j, i] + m[i, j]) / s
        v[k] = (m[k, i] + m[i, k]) / s
        q = (v[0], v[1], v[2], (m[k, j] - m[j, k]) / s)
    norm = math.sqrt(sum(c * c for c in q))
    return (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)


@dataclass
class SimulatedGlove:
    """A synthetic operator wearing a Manus glove.

    Attributes:
        side: ``right`` or ``left``.
        seed: draws the digits' frequencies and phases and the wrist's rest orientation.
        hand: the operator's hand (size), :class:`~respilot.hands.human.HumanHand`.
        wrist_position_m: the wrist's position in the glove's world frame [m].
        spread_sign: the glove's spread sign (the factor from "positive toward the thumb" to its reading);
            default +1 for a right glove and -1 for a left one.
        skeleton: send the 25 raw nodes (False: ergonomics only).
    """

    side: str = "right"
    seed: int = 0
    hand: HumanHand = field(default_factory=HumanHand)
    wrist_position_m: tuple[float, float, float] = (0.35, -0.1, 1.05)
    spread_sign: float | None = None
    skeleton: bool = True

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise InvalidInputError(f"side must be 'right' or 'left', got {self.side!r}")
        rng = np.random.default_rng(self.seed)
        self._digit_hz = rng.uniform(0.2, 0.6, size=5)
        self._digit_phase = rng.uniform(0.0, 2.0 * math.pi, size=5)
        self._spread_hz = rng.uniform(0.1, 0.3, size=N_GLOVE_ANGLES)
        self._spread_phase = rng.uniform(0.0, 2.0 * math.pi, size=N_GLOVE_ANGLES)
        self._rest = _rotation(rng.normal(size=3), float(rng.uniform(0.0, math.pi)))
        self._sign = float(self.spread_sign if self.spread_sign is not None else (1.0 if self.side == "right" else -1.0))
        low, high = HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1]
        self._flex_lo, self._flex_hi = low + 0.2 * (high - low), low + 0.7 * (high - low)
        self._swing_lo, self._swing_hi = low + 0.3 * (high - low), low + 0.7 * (high - low)

    def angles_rad(self, t_s: float) -> NDArray[np.float64]:
        """(20,) glove angles [rad] at time ``t_s`` (respilot's signs: spread positive toward the thumb)."""
        closure = 0.5 - 0.5 * np.cos(2.0 * math.pi * self._digit_hz * t_s + self._digit_phase)
        per_channel = np.repeat(closure, 4)
        swing = 0.5 + 0.5 * np.sin(2.0 * math.pi * self._spread_hz * t_s + self._spread_phase)
        flex = self._flex_lo + per_channel * (self._flex_hi - self._flex_lo)
        swung = self._swing_lo + swing * (self._swing_hi - self._swing_lo)
        return np.where(_SPREAD | _THUMB_CMC, swung, flex)

    def wrist_rotation(self, t_s: float) -> NDArray[np.float64]:
        """The palm frame's orientation in the glove's world frame at ``t_s`` (columns: palm x, y, z)."""
        wobble = 0.3 * math.sin(2.0 * math.pi * 0.15 * t_s)
        return self._rest @ _rotation(np.array([1.0, 0.0, 0.0]), wobble) @ _rotation(np.array([0.0, 1.0, 0.0]), 0.5 * wobble)

    def ergonomics_deg(self, angles_rad: NDArray[np.float64]) -> list[tuple[str, float]]:
        """The glove's (type name, value [deg]) pairs for ``angles_rad`` (its spread sign applied)."""
        reading = np.rad2deg(np.where(_SPREAD, self._sign * angles_rad, angles_rad))
        return [(name, float(value)) for name, value in zip(MANUS_NAMES, reading, strict=True)]

    def skeleton_positions_m(self, angles_rad: NDArray[np.float64], t_s: float) -> NDArray[np.float64]:
        """(25, 3) node positions in the world frame, node id order (hand, thumb x4, then 5 per finger)."""
        keypoints = self.hand.keypoints(angles_rad)
        metacarpals = self.hand.metacarpal_lengths_m
        palm = [keypoints[0], *keypoints[1:5]]
        for d, digit in enumerate(("index", "middle", "ring", "pinky")):
            mcp = keypoints[5 + 4 * d]
            cmc = mcp - metacarpals[digit] * mcp / np.linalg.norm(mcp)  # on the wrist -> MCP line
            palm.extend([cmc, *keypoints[5 + 4 * d : 9 + 4 * d]])
        local = np.array(palm)
        if self.side == "left":
            local[:, 0] *= -1.0  # a left hand is a mirrored right one (the palm frame's x flips)
        return np.asarray(self.wrist_position_m) + local @ self.wrist_rotation(t_s).T

    def raw_nodes(self, angles_rad: NDArray[np.float64], t_s: float) -> list[RawNode]:
        """The 25 raw skeleton nodes for ``angles_rad`` at ``t_s``."""
        positions = self.skeleton_positions_m(angles_rad, t_s)
        orientation = rotation_to_quaternion_xyzw(self.wrist_rotation(t_s))
        topology: list[tuple[int, str, str]] = [(0, "Invalid", "Hand")]  # (parent, joint type, chain type)
        for chain in FINGER_CHAINS:
            joints = ("MCP", "PIP", "DIP", "TIP") if chain == "Thumb" else ("MCP", "PIP", "IP", "DIP", "TIP")
            first = len(topology)
            topology.extend((0 if k == 0 else first + k - 1, joint, chain) for k, joint in enumerate(joints))
        return [
            RawNode(i, parent, joint, chain, (float(p[0]), float(p[1]), float(p[2])), orientation)
            for i, ((parent, joint, chain), p) in enumerate(zip(topology, positions, strict=True))
        ]

    def sample(self, t_s: float, seq: int | None = None) -> ManusSample:
        """What the glove sends at ``t_s``."""
        angles = self.angles_rad(t_s)
        nodes = self.raw_nodes(angles, t_s) if self.skeleton else None
        return ManusSample(self.side, self.ergonomics_deg(angles), nodes, float(t_s), seq)
