"""The joint-space baseline: human joint angles rescaled linearly onto the robot's joint ranges.

Paper Appendix B: each human joint is paired with a robot joint (in order of proximity to the palm),
its range is taken from the operator's recording, and that range is mapped linearly onto the robot
joint's range (the pairs: ``joint`` preset). Angles outside the recorded range are clipped to the robot's limits.
A recorded range of (almost) zero width maps to the middle of the robot's range.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from respilot.config.baselines import JointConfig
from respilot.config.load import load_config, validated
from respilot.errors import ConfigError, InvalidInputError
from respilot.frames import HandFrame
from respilot.glove import DIGIT_SLICES, FINGER_CHANNELS, GLOVE_CHANNELS, THUMB_CHANNELS
from respilot.hands.robot import RobotHand
from respilot.optim.report import Status
from respilot.retarget.base import Retargeter, RetargetResult, glove_angles_of

MIN_RANGE_RAD = 1e-3


def joint_pairs(hand: RobotHand, config: JointConfig) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
    """(robot joint, glove channel, reversed) triples from a joint mapping."""
    robot, glove, reversed_ = [], [], []
    for finger, spec in config.fingers.items():
        joints = hand.finger_slice(finger)
        channels = list(spec.channels)
        if len(channels) != joints.stop - joints.start:
            raise ConfigError(
                f"the joint mapping pairs {len(channels)} channels with the {joints.stop - joints.start} joints of {finger}"
            )
        digit = spec.digit
        known = THUMB_CHANNELS if digit == "thumb" else FINGER_CHANNELS
        flags = list(spec.reversed) if spec.reversed is not None else [False] * len(channels)
        for k, channel in enumerate(channels):
            if digit not in DIGIT_SLICES or channel not in known:
                raise ConfigError(f"the joint mapping of finger {finger}: unknown glove channel {digit}_{channel}")
            robot.append(joints.start + k)
            glove.append(GLOVE_CHANNELS.index(f"{digit}_{channel}"))
            reversed_.append(bool(flags[k]))
    return np.array(robot), np.array(glove), np.array(reversed_)


class JointRetargeter(Retargeter):
    """Joint-space retargeting from the operator's recorded range of motion.

    Args:
        hand: the robot hand.
        human_range_rad: (20, 2) recorded lower and upper glove angles (see :meth:`from_recording`).
        config: the joint mapping (default: the shipped ``joint`` preset).
    """

    name = "joint"
    needs_glove_angles = True

    config: JointConfig

    def __init__(self, hand: RobotHand, human_range_rad: NDArray[np.float64], config: JointConfig | None = None) -> None:
        super().__init__(hand, validated(config if config is not None else load_config("joint", expect=JointConfig)))
        ranges = np.asarray(human_range_rad, dtype=np.float64)
        if ranges.shape != (len(GLOVE_CHANNELS), 2) or not np.isfinite(ranges).all():
            raise InvalidInputError(f"human_range_rad must be a finite ({len(GLOVE_CHANNELS)}, 2) array, got {ranges.shape}")
        self.robot_joints, self.glove_channels, self.reversed = joint_pairs(hand, self.config)
        low, high = ranges[self.glove_channels, 0], ranges[self.glove_channels, 1]
        width = high - low
        self._degenerate = width < MIN_RANGE_RAD
        self._low = low
        self._width = np.where(self._degenerate, 1.0, width)
        self._robot_low = hand.lower_rad[self.robot_joints]
        self._robot_width = hand.upper_rad[self.robot_joints] - self._robot_low
        self._rest = hand.clip(np.zeros(hand.n_joints))

    @classmethod
    def from_recording(
        cls, hand: RobotHand, glove_angles_rad: NDArray[np.float64], config: JointConfig | None = None
    ) -> JointRetargeter:
        """Ranges from the operator's recorded (T, 20) glove angles (their minimum and maximum)."""
        angles = np.asarray(glove_angles_rad, dtype=np.float64)
        if angles.ndim != 2 or angles.shape[1] != len(GLOVE_CHANNELS) or angles.shape[0] == 0:
            raise InvalidInputError(f"a recording of glove angles must have shape (T, {len(GLOVE_CHANNELS)}), got {angles.shape}")
        if not np.isfinite(angles).all():
            raise InvalidInputError("the recording contains non-finite glove angles")
        return cls(hand, np.stack([angles.min(axis=0), angles.max(axis=0)], axis=1), config)

    def reset(self) -> None:
        pass

    def retarget(self, frame: HandFrame) -> RetargetResult:
        start = time.perf_counter()
        angles = glove_angles_of(frame)
        fraction = (angles[self.glove_channels] - self._low) / self._width
        fraction = np.where(self._degenerate, 0.5, np.clip(fraction, 0.0, 1.0))
        fraction = np.where(self.reversed, 1.0 - fraction, fraction)
        q = self._rest.copy()
        q[self.robot_joints] = self._robot_low + fraction * self._robot_width
        q = self.hand.clip(q)
        return RetargetResult(q, Status.CONVERGED, float("nan"), 0, (time.perf_counter() - start) * 1e3)
