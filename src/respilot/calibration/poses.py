"""The calibration pose library: robot configurations paired with human hand configurations.

A library is a versioned data file in ``calibration/data`` (``allegro_right_v2.yaml``: the 24 poses of
the ResPilot method for the Allegro right hand, designed by ``tools/make_calibration_poses.py``, see
``docs/calibration.md``) or a file of the same format for another hand (``respilot calibration-poses``,
:mod:`respilot.calibration.design`). Each pose has a robot configuration at the boundary of the robot's workspace,
the corresponding human configuration at the boundary of the human workspace, the fingers it labels
("active" fingers; a pose trains only their GPs) and an instruction for the operator.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from respilot.errors import HandDescriptionError, UnknownNameError
from respilot.glove import N_GLOVE_ANGLES
from respilot.hands.robot import RobotHand

_PACKAGE = "respilot.calibration"


@dataclass(frozen=True)
class CalibrationPose:
    """One calibration pose.

    Attributes:
        id: unique name (``"pinch_index_near"``).
        group: family it belongs to (``"pinch_index"``, ``"thumb"``, ``"hand"``, ...).
        active_fingers: robot fingers this pose labels.
        instruction: what the operator is asked to do.
        robot_q_rad: (n,) robot configuration in the hand's joint order.
        human_angles_rad: (20,) the nominal human configuration (glove order) shown to the operator.
    """

    id: str
    group: str
    active_fingers: tuple[str, ...]
    instruction: str
    robot_q_rad: NDArray[np.float64]
    human_angles_rad: NDArray[np.float64]


@dataclass(frozen=True)
class PoseLibrary:
    """A set of calibration poses for one robot hand.

    Attributes:
        id: library id, stored in every calibration file (``"allegro_right_v2"``).
        hand: robot hand name the robot configurations are for.
        poses: the poses, in the order an operator performs them.
        digest: SHA-256 of the library file, so a calibration can tell which exact poses it used.
    """

    id: str
    hand: str
    poses: tuple[CalibrationPose, ...]
    digest: str
    human_hand_length_m: float
    human_hand_breadth_m: float

    def __len__(self) -> int:
        return len(self.poses)

    def pose(self, pose_id: str) -> CalibrationPose:
        for pose in self.poses:
            if pose.id == pose_id:
                return pose
        raise UnknownNameError("calibration pose", pose_id, [p.id for p in self.poses])

    def poses_for(self, finger: str) -> tuple[CalibrationPose, ...]:
        """The poses that label ``finger``."""
        return tuple(p for p in self.poses if finger in p.active_fingers)

    def check_hand(self, hand: RobotHand) -> None:
        """Raise unless this library is for ``hand``."""
        if hand.name != self.hand:
            raise HandDescriptionError(f"pose library {self.id!r} is for robot hand {self.hand!r}, not {hand.name!r}")


def pose_library_names() -> tuple[str, ...]:
    folder = resources.files(_PACKAGE).joinpath("data")
    return tuple(sorted(p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")))


def _read(name: str | Path) -> tuple[str, str]:
    """The library text and what to call it: a shipped id, else a file path."""
    names = pose_library_names()
    path = Path(name)
    if str(name) in names:
        return (resources.files(_PACKAGE).joinpath("data") / f"{name}.yaml").read_text(), f"{name!r}"
    if path.suffix in (".yaml", ".yml") or path.is_file():
        try:
            return path.read_text(), str(path)
        except FileNotFoundError:
            raise HandDescriptionError(f"pose library file {path} does not exist") from None
        except (OSError, UnicodeDecodeError) as error:
            raise HandDescriptionError(f"pose library file {path} cannot be read: {error}") from None
    raise UnknownNameError("pose library", str(name), (*names, "or a .yaml file"))


def _parse(text: str, source: str) -> PoseLibrary:
    try:
        raw: Any = yaml.safe_load(text)
        poses = []
        for entry in raw["poses"]:
            poses.append(
                CalibrationPose(
                    id=str(entry["id"]),
                    group=str(entry["group"]),
                    active_fingers=tuple(entry["active"]),
                    instruction=str(entry["instruction"]),
                    robot_q_rad=np.deg2rad(np.asarray(entry["robot_q_deg"], dtype=np.float64)),
                    human_angles_rad=np.deg2rad(np.asarray(entry["human_deg"], dtype=np.float64)),
                )
            )
        return PoseLibrary(
            id=str(raw["id"]),
            hand=str(raw["hand"]),
            poses=tuple(poses),
            digest=hashlib.sha256(text.encode()).hexdigest(),
            human_hand_length_m=float(raw["human_hand_m"]["length"]),
            human_hand_breadth_m=float(raw["human_hand_m"]["breadth"]),
        )
    except yaml.YAMLError as error:
        raise HandDescriptionError(f"pose library {source} is not valid YAML: {error}") from None
    except (KeyError, TypeError, ValueError) as error:
        raise HandDescriptionError(
            f"pose library {source} is not a pose library file ({type(error).__name__}: {error}); "
            "write one with respilot calibration-poses"
        ) from None


DEFAULT_LIBRARY = "allegro_right_v2"


def shipped_library_for(hand_name: str) -> str:
    """The newest shipped library of a built-in hand (``allegro_left`` -> ``allegro_left_v2``), else :data:`DEFAULT_LIBRARY`."""
    versions = [
        (int(name.rsplit("_v", 1)[1]), name)
        for name in pose_library_names()
        if name.startswith(f"{hand_name}_v") and name.rsplit("_v", 1)[1].isdigit()
    ]
    return max(versions)[1] if versions else DEFAULT_LIBRARY


def load_pose_library(name: str | Path | None = None, *, hand: RobotHand | None = None) -> PoseLibrary:
    """A pose library by shipped id or from a library file (``respilot calibration-poses --out FILE``); with
    ``hand`` also checks it fits that hand's joints and limits. Without ``name``: the newest shipped library
    of ``hand`` (:func:`shipped_library_for`), or ``allegro_right_v2``."""
    if name is None:
        name = shipped_library_for(hand.name) if hand is not None else DEFAULT_LIBRARY
    text, source = _read(name)
    library = _parse(text, source)
    poses = library.poses
    if len({p.id for p in poses}) != len(poses):
        raise HandDescriptionError(f"pose library {source} has duplicate pose ids")
    for pose in poses:
        if pose.human_angles_rad.shape != (N_GLOVE_ANGLES,):
            raise HandDescriptionError(f"pose {pose.id} of {source} has {pose.human_angles_rad.shape} human angles, not (20,)")
    if hand is not None:
        library.check_hand(hand)
        for pose in poses:
            hand.check_configuration(pose.robot_q_rad, what=f"calibration pose {pose.id}")
            unknown = [f for f in pose.active_fingers if f not in hand.fingers]
            if unknown:
                raise HandDescriptionError(f"pose {pose.id} labels fingers {unknown} that {hand.name!r} lacks")
    return library
