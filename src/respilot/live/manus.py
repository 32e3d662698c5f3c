"""One Manus glove sample (ergonomics angles, optional raw skeleton) as a :class:`~respilot.frames.HandFrame`.

Where this sits: the Manus sources (:mod:`respilot.live.manus_ros2`, :mod:`respilot.live.jsonl`) decode each
message into a :class:`ManusSample` and call :func:`sample_to_frame` with the operator's
:class:`ManusSettings`; the frame then goes into the live buffer the control loop polls.

Conversion:

- angles: the 20 ergonomics values (degrees, the vendor's type names, see :data:`respilot.glove.MANUS_NAMES`;
  a ``Left``/``Right`` prefix is dropped, ``IndexMCPSpread`` is read as ``IndexSpread``) minus the
  operator's zero offsets, the spread channels times the glove side's spread sign, in radians in respilot's
  glove order (:data:`respilot.glove.GLOVE_CHANNELS`). Types the converter does not know are ignored (a newer
  SDK may send more); a missing, repeated or non-finite channel raises.
- keypoints: when the sample carries the raw skeleton, its 21 keypoints
  (:func:`respilot.live.manus_skeleton.skeleton_keypoints`: fingertips from the ``TIP`` nodes) canonicalised
  by :meth:`~respilot.frames.HandFrame.from_keypoints` (a left glove mirrored into a right hand). Without a
  skeleton the frame carries angles only. A skeleton in mirrored (left-handed) coordinates would put curled
  fingers on the back of the hand: when two or more fingers are curled (MCP + PIP flexion over 60 deg by the
  angles) and all their tips lie behind the palm, the sample is refused with a hint to set
  ``skeleton_mirrored``.

Spread sign: Manus does not document one rule for both gloves; the settings default to the common
integrations' choice (a right glove's spread toward the thumb is positive, a left glove's negative). Check it
once per glove: spread the index toward the thumb and the angle ``index_mcp_spread`` must grow.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.errors import ConfigError, InvalidInputError
from respilot.frames import HandFrame
from respilot.glove import GLOVE_CHANNELS, MANUS_NAMES, N_GLOVE_ANGLES, manus_ergonomics_to_glove_angles
from respilot.live.manus_skeleton import RawNode, skeleton_keypoints

__all__ = ["ManusSample", "ManusSettings", "RawNode", "ergonomics_to_glove_angles", "parse_side", "sample_to_frame"]

_NAME_INDEX: dict[str, int] = {name: i for i, name in enumerate(MANUS_NAMES)}
for _finger in ("Index", "Middle", "Ring", "Pinky"):
    _NAME_INDEX[f"{_finger}MCPSpread"] = _NAME_INDEX[f"{_finger}Spread"]
_NAME_INDEX.update({name: i for i, name in enumerate(GLOVE_CHANNELS)})  # zero offsets may use respilot's names
_SPREAD = np.array([name.endswith("spread") for name in GLOVE_CHANNELS])
_SIDES = {"right": "right", "r": "right", "left": "left", "l": "left"}


def parse_side(value: object, where: str = "side") -> str:
    """``right`` or ``left`` from the vendor's ``Right``/``Left`` (any case, or ``R``/``L``)."""
    side = _SIDES.get(value.strip().lower()) if isinstance(value, str) else None
    if side is None:
        raise InvalidInputError(f"{where}: a glove side is 'Right' or 'Left', got {value!r}")
    return side


@dataclass(frozen=True, slots=True)
class ManusSample:
    """One glove message, decoded but not yet converted.

    Attributes:
        side: ``right`` or ``left`` (the glove's own claim).
        ergonomics: (type name, value [deg]) pairs as the vendor sends them.
        raw_nodes: the raw skeleton, or None / empty when the message has none.
        t_source_s: the device's sample time [s] (NaN when the message has none).
        seq: the sender's running count, or None when the transport gives none.
    """

    side: str
    ergonomics: Sequence[tuple[str, float]]
    raw_nodes: Sequence[RawNode] | None = None
    t_source_s: float = math.nan
    seq: int | None = None


