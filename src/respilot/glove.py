"""The 20-channel glove joint layout (Manus ergonomics order) and its human range of motion.

This is the angle side of a :class:`~respilot.frames.HandFrame`: the order, names and signs of the
20 glove angles every module reads, the human range of motion they are checked against, and the
converter from Manus ergonomics data (degrees, vendor names) into it.

Layout, per digit, four channels in this order (the Manus ergonomics data):
thumb: CMC spread (abduction), CMC flexion, MCP flexion, IP flexion;
index, middle, ring, pinky: MCP spread, MCP flexion, PIP flexion, DIP flexion.
Flexion is positive toward the palm. Spread is positive toward the thumb side of the hand for every
digit (a fixed lateral direction, so a mirrored left hand reads the same as a right hand).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from respilot.errors import HumanRangeError, InvalidInputError, UnknownNameError

DIGITS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")
THUMB_CHANNELS: tuple[str, ...] = ("cmc_spread", "cmc_flex", "mcp_flex", "ip_flex")
FINGER_CHANNELS: tuple[str, ...] = ("mcp_spread", "mcp_flex", "pip_flex", "dip_flex")

GLOVE_CHANNELS: tuple[str, ...] = tuple(
    f"{digit}_{channel}" for digit in DIGITS for channel in (THUMB_CHANNELS if digit == "thumb" else FINGER_CHANNELS)
)
"""The 20 channel names in glove order, e.g. ``thumb_cmc_spread`` ... ``pinky_dip_flex``."""

N_GLOVE_ANGLES = len(GLOVE_CHANNELS)

DIGIT_SLICES: dict[str, slice] = {digit: slice(4 * i, 4 * i + 4) for i, digit in enumerate(DIGITS)}
"""Glove channels of each digit: ``angles[DIGIT_SLICES['index']]`` are the four index angles."""

# Human range of motion in degrees (textbook clinical ranges: MCP -45..90, PIP 0..100, DIP -10..90, thumb CMC,
# MCP and IP as below), in the glove's sign convention.
# Index and middle abduct toward the thumb (positive spread); ring and pinky abduct away from it.
_HUMAN_RANGE_DEG: dict[str, tuple[float, float]] = {
    "thumb_cmc_spread": (-30.0, 60.0),
    "thumb_cmc_flex": (-25.0, 35.0),
    "thumb_mcp_flex": (-10.0, 80.0),
    "thumb_ip_flex": (-15.0, 80.0),
    "index_mcp_spread": (-15.0, 42.0),
    "middle_mcp_spread": (-8.0, 35.0),
    "ring_mcp_spread": (-20.0, 14.0),
    "pinky_mcp_spread": (-32.0, 15.0),
}
for _digit in DIGITS[1:]:
    _HUMAN_RANGE_DEG[f"{_digit}_mcp_flex"] = (-45.0, 90.0)
    _HUMAN_RANGE_DEG[f"{_digit}_pip_flex"] = (0.0, 100.0)
    _HUMAN_RANGE_DEG[f"{_digit}_dip_flex"] = (-10.0, 90.0)

HUMAN_RANGE_RAD: NDArray[np.float64] = np.deg2rad(np.array([_HUMAN_RANGE_DEG[name] for name in GLOVE_CHANNELS]))
"""(20, 2) lower and upper human range of motion per glove channel [rad]."""

RANGE_MARGIN_RAD = 0.5
"""How far past the human range an angle may go before it is rejected as a glitch [rad] (about 29 deg).

