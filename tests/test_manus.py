"""A Manus glove sample as a frame: degrees to radians, the spread sign per side (a left glove mirrored), zero
offsets and the settings file, the raw skeleton's keypoints (tips where the TIP nodes are) and bad samples.
The sources (ROS 2 over Zenoh, JSON lines) and the live buffer: tests/test_manus_live.py.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from respilot.errors import ConfigError, HumanRangeError, InvalidInputError
from respilot.glove import GLOVE_CHANNELS, MANUS_NAMES
from respilot.hands.human import HumanHand
from respilot.live.glove_sim import SimulatedGlove
from respilot.live.jsonl import sample_from_json
from respilot.live.manus import ManusSample, ManusSettings, ergonomics_to_glove_angles, sample_to_frame
from respilot.live.manus_skeleton import KEYPOINT_NODES, skeleton_keypoints

TIPS = (4, 8, 12, 16, 20)
RATE_HZ = 120.0


def _ergonomics(values_deg: np.ndarray) -> dict[str, float]:
    return {name: float(v) for name, v in zip(MANUS_NAMES, values_deg, strict=True)}


# -- conversion -----------------------------------------------------------------------------------------


def test_degrees_become_radians_in_glove_order() -> None:
    values = np.linspace(-10.0, 40.0, 20)
    angles = ergonomics_to_glove_angles(_ergonomics(values), side="right")
    np.testing.assert_allclose(angles, np.deg2rad(values), rtol=0, atol=1e-15)
    # the vendor's pairs, a Left/Right prefix, IndexMCPSpread for IndexSpread, JSON's [name, value] lists
    pairs = [["Right" + n.replace("IndexSpread", "IndexMCPSpread"), v] for n, v in _ergonomics(values).items()]
    pairs.append(["ThumbMCPTwist", 99.0])  # a type this converter does not read is ignored
    sample = sample_from_json(json.dumps({"side": "Right", "ergonomics": pairs}))
    frame = sample_to_frame(sample, timestamp_s=3.0)
    assert frame.glove_angles_rad is not None
    np.testing.assert_allclose(frame.glove_angles_rad, np.deg2rad(values), rtol=0, atol=1e-15)
    assert frame.keypoints_palm_m is None and frame.timestamp_s == 3.0


def test_spread_sign_per_side_and_a_left_glove_mirrored() -> None:
    t_s = 1.3
    right, left = SimulatedGlove(side="right", seed=4).sample(t_s), SimulatedGlove(side="left", seed=4).sample(t_s)
    spread = [i for i, name in enumerate(GLOVE_CHANNELS) if name.endswith("spread")]
    r_deg, l_deg = (np.array([v for _, v in s.ergonomics]) for s in (right, left))
    np.testing.assert_allclose(l_deg[spread], -r_deg[spread])  # the left glove reads spread the other way
    np.testing.assert_allclose(np.delete(l_deg, spread), np.delete(r_deg, spread))
    frame_r = sample_to_frame(right, ManusSettings(side="right"), timestamp_s=t_s)
    frame_l = sample_to_frame(left, ManusSettings(side="left"), timestamp_s=t_s)
    assert frame_r.glove_angles_rad is not None and frame_l.glove_angles_rad is not None
    np.testing.assert_allclose(frame_l.glove_angles_rad, frame_r.glove_angles_rad, rtol=0, atol=1e-12)
    assert frame_r.keypoints_palm_m is not None and frame_l.keypoints_palm_m is not None
    np.testing.assert_allclose(frame_l.keypoints_palm_m, frame_r.keypoints_palm_m, rtol=0, atol=1e-12)
    # a right glove that reads spread the other way: only the spread channels flip
    flipped = sample_to_frame(right, ManusSettings(spread_sign_right=-1), timestamp_s=t_s).glove_angles_rad
    assert flipped is not None
    np.testing.assert_allclose(flipped[spread], -frame_r.glove_angles_rad[spread], rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.delete(flipped, spread), np.delete(frame_r.glove_angles_rad, spread), rtol=0, atol=0)


def test_zero_offsets_are_removed_before_the_sign(tmp_path: Path) -> None:
    values = np.full(20, 20.0)
    plain = ergonomics_to_glove_angles(_ergonomics(values), side="left")
    offsets = {"LeftIndexMCPStretch": 7.5, "index_mcp_spread": -4.0}  # a Manus name and a glove channel name
    path = tmp_path / "operator.yaml"
    path.write_text(f"side: left\nzero_offsets_deg: {json.dumps(offsets)}\nspread_sign: {{left: -1}}\n")
    settings = ManusSettings.load(path)
    assert settings.side == "left" and settings.spread_sign("left") == -1.0
    shifted = ergonomics_to_glove_angles(_ergonomics(values), side="left", settings=settings)
    delta = np.rad2deg(shifted - plain)
    i_flex, i_spread = GLOVE_CHANNELS.index("index_mcp_flex"), GLOVE_CHANNELS.index("index_mcp_spread")
    np.testing.assert_allclose(delta[i_flex], -7.5, atol=1e-12)
    np.testing.assert_allclose(delta[i_spread], -4.0, atol=1e-12)  # (20 + 4) * -1 - (20 * -1): the sign after the offset
    np.testing.assert_allclose(np.delete(delta, [i_flex, i_spread]), 0.0, atol=1e-12)
    as_json = tmp_path / "operator.json"
    as_json.write_text(json.dumps({"zero_offsets_deg": offsets}))
    assert ManusSettings.load(as_json, side="left").side == "left"  # the caller's side where the file names none
    np.testing.assert_array_equal(ManusSettings.load(as_json).offsets_deg, settings.offsets_deg)


@pytest.mark.parametrize(
    ("text", "suffix", "message"),
    [
        ("sides: left\n", ".yaml", "unknown setting.*sides"),
        ("spread_sign: {right: 2}\n", ".yaml", "spread_sign_right must be \\+1 or -1"),
        ("zero_offsets_deg: {IndexBend: 3}\n", ".yaml", "unknown channel 'IndexBend'"),
        ("zero_offsets_deg: {IndexSpread: .nan}\n", ".yaml", "IndexSpread must be a finite number"),
        ("side: [left\n", ".yaml", "not valid YAML"),
        ("{", ".json", "not valid JSON"),
        ("side = left", ".toml", "use a .yaml"),
    ],
)
def test_bad_settings_files_say_what_is_wrong(tmp_path: Path, text: str, suffix: str, message: str) -> None:
    path = tmp_path / f"settings{suffix}"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        ManusSettings.load(path)


def test_missing_settings_file() -> None:
    with pytest.raises(ConfigError, match="cannot read the glove settings /no/such.yaml"):
        ManusSettings.load("/no/such.yaml")


def test_tips_are_where_the_tip_nodes_are() -> None:
    hand = HumanHand(hand_length_m=0.18, hand_breadth_m=0.082)
    for side in ("right", "left"):
        glove = SimulatedGlove(side=side, seed=7, hand=hand)
        for t_s in (0.0, 0.7, 2.9):
            sample = glove.sample(t_s)
            frame = sample_to_frame(sample, ManusSettings(side=side), timestamp_s=t_s)
            assert frame.keypoints_palm_m is not None
            nodes = {(n.chain_type, n.joint_type): np.array(n.position_m) for n in sample.raw_nodes or ()}
            world_tips = np.array([nodes[(chain, "TIP")] for chain in ("Thumb", "Index", "Middle", "Ring", "Pinky")])
            tips = frame.keypoints_palm_m[list(TIPS)]
            # a rigid motion (mirrored for the left glove) keeps every distance between tips and to the wrist
            pairs_world = np.linalg.norm(world_tips[:, None] - world_tips[None], axis=-1)
            np.testing.assert_allclose(np.linalg.norm(tips[:, None] - tips[None], axis=-1), pairs_world, rtol=0, atol=1e-12)
            to_wrist = np.linalg.norm(world_tips - nodes[("Hand", "Invalid")], axis=-1)
            np.testing.assert_allclose(np.linalg.norm(tips, axis=-1), to_wrist, rtol=0, atol=1e-12)
            # and they are exactly the operator's model tips the glove measured
            model = hand.keypoints(glove.angles_rad(t_s))
            np.testing.assert_allclose(frame.keypoints_palm_m, model, rtol=0, atol=1e-12)


def test_node_map_covers_the_21_keypoints_once() -> None:
    assert len(KEYPOINT_NODES) == 21
    assert KEYPOINT_NODES[4] == ("thumb_tip", "Thumb", ("TIP",)) and KEYPOINT_NODES[5] == ("index_mcp", "Index", ("PIP",))
    assert KEYPOINT_NODES[3] == ("thumb_ip", "Thumb", ("DIP", "IP"))
    nodes = SimulatedGlove().sample(0.2).raw_nodes
    assert nodes is not None and len(nodes) == 25
    points = skeleton_keypoints(nodes)
    by_id = {n.node_id: np.array(n.position_m) for n in nodes}
    np.testing.assert_array_equal(points[TIPS[1]], by_id[9])  # index TIP: node 9 (hand 0, thumb 1-4, index 5-9)


def _sample(**changes: Any) -> ManusSample:
    base = SimulatedGlove(seed=1).sample(0.5)
    return ManusSample(**{**{f: getattr(base, f) for f in ("side", "ergonomics", "raw_nodes", "t_source_s", "seq")}, **changes})


_ERGONOMICS = list(_sample().ergonomics)
_NODES = list(_sample().raw_nodes or ())
_BAD_SAMPLES = [
    ({"ergonomics": [p for p in _ERGONOMICS if p[0] != "RingPIPStretch"]}, InvalidInputError, "lacks RingPIPStretch"),
    (
        {"ergonomics": [(n, math.nan if n == "PinkySpread" else v) for n, v in _ERGONOMICS]},
        InvalidInputError,
        "PinkySpread is nan",
    ),
    ({"ergonomics": [*_ERGONOMICS, ("ThumbMCPStretch", 1.0)]}, InvalidInputError, "ThumbMCPStretch given twice"),
    ({"ergonomics": [(n, math.degrees(v)) for n, v in _ERGONOMICS]}, HumanRangeError, "far outside"),
    ({"side": "Left"}, InvalidInputError, "a left glove, but the settings expect the right one"),
    ({"side": "Both"}, InvalidInputError, "a glove side is 'Right' or 'Left', got 'Both'"),
    ({"raw_nodes": [n for n in _NODES if n.node_id != 9]}, InvalidInputError, "the Index TIP node \\(index_tip\\) is missing"),
    ({"raw_nodes": [*_NODES, _NODES[9]]}, InvalidInputError, "node id 9 appears twice"),
]


@pytest.mark.parametrize(("changes", "error", "message"), _BAD_SAMPLES)
def test_bad_glove_samples_name_what_is_wrong(changes: dict[str, Any], error: type[Exception], message: str) -> None:
    with pytest.raises(error, match=message):
        sample_to_frame(_sample(**changes), ManusSettings(side="right"), timestamp_s=0.0)


def test_a_broken_chain_and_a_non_finite_node() -> None:
    nodes = list(_sample().raw_nodes or ())
    nodes[8] = type(nodes[8])(8, 2, nodes[8].joint_type, "Index", nodes[8].position_m)  # index DIP under a thumb node
    with pytest.raises(InvalidInputError, match="Index DIP node 8 has parent 2, expected the IP node 7"):
        sample_to_frame(_sample(raw_nodes=nodes), timestamp_s=0.0)
    nodes = list(_sample().raw_nodes or ())
    nodes[14] = type(nodes[14])(14, 13, "TIP", "Middle", (0.0, math.inf, 0.0))
    with pytest.raises(InvalidInputError, match="node 14 \\(Middle TIP, middle_tip\\) has position"):
        sample_to_frame(_sample(raw_nodes=nodes), timestamp_s=0.0)


def test_a_mirrored_skeleton_is_refused_or_unmirrored() -> None:
    glove = SimulatedGlove(seed=2)
    flex = [(GLOVE_CHANNELS.index(f"{d}_mcp_flex"), GLOVE_CHANNELS.index(f"{d}_pip_flex")) for d in ("index", "middle", "ring")]
    t_s = next(t for t in np.arange(0.0, 20.0, 0.05) if all(glove.angles_rad(t)[[m, p]].sum() > np.deg2rad(70) for m, p in flex))
    sample = glove.sample(float(t_s))
    nodes = [
        type(n)(n.node_id, n.parent_node_id, n.joint_type, n.chain_type, (-n.position_m[0], *n.position_m[1:]))
        for n in sample.raw_nodes or ()
    ]
    mirrored = _sample(raw_nodes=nodes, ergonomics=sample.ergonomics)
    with pytest.raises(InvalidInputError, match="raw_nodes look mirrored: [34] curled fingers .* set skeleton_mirrored: true"):
        sample_to_frame(mirrored, timestamp_s=0.0)
    frame = sample_to_frame(mirrored, ManusSettings(skeleton_mirrored=True), timestamp_s=0.0)
    assert frame.keypoints_palm_m is not None
    np.testing.assert_allclose(frame.keypoints_palm_m, HumanHand().keypoints(glove.angles_rad(float(t_s))), rtol=0, atol=1e-12)
