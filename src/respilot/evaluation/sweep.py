"""The workspace sweep: a long, deterministic trajectory through the whole human hand workspace.

The paper had each operator mimic a video of a hand moving through its workspace several times in a
row. This is the synthetic counterpart, generated from the operator's own hand and habits (see
:class:`~respilot.evaluation.operators.OperatorProfile`): each pass visits, in a seeded order, every
finger's full flexion and extension, spreading and closing the fingers, a circumduction of the thumb
around its CMC range, the thumb's own flexion across the palm and extension out to the side, the thumb
opposing each fingertip with the finger curled in (near the palm) and
nearly straight (far from it), fists and the flat hand. Transitions are minimum-jerk, the DIP follows
the PIP with the operator's coupling, the operator's personal range of motion applies, and tremor
(8-12 Hz) plus slow drift are added. The pinches are solved on the operator's own hand by a rule of
this module (finger curled to a fraction of its range, thumb brought to the fingertip), not taken
from the calibration poses: calibration and evaluation data stay separate.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from respilot.evaluation.operators import OperatorProfile
from respilot.glove import DIGIT_SLICES, GLOVE_CHANNELS, HUMAN_RANGE_RAD, N_GLOVE_ANGLES

RATE_HZ = 100.0
_TIPS = {"index": 8, "middle": 12, "ring": 16, "pinky": 20}
_FINGERS = ("index", "middle", "ring", "pinky")
_LOW, _HIGH = HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1]


def _c(name: str) -> int:
    return GLOVE_CHANNELS.index(name)


def _relaxed() -> NDArray[np.float64]:
    angles = np.zeros(N_GLOVE_ANGLES)
    angles[DIGIT_SLICES["thumb"]] = np.deg2rad([10, 5, 15, 10])
    for finger in _FINGERS:
        angles[DIGIT_SLICES[finger]] = np.deg2rad([0, 20, 25, 15])
    return angles


def _curl(angles: NDArray[np.float64], finger: str, fraction: float, coupling: float, *, mcp_share: float = 1.0) -> None:
    """Flex one finger to ``fraction`` of its range (DIP = coupling x PIP)."""
    s = DIGIT_SLICES[finger].start
    angles[s + 1] = mcp_share * fraction * _HIGH[s + 1]
    angles[s + 2] = fraction * _HIGH[s + 2]
    angles[s + 3] = min(coupling * angles[s + 2], _HIGH[s + 3])


def _opposition(profile: OperatorProfile, finger: str, mcp: float, pip: float) -> NDArray[np.float64]:
    """The thumb brought to the tip of ``finger`` (MCP and PIP flexed to these fractions of their
    range, DIP coupled), on the operator's own hand."""
    hand = profile.operator.hand
    base = _relaxed()
    _curl(base, finger, pip, profile.dip_coupling, mcp_share=mcp / pip)
    thumb = np.arange(4)

    def gap(x: NDArray[np.float64]) -> NDArray[np.float64]:
        angles = base.copy()
        angles[thumb] = x
        keypoints = hand.keypoints(angles)
        distance = np.linalg.norm(keypoints[4] - keypoints[_TIPS[finger]])
        return np.r_[(distance - 0.012) / 0.01, 0.02 * (x - base[thumb])]

    # A few starts across the thumb's range: a single local solve can stop short of a reachable tip.
    starts = [base[thumb] + np.deg2rad(offset) for offset in ([-10, 20, 30, 20], [20, 30, 50, 10], [-20, 30, 60, 30])]
    solutions = [
        least_squares(gap, np.clip(start, _LOW[thumb], _HIGH[thumb]), bounds=(_LOW[thumb], _HIGH[thumb]), xtol=1e-8)
        for start in starts
    ]
    base[thumb] = min(solutions, key=lambda solution: solution.cost).x
    return base