Gloves drift and operators differ, so angles somewhat outside the textbook range are normal; an angle
half a radian beyond it is a sensor fault, a unit mix-up (degrees given as radians) or a wrong channel.
"""


def validate_glove_angles(angles_rad: object) -> NDArray[np.float64]:
    """Return ``angles_rad`` as a (20,) float array, or raise naming the offending channel.

    Raises:
        InvalidInputError: wrong length or a non-finite value.
        HumanRangeError: an angle more than :data:`RANGE_MARGIN_RAD` outside the human range.
    """
    angles = np.asarray(angles_rad, dtype=np.float64)
    if angles.shape != (N_GLOVE_ANGLES,):
        raise InvalidInputError(f"glove angles must have shape ({N_GLOVE_ANGLES},), got {angles.shape}")
    finite = np.isfinite(angles)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise InvalidInputError(f"glove angle {GLOVE_CHANNELS[i]} is {angles[i]} (not finite)")
    low = HUMAN_RANGE_RAD[:, 0] - RANGE_MARGIN_RAD
    high = HUMAN_RANGE_RAD[:, 1] + RANGE_MARGIN_RAD
    bad = (angles < low) | (angles > high)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise HumanRangeError(
            f"glove angle {GLOVE_CHANNELS[i]} = {angles[i]:.4g} rad ({np.rad2deg(angles[i]):.1f} deg) is far outside "
            f"the human range [{np.rad2deg(HUMAN_RANGE_RAD[i, 0]):.0f}, {np.rad2deg(HUMAN_RANGE_RAD[i, 1]):.0f}] deg "
            "(are the angles in degrees?)"
        )
    return angles


# Manus ergonomics type names per glove channel, and accepted aliases.
_MANUS_DIGITS = {"thumb": "Thumb", "index": "Index", "middle": "Middle", "ring": "Ring", "pinky": "Pinky"}
_MANUS_SUFFIX_THUMB = ("MCPSpread", "MCPStretch", "PIPStretch", "DIPStretch")
_MANUS_SUFFIX_FINGER = ("Spread", "MCPStretch", "PIPStretch", "DIPStretch")
MANUS_NAMES: tuple[str, ...] = tuple(
    _MANUS_DIGITS[digit] + suffix
    for digit in DIGITS
    for suffix in (_MANUS_SUFFIX_THUMB if digit == "thumb" else _MANUS_SUFFIX_FINGER)
)
"""Manus ergonomics type names in glove order (``ThumbMCPSpread`` ... ``PinkyDIPStretch``)."""

_MANUS_INDEX: dict[str, int] = {name: i for i, name in enumerate(MANUS_NAMES)}
for _digit in DIGITS[1:]:
    _MANUS_INDEX[_MANUS_DIGITS[_digit] + "MCPSpread"] = _MANUS_INDEX[_MANUS_DIGITS[_digit] + "Spread"]
_SPREAD_CHANNELS = np.array([name.endswith("spread") for name in GLOVE_CHANNELS])


def manus_ergonomics_to_glove_angles(
    ergonomics_deg: Mapping[str, float] | Sequence[tuple[str, float]] | Sequence[float],
    *,
    side: str = "right",
    spread_toward_thumb_sign: float = 1.0,
) -> NDArray[np.float64]:
    """Convert Manus ergonomics data (degrees) to the 20 glove angles (radians, respilot signs).

    Args:
        ergonomics_deg: the 20 values in Manus order, or (type name, value) pairs / a mapping by
            type name as the vendor's ROS 2 message carries them. Names may carry a ``Left``/``Right``
            prefix; ``IndexMCPSpread`` is accepted for ``IndexSpread``.
        side: ``"right"`` or ``"left"``. Manus mirrors the spread sign between gloves; a left glove's
            spread is negated so that both read "positive toward the thumb".
        spread_toward_thumb_sign: +1 if the right glove reports spread toward the thumb as positive,
            -1 if the other way (check once with your glove by spreading the index finger).

    Returns:
        (20,) angles in radians, validated by :func:`validate_glove_angles`.
    """
    if side not in ("right", "left"):
        raise InvalidInputError(f"side must be 'right' or 'left', got {side!r}")
    values = np.full(N_GLOVE_ANGLES, np.nan)
    items: Sequence[tuple[str, float]] | None = None
    if isinstance(ergonomics_deg, Mapping):
        items = list(ergonomics_deg.items())
    elif len(ergonomics_deg) > 0 and isinstance(ergonomics_deg[0], tuple):
        items = ergonomics_deg  # type: ignore[assignment]
    if items is None:
        flat = np.asarray(ergonomics_deg, dtype=np.float64)
        if flat.shape != (N_GLOVE_ANGLES,):
            raise InvalidInputError(f"Manus ergonomics must have {N_GLOVE_ANGLES} values, got shape {flat.shape}")
        values = flat.copy()
    else:
        seen = np.zeros(N_GLOVE_ANGLES, dtype=bool)
        for name, value in items:
            key = name.removeprefix("Left").removeprefix("Right")
            if key not in _MANUS_INDEX:
                raise UnknownNameError("Manus ergonomics type", name, MANUS_NAMES)
            values[_MANUS_INDEX[key]] = float(value)
            seen[_MANUS_INDEX[key]] = True
        missing = [MANUS_NAMES[i] for i in np.flatnonzero(~seen)]
        if missing:
            raise InvalidInputError(f"Manus ergonomics data lacks {', '.join(missing)}")
    radians = np.deg2rad(values)
    sign = spread_toward_thumb_sign * (1.0 if side == "right" else -1.0)
    radians[_SPREAD_CHANNELS] *= sign
    return validate_glove_angles(radians)
