"""Hand description files: the small YAML beside a URDF that says how respilot reads a robot hand.

A description declares the joint order every configuration vector uses, optional narrower limits,
which joints form each finger, the named keypoints (a URDF frame plus an optional offset, and the
human keypoint each one corresponds to) and which keypoint is each finger's tip. Nothing in the
retargeters is specific to one hand: a new hand is a URDF plus one of these files. This module only
parses and validates; :mod:`respilot.hands.robot` builds the kinematic model from it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from respilot.errors import HandDescriptionError
from respilot.frames import KEYPOINT_NAMES
from respilot.glove import DIGITS

SCHEMA_VERSION = 1
_TOP_KEYS = {"schema", "name", "urdf", "side", "palm_frame", "joints", "limits", "fingers", "tip_convention", "keypoints"}
_KEYPOINT_KEYS = {"frame", "offset_m", "human", "finger"}


@dataclass(frozen=True)
class KeypointSpec:
    """A robot keypoint: a point fixed in a URDF frame.

    Attributes:
        name: keypoint name (``"index_tip"``).
        frame: URDF link or frame it is attached to.
        offset_m: position in that frame [m].
        human: the corresponding human keypoint (MediaPipe name) or None.
        finger: the finger whose tip this is, or None.
    """

    name: str
    frame: str
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    human: str | None = None
    finger: str | None = None


@dataclass(frozen=True)
class HandDescription:
    """A validated hand description (see the module docstring)."""

    name: str
    urdf_path: Path
    side: str
    palm_frame: str
    joint_names: tuple[str, ...]
    limits_rad: Mapping[str, tuple[float, float]]
    fingers: Mapping[str, tuple[str, ...]]
    keypoints: tuple[KeypointSpec, ...]
    tip_convention: str

    @classmethod
    def from_yaml(cls, path: str | Path, urdf_path: str | Path | None = None) -> HandDescription:
        """Load and validate a description file; ``urdf_path`` overrides the file's ``urdf`` entry."""
        path = Path(path)
        try:
            raw = yaml.safe_load(path.read_text())
        except FileNotFoundError:
            raise HandDescriptionError(f"hand description {path} does not exist") from None
        except yaml.YAMLError as error:
            raise HandDescriptionError(f"hand description {path} is not valid YAML: {error}") from None
        return cls.from_dict(raw, base_dir=path.parent, source=str(path), urdf_path=urdf_path)

    @classmethod
    def from_dict(
        cls,
        raw: Any,
        *,
        base_dir: Path,
        source: str = "<dict>",
        urdf_path: str | Path | None = None,
    ) -> HandDescription:
        """Validate an already parsed description; relative paths resolve against ``base_dir``."""

        def fail(message: str) -> HandDescriptionError:
            return HandDescriptionError(f"{source}: {message}")

        if not isinstance(raw, dict):
            raise fail(f"expected a mapping at the top level, got {type(raw).__name__}")
        unknown = set(raw) - _TOP_KEYS
        if unknown:
            raise fail(f"unknown keys {sorted(unknown)}; allowed: {sorted(_TOP_KEYS)}")
        if raw.get("schema") != SCHEMA_VERSION:
            raise fail(f"schema must be {SCHEMA_VERSION}, got {raw.get('schema')!r}")
        for key in ("name", "palm_frame", "joints", "fingers", "keypoints"):
            if key not in raw:
                raise fail(f"missing required key {key!r}")
        if urdf_path is None:
            if "urdf" not in raw:
                raise fail("missing required key 'urdf' (or pass a URDF path)")
            urdf_path = base_dir / str(raw["urdf"])
        side = raw.get("side", "right")
        if side not in ("right", "left"):
            raise fail(f"side must be 'right' or 'left', got {side!r}")

        joints = raw["joints"]
        if not isinstance(joints, list) or not joints or not all(isinstance(j, str) for j in joints):
            raise fail("joints must be a non-empty list of joint names")
        if len(set(joints)) != len(joints):
            duplicates = sorted({j for j in joints if joints.count(j) > 1})
            raise fail(f"joints lists {duplicates} more than once")

        limits: dict[str, tuple[float, float]] = {}
        for joint, pair in (raw.get("limits") or {}).items():
            if joint not in joints:
                raise fail(f"limits name joint {joint!r}, which is not in joints")
            if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(v, (int, float)) for v in pair)):
                raise fail(f"limits of {joint} must be [lower, upper], got {pair!r}")
            if not pair[0] < pair[1]:
                raise fail(f"limits of {joint} have lower >= upper: {pair}")
            limits[joint] = (float(pair[0]), float(pair[1]))

        fingers_raw = raw["fingers"]
        if not isinstance(fingers_raw, dict) or not fingers_raw:
            raise fail("fingers must map finger names to lists of joints")
        fingers: dict[str, tuple[str, ...]] = {}
        for finger, finger_joints in fingers_raw.items():
            if finger not in DIGITS:
                raise fail(f"unknown finger {finger!r}; known: {', '.join(DIGITS)}")
            if not isinstance(finger_joints, list) or not finger_joints:
                raise fail(f"finger {finger} must list its joints")
            missing = [j for j in finger_joints if j not in joints]
            if missing:
                raise fail(f"finger {finger} names joints {missing} that are not in joints")
            positions = [joints.index(j) for j in finger_joints]
            if positions != list(range(positions[0], positions[0] + len(positions))):
                raise fail(f"finger {finger} joints {finger_joints} must be contiguous and base-to-tip in joints")
            fingers[finger] = tuple(finger_joints)

        keypoints_raw = raw["keypoints"]
        if not isinstance(keypoints_raw, dict) or not keypoints_raw:
            raise fail("keypoints must map keypoint names to {frame, offset_m, human, finger}")
        keypoints = []
        tip_fingers: set[str] = set()
        for name, spec in keypoints_raw.items():
            if not isinstance(spec, dict) or "frame" not in spec:
                raise fail(f"keypoint {name!r} needs at least a 'frame'")
            unknown = set(spec) - _KEYPOINT_KEYS
            if unknown:
                raise fail(f"keypoint {name!r} has unknown keys {sorted(unknown)}; allowed: {sorted(_KEYPOINT_KEYS)}")
            offset = spec.get("offset_m", [0.0, 0.0, 0.0])
            if not (isinstance(offset, list) and len(offset) == 3 and all(isinstance(v, (int, float)) for v in offset)):
                raise fail(f"keypoint {name!r} offset_m must be three numbers, got {offset!r}")
            human = spec.get("human")
            if human is not None and human not in KEYPOINT_NAMES:
                raise fail(f"keypoint {name!r} maps to unknown human keypoint {human!r}; known: {', '.join(KEYPOINT_NAMES)}")
            finger = spec.get("finger")
            if finger is not None:
                if finger not in fingers:
                    raise fail(f"keypoint {name!r} is the tip of finger {finger!r}, which is not in fingers")
                if finger in tip_fingers:
                    raise fail(f"finger {finger!r} has more than one tip keypoint")
                tip_fingers.add(finger)
            keypoints.append(
                KeypointSpec(
                    name=str(name),
                    frame=str(spec["frame"]),
                    offset_m=(float(offset[0]), float(offset[1]), float(offset[2])),
                    human=human,
                    finger=finger,
                )
            )
        return cls(
            name=str(raw["name"]),
            urdf_path=Path(urdf_path),
            side=side,
            palm_frame=str(raw["palm_frame"]),
            joint_names=tuple(joints),
            limits_rad=limits,
            fingers=fingers,
            keypoints=tuple(keypoints),
            tip_convention=str(raw.get("tip_convention", "unspecified")),
        )