@dataclass(frozen=True, eq=False)
class ManusSettings:
    """How one operator's glove is read.

    Attributes:
        side: which glove to accept: ``right``, ``left`` or ``auto`` (whatever the message says).
        spread_sign_right, spread_sign_left: +1 or -1: the factor that makes each glove's spread reading
            positive toward the thumb (defaults +1 and -1).
        zero_offsets_deg: the glove's reading at the operator's zero pose, per channel [deg], subtracted
            before the sign; a mapping by Manus type name or respilot channel name (missing channels: 0),
            or 20 values in glove order.
        use_skeleton: build keypoints from the raw skeleton when a message carries one.
        skeleton_mirrored: the skeleton's coordinates are left-handed (the SDK's default frame in some
            setups): mirror them before canonicalising, or every hand looks like the other side's.
    """

    side: str = "right"
    spread_sign_right: float = 1.0
    spread_sign_left: float = -1.0
    zero_offsets_deg: Mapping[str, float] | Sequence[float] | NDArray[np.float64] = field(default_factory=dict)
    use_skeleton: bool = True
    skeleton_mirrored: bool = False

    def __post_init__(self) -> None:
        if self.side not in ("right", "left", "auto"):
            raise ConfigError(f"ManusSettings.side must be 'right', 'left' or 'auto', got {self.side!r}")
        for name in ("spread_sign_right", "spread_sign_left"):
            if getattr(self, name) not in (1, -1):
                raise ConfigError(f"ManusSettings.{name} must be +1 or -1, got {getattr(self, name)!r}")
        object.__setattr__(self, "zero_offsets_deg", _offsets(self.zero_offsets_deg))

    @property
    def offsets_deg(self) -> NDArray[np.float64]:
        """(20,) zero offsets [deg] in glove order."""
        return np.asarray(self.zero_offsets_deg, dtype=np.float64)

    def spread_sign(self, side: str) -> float:
        """The spread factor of the ``right`` or ``left`` glove."""
        return float(self.spread_sign_right if side == "right" else self.spread_sign_left)

    @classmethod
    def load(cls, path: str | Path, *, side: str | None = None) -> ManusSettings:
        """Settings from a YAML or JSON file (keys: ``side``, ``spread_sign: {right: 1, left: -1}``,
        ``zero_offsets_deg: {IndexSpread: 2.5, ...}``, ``use_skeleton``, ``skeleton_mirrored``; all optional);
        ``side`` is used when the file names none."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as error:
            raise ConfigError(f"cannot read the glove settings {path}: {error.strerror or error}") from None
        suffix = path.suffix.lower()
        if suffix not in (".json", ".yaml", ".yml"):
            raise ConfigError(f"glove settings {path}: use a .yaml, .yml or .json file")
        try:
            if suffix == ".json":
                data = json.loads(text)
            else:
                import yaml

                data = yaml.safe_load(text)
        except Exception as error:  # json's ValueError, yaml's YAMLError (no ValueError)
            kind = "JSON" if suffix == ".json" else "YAML"
            raise ConfigError(f"glove settings {path}: not valid {kind}: {error}") from None
        return cls.from_mapping({} if data is None else data, where=str(path), side=side)

    @classmethod
    def from_mapping(cls, data: object, *, where: str = "glove settings", side: str | None = None) -> ManusSettings:
        """Settings from a parsed file (see :meth:`load`); unknown keys and wrong types raise ConfigError."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where}: expected a mapping of settings, got {type(data).__name__}")
        known = ("side", "spread_sign", "zero_offsets_deg", "use_skeleton", "skeleton_mirrored")
        unknown = sorted(set(map(str, data)) - set(known))
        if unknown:
            raise ConfigError(f"{where}: unknown setting(s) {', '.join(unknown)}; known: {', '.join(known)}")
        kwargs: dict[str, Any] = {} if side is None else {"side": side}
        if "side" in data:
            kwargs["side"] = data["side"]
        signs = data.get("spread_sign", {})
        if not isinstance(signs, Mapping) or set(signs) - {"right", "left"}:
            raise ConfigError(f"{where}: spread_sign must map 'right' and/or 'left' to +1 or -1, got {signs!r}")
        for glove in ("right", "left"):
            if glove in signs:
                kwargs[f"spread_sign_{glove}"] = signs[glove]
        if "zero_offsets_deg" in data:
            kwargs["zero_offsets_deg"] = data["zero_offsets_deg"]
        for flag in ("use_skeleton", "skeleton_mirrored"):
            if flag in data:
                if not isinstance(data[flag], bool):
                    raise ConfigError(f"{where}: {flag} must be true or false, got {data[flag]!r}")
                kwargs[flag] = data[flag]
        try:
            return cls(**kwargs)
        except ConfigError as error:
            raise ConfigError(f"{where}: {error}") from None


def _offsets(value: object) -> NDArray[np.float64]:
    offsets = np.zeros(N_GLOVE_ANGLES)
    if isinstance(value, Mapping):
        for name, offset in value.items():
            key = str(name).removeprefix("Left").removeprefix("Right")
            if key not in _NAME_INDEX:
                raise ConfigError(
                    f"zero_offsets_deg: unknown channel {name!r}; use a Manus type ({', '.join(MANUS_NAMES[:2])}, ...) "
                    f"or a glove channel ({', '.join(GLOVE_CHANNELS[:2])}, ...)"
                )
            offsets[_NAME_INDEX[key]] = _finite_offset(offset, str(name))
    else:
        try:
            flat = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ConfigError(f"zero_offsets_deg must be a mapping or 20 numbers, got {value!r}") from None
        if flat.shape != (N_GLOVE_ANGLES,):
            raise ConfigError(f"zero_offsets_deg must have {N_GLOVE_ANGLES} values, got shape {flat.shape}")
        offsets = np.array([_finite_offset(v, GLOVE_CHANNELS[i]) for i, v in enumerate(flat)])
    offsets.flags.writeable = False
    return offsets


def _finite_offset(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating) or not math.isfinite(value):
        raise ConfigError(f"zero_offsets_deg: {name} must be a finite number of degrees, got {value!r}")
    return float(value)


