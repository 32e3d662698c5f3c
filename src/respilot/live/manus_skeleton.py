"""A Manus glove's raw skeleton (25 nodes) as the 21 MediaPipe keypoints, fingertips measured.

Where this sits: :func:`respilot.live.manus.sample_to_frame` calls :func:`skeleton_keypoints` when a glove
sample carries its raw skeleton, and canonicalises the result with
:meth:`~respilot.frames.HandFrame.from_keypoints`, so keypoint retargeters (HKVM) see the glove's measured
fingertips while angle-based stages read the ergonomics angles.

The vendor's raw skeleton has 25 nodes: one ``Hand`` node (the wrist, root of the tree), four ``Thumb``
nodes and five nodes on each of ``Index``, ``Middle``, ``Ring`` and ``Pinky``. Each node sits at the
proximal end of its bone, and its ``joint_type`` string names the bone the vendor's SDK puts there, not the
anatomical joint: ``MCP`` is the metacarpal (its node is at the CMC joint), ``PIP`` the proximal phalanx
(at the MCP joint), ``IP`` the intermediate phalanx (at the PIP joint), ``DIP`` the distal phalanx (at the
DIP joint) and ``TIP`` the fingertip. The thumb has no intermediate phalanx: its distal phalanx comes as
``DIP`` (some gloves report it as ``IP``; exactly one of the two must be present). The map, in MediaPipe
order (:data:`KEYPOINT_NODES`):

- ``wrist``: the ``Hand`` chain's only node (its joint type is not read);
- ``thumb_cmc``, ``thumb_mcp``, ``thumb_ip``, ``thumb_tip``: the ``Thumb`` nodes ``MCP``, ``PIP``, ``DIP``
  (or ``IP``), ``TIP``;
- ``<finger>_mcp``, ``_pip``, ``_dip``, ``_tip`` for index, middle, ring and pinky: the ``Index``,
  ``Middle``, ``Ring``, ``Pinky`` nodes ``PIP``, ``IP``, ``DIP``, ``TIP``. A finger's ``MCP`` node (at its
  CMC joint) is no keypoint.

Checks, each raising :class:`~respilot.errors.InvalidInputError` naming the node: a keypoint's node missing
or present twice, two nodes with one id, a non-finite position, and a chain whose nodes are not linked
parent to child (``parent_node_id``) in this order. Nodes of other chains (arm, body) are ignored.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.frames import KEYPOINT_NAMES, N_KEYPOINTS

__all__ = ["FINGER_CHAINS", "KEYPOINT_NODES", "N_RAW_NODES", "RawNode", "skeleton_keypoints"]

N_RAW_NODES = 25
"""Nodes in a glove's raw skeleton: the hand, 4 thumb and 4 x 5 finger nodes."""

FINGER_CHAINS: tuple[str, ...] = ("Thumb", "Index", "Middle", "Ring", "Pinky")
"""The vendor's chain types of the five digits, in MediaPipe order."""

_THUMB_JOINTS: tuple[tuple[str, ...], ...] = (("MCP",), ("PIP",), ("DIP", "IP"), ("TIP",))
_FINGER_JOINTS: tuple[tuple[str, ...], ...] = (("PIP",), ("IP",), ("DIP",), ("TIP",))

KEYPOINT_NODES: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("wrist", "Hand", ()),
    *(
        (KEYPOINT_NAMES[1 + 4 * d + k], chain, joints)
        for d, chain in enumerate(FINGER_CHAINS)
        for k, joints in enumerate(_THUMB_JOINTS if chain == "Thumb" else _FINGER_JOINTS)
    ),
)
"""Per keypoint (MediaPipe order): its name, the node's chain type and the joint types that may carry it."""


@dataclass(frozen=True, slots=True)
class RawNode:
    """One node of a glove's raw skeleton.

    Attributes:
        node_id: the node's id; parent_node_id: its parent's (the root points at itself).
        joint_type: ``MCP``, ``PIP``, ``IP``, ``DIP`` or ``TIP`` (the vendor's bone names, see the module).
        chain_type: ``Hand``, ``Thumb``, ``Index``, ``Middle``, ``Ring`` or ``Pinky``.
        position_m: (x, y, z) in the glove's frame [m].
        orientation_xyzw: the node's orientation quaternion (x, y, z, w) in the glove's frame.
    """

    node_id: int
    parent_node_id: int
    joint_type: str
    chain_type: str
    position_m: tuple[float, float, float]
    orientation_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


def _pick(nodes: Sequence[RawNode], chain: str, joints: tuple[str, ...], keypoint: str) -> RawNode:
    found = [n for n in nodes if n.chain_type == chain and (not joints or n.joint_type in joints)]
    what = f"the {chain} node" if not joints else f"the {chain} {' or '.join(joints)} node"
    if not found:
        present = sorted({n.chain_type for n in nodes})
        raise InvalidInputError(
            f"raw_nodes: incomplete skeleton: {what} ({keypoint}) is missing "
            f"({len(nodes)} nodes, chains {', '.join(present) or 'none'})"
        )
    if len(found) > 1:
        ids = ", ".join(str(n.node_id) for n in found)
        raise InvalidInputError(f"raw_nodes: {what} ({keypoint}) appears {len(found)} times (node ids {ids})")
    return found[0]


def skeleton_keypoints(nodes: Sequence[RawNode]) -> NDArray[np.float64]:
    """The 21 keypoints (MediaPipe order) of a raw skeleton, in the glove's frame [m] (not canonicalised).

    Raises:
        InvalidInputError: a missing or doubled node, a duplicate id, a non-finite position, a broken chain.
    """
    ids: dict[int, RawNode] = {}
    for node in nodes:
        if node.node_id in ids:
            raise InvalidInputError(f"raw_nodes: node id {node.node_id} appears twice")
        ids[node.node_id] = node
    picked = [_pick(nodes, chain, joints, name) for name, chain, joints in KEYPOINT_NODES]
    for name, node in zip(KEYPOINT_NAMES, picked, strict=True):
        if len(node.position_m) != 3 or not all(math.isfinite(v) for v in node.position_m):
            raise InvalidInputError(
                f"raw_nodes: node {node.node_id} ({node.chain_type} {node.joint_type}, {name}) "
                f"has position {list(node.position_m)}"
            )
    for d in range(len(FINGER_CHAINS)):
        chain = picked[1 + 4 * d : 5 + 4 * d]
        for parent, child in itertools.pairwise(chain):
            if child.parent_node_id != parent.node_id:
                raise InvalidInputError(
                    f"raw_nodes: {child.chain_type} {child.joint_type} node {child.node_id} has parent "
                    f"{child.parent_node_id}, expected the {parent.joint_type} node {parent.node_id}"
                )
    points = np.array([node.position_m for node in picked], dtype=np.float64)
    assert points.shape == (N_KEYPOINTS, 3)
    return points
