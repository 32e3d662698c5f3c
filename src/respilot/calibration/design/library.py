"""The pose library builder: which poses a hand gets, both hands solved for each, and the library YAML.

Last step of designing a calibration pose library (:mod:`respilot.calibration.design`); its output is
the file :func:`respilot.calibration.poses.load_pose_library` reads, which the operator then matches
(``respilot calibrate --library FILE``) to fit Res-GP.

Which poses a hand gets follows from its fingers: a near, half and far pinch for every finger with a
tip (with the thumb), the tripod (thumb, index, middle) and quadpod (and ring) where the hand has those
fingers, the five thumb poses where it has a thumb, and the eight joint-space poses, each labelling the
fingers it moves. A pinch or grasp the robot cannot reach (no feasible solution) is left out and
reported. Every finger must end up with at least three labelled poses (its GP needs them).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from respilot.calibration.design.catalogue import (
    GRASP_FINGERS,
    GRASP_TEXT,
    HUMAN_JOINT_POSES,
    HUMAN_STRAIGHT_FINGERS,
    HUMAN_THUMB_TARGETS,
    JOINT_POSE_TEXT,
    PINCH_TEXT,
    THUMB_TEXT,
    human_base,
)
from respilot.calibration.design.geometry import reference_posture
from respilot.calibration.design.parameters import JOINT_POSES, THUMB_TARGETS, DesignParameters, design_parameters
from respilot.calibration.design.solver import HUMAN_HAND, RobotSide, human_side
from respilot.errors import HandDescriptionError, ModelError
from respilot.glove import DIGITS, HUMAN_RANGE_RAD
from respilot.hands.robot import RobotHand

__all__ = ["MIN_POSES_PER_FINGER", "DesignedLibrary", "design_library", "write_library"]

MIN_POSES_PER_FINGER = 3
DEFAULT_HEADER = "# Designed by `respilot calibration-poses` (respilot.calibration.design); regenerate it rather than edit it.\n"


@dataclass(frozen=True)
class DesignedLibrary:
    """A designed pose library.

    Attributes:
        document: the library as written to YAML (schema 1, the format ``load_pose_library`` reads).
        left_out: the poses the hand cannot have and why (a finger it lacks, no feasible solution).
        parameters: the design parameters it was made with.
    """

    document: dict[str, Any]
    left_out: tuple[str, ...]
    parameters: DesignParameters

    @property
    def pose_ids(self) -> tuple[str, ...]:
        return tuple(p["id"] for p in self.document["poses"])


class _Builder:
    def __init__(self, hand: RobotHand, parameters: DesignParameters) -> None:
        self.hand, self.parameters = hand, parameters
        self.robot, self.human = RobotSide(hand, parameters), human_side()
        self.poses: list[dict[str, Any]] = []
        self.left_out: list[str] = []

    def robot_base(self, overrides: dict[str, NDArray[np.float64]] | None = None) -> NDArray[np.float64]:
        q = reference_posture(self.hand)
        for finger, values in {**self.parameters.relaxed_rad, **(overrides or {})}.items():
            q[self.hand.fingers[finger]] = values
        return self.hand.clip(q)

    def add(
        self, pose_id: str, group: str, active: list[str], instruction: str, q: NDArray[np.float64], angles: NDArray[np.float64]
    ) -> None:
        self.hand.check_configuration(q, what=f"designed pose {pose_id}")
        if not (np.all(angles >= HUMAN_RANGE_RAD[:, 0] - 1e-9) and np.all(angles <= HUMAN_RANGE_RAD[:, 1] + 1e-9)):
            raise ModelError(f"designed pose {pose_id}: the human configuration leaves the human range of motion")
        self.poses.append(
            {
                "id": pose_id,
                "group": group,
                "active": active,
                "instruction": instruction,
                "robot_q_deg": [round(float(v), 3) for v in np.rad2deg(q)],
                "human_deg": [round(float(v), 3) for v in np.rad2deg(angles)],
            }
        )

    def has(self, *fingers: str) -> bool:
        return all(f in self.hand.fingertips for f in fingers)

    def pinches(self) -> None:
        for finger in DIGITS[1:]:
            if finger not in self.hand.fingers:
                continue
            if not self.has("thumb", finger):
                self.left_out.append(f"pinch_{finger}_*: {self.hand.name!r} needs tip keypoints on the thumb and {finger}")
                continue
            try:
                robot_family = self.robot.pinch_family(self.robot_base(), finger)
            except ModelError as error:
                self.left_out.append(f"pinch_{finger}_*: {error}")
                continue
            human_family = self.human.pinch_family(human_base(), finger)
            for where in ("near", "half", "far"):
                self.add(
                    f"pinch_{finger}_{where}",
                    f"pinch_{finger}",
                    ["thumb", finger],
                    f"Touch the pads of your thumb and {finger} finger {PINCH_TEXT[where]}; relax the other fingers.",
                    robot_family[where],
                    human_family[where],
                )

    def grasps(self) -> None:
        for name, fingers in GRASP_FINGERS.items():
            lacking = [f for f in fingers if f not in self.hand.fingertips]
            if lacking:
                self.left_out.append(f"{name}: {self.hand.name!r} has no {', '.join(lacking)} tip")
                continue
            try:
                q = self.robot.grasp(self.robot_base(), list(fingers))
            except ModelError as error:
                self.left_out.append(f"{name}: {error}")
                continue
            self.add(name, "grasp", list(fingers), GRASP_TEXT[name], q, self.human.grasp(human_base(), list(fingers)))

    def thumb_poses(self) -> None:
        if not self.has("thumb"):
            self.left_out.append(f"thumb poses: {self.hand.name!r} has no thumb tip")
            return
        flat = self.parameters.joint_poses_rad["flat"]
        flat_fingers = {f: v for f, v in flat.items() if f != "thumb"}
        hl = HUMAN_HAND.hand_length_m
        for pose_id in THUMB_TARGETS:
            try:
                q = self.robot.thumb_at(self.robot_base(flat_fingers), self.parameters.thumb_targets_m[pose_id])
            except ModelError as error:
                self.left_out.append(f"{pose_id}: {error}")
                continue
            target = HUMAN_THUMB_TARGETS[pose_id]
            if isinstance(target, dict):
                angles = human_base({**HUMAN_STRAIGHT_FINGERS, **target})
            else:
                angles = self.human.thumb_at(human_base(HUMAN_STRAIGHT_FINGERS), target * hl)
            self.add(pose_id, "thumb", ["thumb"], THUMB_TEXT[pose_id] + " Keep the fingers straight.", q, angles)

    def joint_poses(self) -> None:
        ordered = [d for d in DIGITS if d in self.hand.fingers]
        for pose_id in JOINT_POSES:
            group, instruction = JOINT_POSE_TEXT[pose_id]
            spec = self.parameters.joint_poses_rad[pose_id]
            if pose_id == "spread":
                labels = [d for d in ordered if d == "thumb" or d in self.parameters.spreading]
            elif group == "hand":
                labels = ordered
            else:
                labels = [d for d in ordered if d != "thumb"]
            active = [d for d in labels if d in spec]
            if not active:
                self.left_out.append(f"{pose_id}: no finger of {self.hand.name!r} takes part")
                continue
            self.add(pose_id, group, active, instruction, self.robot_base(spec), human_base(HUMAN_JOINT_POSES[pose_id]))

    def check_coverage(self) -> None:
        for finger in self.hand.fingers:
            labelled = [p["id"] for p in self.poses if finger in p["active"]]
            if len(labelled) < MIN_POSES_PER_FINGER:
                raise HandDescriptionError(
                    f"finger {finger} of {self.hand.name!r} gets {len(labelled)} labelled calibration poses "
                    f"({', '.join(labelled) or 'none'}); its GP needs at least {MIN_POSES_PER_FINGER} (left out: "
                    f"{'; '.join(self.left_out) or 'nothing'})"
                )


def design_library(
    hand: RobotHand,
    *,
    library_id: str | None = None,
    design_file: str | Path | None = None,
    parameters: DesignParameters | None = None,
) -> DesignedLibrary:
    """Design ``hand``'s calibration pose library (see the module docstring).

    Args:
        hand: the robot hand.
        library_id: the library's id (default ``<hand>_designed``).
        design_file: hand-tuned design values (default: the built-in hand's own design file, if any).
        parameters: design parameters to use instead of reading them (``design_file`` is then ignored).

    Raises:
        HandDescriptionError: a finger would get fewer than three labelled poses, or a bad design file.
        ModelError: the URDF lacks what the design needs (a fingertip sphere, a palm box).
    """
    parameters = parameters if parameters is not None else design_parameters(hand, design_file)
    builder = _Builder(hand, parameters)
    builder.pinches()
    builder.grasps()
    builder.thumb_poses()
    builder.joint_poses()
    builder.check_coverage()
    poses = builder.poses
    document = {
        "schema": 1,
        "id": library_id or f"{hand.name}_designed",
        "hand": hand.name,
        "description": f"{len(poses)} calibration poses for {parameters.title}: robot configurations at the boundary of the "
        "robot's workspace paired with human configurations at the corresponding boundary of the human workspace "
        "(docs/calibration.md). Angles in degrees: robot in the hand's joint order, human in glove order.",
        "human_hand_m": {"length": HUMAN_HAND.hand_length_m, "breadth": HUMAN_HAND.hand_breadth_m},
        "poses": poses,
    }
    return DesignedLibrary(document, tuple(builder.left_out), parameters)


def write_library(library: DesignedLibrary, path: str | Path, *, header: str = DEFAULT_HEADER) -> Path:
    """Write the library YAML (``header``: comment lines before it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.safe_dump(library.document, sort_keys=False, width=200))
    return path