def _ergonomics_deg(ergonomics: object, where: str) -> NDArray[np.float64]:
    if isinstance(ergonomics, Mapping):
        items = list(ergonomics.items())
    elif isinstance(ergonomics, Sequence) and not isinstance(ergonomics, str):
        items = list(ergonomics)
    else:
        raise InvalidInputError(
            f"{where}: ergonomics must be {{type: value}} or (type, value) pairs, got {type(ergonomics).__name__}"
        )
    values = np.full(N_GLOVE_ANGLES, np.nan)
    seen: dict[int, str] = {}
    for item in items:
        if not (isinstance(item, Sequence) and not isinstance(item, str) and len(item) == 2 and isinstance(item[0], str)):
            raise InvalidInputError(f"{where}: an ergonomics entry is a (type, value) pair, got {item!r}")
        name, value = item
        index = _NAME_INDEX.get(name.removeprefix("Left").removeprefix("Right"))
        if index is None or name in GLOVE_CHANNELS:
            continue  # a type this converter does not read (documented)
        if index in seen:
            raise InvalidInputError(f"{where}: ergonomics {MANUS_NAMES[index]} given twice ({seen[index]!r} and {name!r})")
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating) or not math.isfinite(value):
            raise InvalidInputError(f"{where}: ergonomics {name} is {value!r} (not a finite number of degrees)")
        seen[index] = name
        values[index] = float(value)
    missing = [MANUS_NAMES[i] for i in range(N_GLOVE_ANGLES) if i not in seen]
    if missing:
        raise InvalidInputError(f"{where}: ergonomics lacks {', '.join(missing)}")
    return values


def ergonomics_to_glove_angles(
    ergonomics: Mapping[str, float] | Sequence[tuple[str, float]],
    *,
    side: str,
    settings: ManusSettings | None = None,
    where: str = "glove",
) -> NDArray[np.float64]:
    """The 20 glove angles [rad] of one glove's ergonomics [deg]: offsets removed, spread signed for ``side``.

    Raises:
        InvalidInputError: a missing, repeated or non-finite channel; HumanRangeError (a subclass) for an
        angle far outside the human range (degrees given as radians, a glitch).
    """
    settings = settings if settings is not None else ManusSettings()
    corrected = _ergonomics_deg(ergonomics, where) - settings.offsets_deg
    try:
        return manus_ergonomics_to_glove_angles(
            corrected.tolist(), side="right", spread_toward_thumb_sign=settings.spread_sign(side)
        )
    except InvalidInputError as error:
        raise type(error)(f"{where}: {error}") from None


def sample_to_frame(
    sample: ManusSample, settings: ManusSettings | None = None, *, timestamp_s: float, where: str = "glove"
) -> HandFrame:
    """The :class:`HandFrame` of one glove sample, stamped ``timestamp_s`` (the arrival time, for a live source).

    Raises:
        InvalidInputError: the glove is not the side the settings expect, bad ergonomics (see
        :func:`ergonomics_to_glove_angles`), an incomplete or inconsistent skeleton.
    """
    settings = settings if settings is not None else ManusSettings()
    side = parse_side(sample.side, f"{where}: side")
    if settings.side != "auto" and side != settings.side:
        raise InvalidInputError(f"{where}: the glove is a {side} glove, but the settings expect the {settings.side} one")
    angles = ergonomics_to_glove_angles(sample.ergonomics, side=side, settings=settings, where=where)
    if not sample.raw_nodes or not settings.use_skeleton:
        return HandFrame(float(timestamp_s), angles)
    try:
        points = skeleton_keypoints(sample.raw_nodes)
        if settings.skeleton_mirrored:
            points[:, 0] *= -1.0
        frame = HandFrame.from_keypoints(points, float(timestamp_s), glove_angles_rad=angles, side=side)
    except InvalidInputError as error:
        raise InvalidInputError(f"{where}: {error}") from None
    _check_handedness(frame, angles, where)
    return frame


# A finger curled this far (MCP + PIP flexion) has its tip well on the palm side (+x of the palm frame).
_CURLED_RAD = np.deg2rad(60.0)
_FINGER_FLEX = [(GLOVE_CHANNELS.index(f"{d}_mcp_flex"), GLOVE_CHANNELS.index(f"{d}_pip_flex"), 8 + 4 * k)
                for k, d in enumerate(("index", "middle", "ring", "pinky"))]  # fmt: skip


def _check_handedness(frame: HandFrame, angles: NDArray[np.float64], where: str) -> None:
    """Refuse a skeleton whose curled fingers all point to the back of the hand: its coordinates are
    mirrored (a left-handed frame), and every keypoint retargeter would flex the robot backwards."""
    points = frame.keypoints_palm_m
    assert points is not None
    curled = [tip for mcp, pip, tip in _FINGER_FLEX if angles[mcp] + angles[pip] > _CURLED_RAD]
    if len(curled) >= 2 and all(points[tip, 0] < 0.0 for tip in curled):
        raise InvalidInputError(
            f"{where}: raw_nodes look mirrored: {len(curled)} curled fingers point to the back of the hand; "
            "if the glove's coordinates are left-handed, set skeleton_mirrored: true"
        )