def _pass_keyframes(profile: OperatorProfile, rng: np.random.Generator) -> list[NDArray[np.float64]]:
    reach, coupling = profile.reach, profile.dip_coupling
    segments: list[list[NDArray[np.float64]]] = []
    flat = np.zeros(N_GLOVE_ANGLES)
    for position, finger in enumerate(_FINGERS):  # flexion and extension of each finger
        flexed, extended = _relaxed(), _relaxed()
        amount = reach * rng.uniform(0.9, 1.0)
        _curl(flexed, finger, amount, coupling)
        for other_position, other in enumerate(_FINGERS):  # the neighbours follow (enslaving)
            distance = abs(other_position - position)
            if distance:
                _curl(flexed, other, max(amount * profile.enslaving / distance, 0.15), coupling)
        s = DIGIT_SLICES[finger].start
        extended[s + 1 : s + 4] = [reach * _LOW[s + 1] * rng.uniform(0.5, 0.8), 0.0, reach * _LOW[s + 3]]
        table = _relaxed()
        table[s + 1 : s + 4] = [reach * _HIGH[s + 1], 0.05, 0.0]
        segments.append([flexed, extended, table, _relaxed()])
    spread, closed = flat.copy(), flat.copy()  # spreading and closing the fingers
    for finger in _FINGERS:
        s = DIGIT_SLICES[finger].start
        toward_thumb = finger in ("index", "middle")
        spread[s] = reach * (_HIGH[s] if toward_thumb else _LOW[s])
        closed[s] = reach * (_LOW[s] if toward_thumb else _HIGH[s]) * 0.5
    spread[_c("thumb_cmc_spread")] = reach * _HIGH[_c("thumb_cmc_spread")]
    segments.append([spread, closed, flat])
    circle = []  # thumb circumduction around its CMC range, MCP and IP half flexed
    for angle in np.linspace(0, 2 * np.pi, 9)[:-1] + rng.uniform(0, np.pi / 4):
        pose = _relaxed()
        cmc_spread, cmc_flex = _c("thumb_cmc_spread"), _c("thumb_cmc_flex")
        pose[cmc_spread] = np.interp(np.cos(angle), [-1, 1], [reach * _LOW[cmc_spread], reach * _HIGH[cmc_spread]])
        pose[cmc_flex] = np.interp(np.sin(angle), [-1, 1], [reach * _LOW[cmc_flex], reach * _HIGH[cmc_flex]])
        pose[_c("thumb_mcp_flex")] = 0.5 * _HIGH[_c("thumb_mcp_flex")]
        pose[_c("thumb_ip_flex")] = 0.4 * _HIGH[_c("thumb_ip_flex")]
        circle.append(pose)
    segments.append(circle)
    thumb = DIGIT_SLICES["thumb"]  # the thumb's own flexion (across the palm, to its base) and extension (out to the side)
    thumb_flexed, thumb_extended = _relaxed(), _relaxed()
    thumb_flexed[thumb] = reach * np.array([_LOW[thumb.start], *_HIGH[thumb.start + 1 : thumb.stop]])
    thumb_extended[thumb] = reach * np.array([_HIGH[thumb.start], *_LOW[thumb.start + 1 : thumb.stop]])
    segments.append([thumb_flexed, _relaxed(), thumb_extended, _relaxed()])
    for finger in ("index", "middle", "ring", "pinky"):  # opposition and pinches, near and far from the palm
        near = _opposition(profile, finger, 0.6 * reach, 0.75 * reach)  # finger curled in
        far = _opposition(profile, finger, 0.95, 0.15)  # finger nearly straight, bent at the knuckle to meet the thumb
        segments.append([near, _relaxed(), far, _relaxed()])
    fist = flat.copy()  # fists and the flat hand
    for finger in _FINGERS:
        _curl(fist, finger, reach, coupling)
    fist[DIGIT_SLICES["thumb"]] = [
        -0.1,
        reach * _HIGH[_c("thumb_cmc_flex")],
        0.7 * _HIGH[_c("thumb_mcp_flex")],
        0.6 * _HIGH[_c("thumb_ip_flex")],
    ]
    segments.append([fist, flat, fist, _relaxed()])
    order = rng.permutation(len(segments))
    return [pose for index in order for pose in segments[index]]


def _asynchronous_progress(n: int, asynchrony: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """(n, 20) minimum-jerk progress of one transition, each joint on its own schedule.

    People do not move all joints of a hand in lockstep: each joint moves for about the nominal
    duration of the transition but starts up to ``asynchrony`` of it late (proximal and distal joints
    start tens of milliseconds apart in reaching and grasping), so a transition lasts up to
    ``1 + asynchrony`` times the nominal duration and no joint moves faster than it would in lockstep.
    The DIP keeps the PIP's schedule (they are coupled).
    """
    u = np.arange(1, n + 1)[:, None] / n
    span = np.minimum(rng.uniform(0.9, 1.1, N_GLOVE_ANGLES) / (1.0 + asynchrony), 1.0)
    lag = rng.uniform(0.0, 1.0, N_GLOVE_ANGLES) * (1.0 - span)
    for finger in _FINGERS:
        pip = DIGIT_SLICES[finger].start + 2
        lag[pip + 1], span[pip + 1] = lag[pip], span[pip]
    s = np.clip((u - lag) / span, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def workspace_sweep(
    profile: OperatorProfile, *, passes: int = 3, seed: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(t_s, glove_angles_rad)`` of the operator's sweep: (T,) and (T, 20), T >= 5,000 for 3 passes."""
    rng = np.random.default_rng([seed, profile.operator.seed, 7])
    keyframes = [np.zeros(N_GLOVE_ANGLES)]
    matching_error_rad = np.deg2rad(profile.operator.matching_error_deg)
    for _ in range(passes):
        for pose in _pass_keyframes(profile, rng):
            jitter = 1.0 + rng.uniform(-0.08, 0.08, N_GLOVE_ANGLES)  # no two passes alike
            error = rng.normal(scale=matching_error_rad, size=N_GLOVE_ANGLES)  # copying a video, as copying a pose
            keyframes.append(np.clip(pose * jitter + error, _LOW, _HIGH))
    segments = [keyframes[0][None]]
    for start, end in itertools.pairwise(keyframes):
        seconds = rng.uniform(0.3, 0.55) / profile.pace
        n = max(int(seconds * (1.0 + profile.asynchrony) * RATE_HZ), 2)
        s = _asynchronous_progress(n, profile.asynchrony, rng)
        hold = int(rng.integers(3, 15))
        segments.append(start + s * (end - start))
        segments.append(np.repeat(end[None], hold, axis=0))
    angles = np.vstack(segments)
    t_s = np.arange(angles.shape[0]) / RATE_HZ
    tremor_frequency = rng.uniform(8.0, 12.0, N_GLOVE_ANGLES)
    drift_frequency = rng.uniform(0.2, 1.0, N_GLOVE_ANGLES)
    phases = rng.uniform(0, 2 * np.pi, (2, N_GLOVE_ANGLES))
    noise = np.deg2rad(profile.tremor_deg) * np.sin(2 * np.pi * tremor_frequency * t_s[:, None] + phases[0])
    noise += np.deg2rad(1.5) * np.sin(2 * np.pi * drift_frequency * t_s[:, None] + phases[1])
    personal = np.array([profile.operator.personal(a) for a in angles + noise])
    return t_s, np.clip(personal, _LOW, _HIGH)
