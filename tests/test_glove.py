"""Manus ergonomics -> glove angles."""

from __future__ import annotations

import numpy as np
import pytest

from respilot.errors import InvalidInputError, UnknownNameError
from respilot.glove import GLOVE_CHANNELS, MANUS_NAMES, manus_ergonomics_to_glove_angles


def manus_values() -> np.ndarray:
    values = np.linspace(-5.0, 40.0, 20)
    values[GLOVE_CHANNELS.index("index_mcp_spread")] = 10.0
    return values


def test_sequence_pairs_and_mapping_agree() -> None:
    values = manus_values()
    pairs = list(zip(MANUS_NAMES, values, strict=True))
    from_list = manus_ergonomics_to_glove_angles(values)
    np.testing.assert_allclose(from_list, np.deg2rad(values))
    np.testing.assert_allclose(manus_ergonomics_to_glove_angles(pairs[::-1]), from_list)
    prefixed = {"Right" + name: value for name, value in pairs}
    prefixed["RightIndexMCPSpread"] = prefixed.pop("RightIndexSpread")
    np.testing.assert_allclose(manus_ergonomics_to_glove_angles(prefixed), from_list)


def test_left_glove_spread_is_mirrored() -> None:
    values = manus_values()
    right = manus_ergonomics_to_glove_angles(values)
    left = manus_ergonomics_to_glove_angles(values, side="left")
    spread = [i for i, name in enumerate(GLOVE_CHANNELS) if name.endswith("spread")]
    flex = [i for i in range(20) if i not in spread]
    np.testing.assert_allclose(left[spread], -right[spread])
    np.testing.assert_allclose(left[flex], right[flex])
    assert left[GLOVE_CHANNELS.index("index_mcp_spread")] == pytest.approx(-np.deg2rad(10.0))


def test_bad_manus_data() -> None:
    with pytest.raises(UnknownNameError, match="unknown Manus ergonomics type 'ThumbTwist'"):
        manus_ergonomics_to_glove_angles([("ThumbTwist", 1.0)] + list(zip(MANUS_NAMES, manus_values(), strict=True)))
    with pytest.raises(InvalidInputError, match="lacks PinkyDIPStretch"):
        manus_ergonomics_to_glove_angles(list(zip(MANUS_NAMES[:-1], manus_values()[:-1], strict=True)))
    with pytest.raises(InvalidInputError, match="20 values"):
        manus_ergonomics_to_glove_angles(manus_values()[:10])
    values = manus_values()
    values[5] = 900.0
    with pytest.raises(InvalidInputError, match="index_mcp_flex"):
        manus_ergonomics_to_glove_angles(values)
    with pytest.raises(InvalidInputError, match="side must be"):
        manus_ergonomics_to_glove_angles(manus_values(), side="middle")
