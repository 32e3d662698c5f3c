"""A recorded calibration: what the operator's hand did while matching each pose of a library."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.poses import PoseLibrary
from respilot.errors import InvalidInputError
from respilot.frames import HandFrame
from respilot.glove import validate_glove_angles


@dataclass(frozen=True)
class CalibrationSample:
    """One matched pose.

    Attributes:
        pose_id: the library pose the operator matched.
        glove_angles_rad: (20,) the operator's glove angles while matching.
        keypoints_palm_m: (21, 3) the operator's keypoints (canonical palm frame) or None.
        robot_q_rad: (n,) the pose's robot configuration (the label).
        active_fingers: the fingers this sample labels.
    """

    pose_id: str
    glove_angles_rad: NDArray[np.float64]
    keypoints_palm_m: NDArray[np.float64] | None
    robot_q_rad: NDArray[np.float64]
    active_fingers: tuple[str, ...]

    def frame(self, timestamp_s: float = 0.0) -> HandFrame:
        return HandFrame(timestamp_s, self.glove_angles_rad, self.keypoints_palm_m)


def make_samples(
    library: PoseLibrary,
    pose_ids: list[str],
    glove_angles_rad: NDArray[np.float64],
    keypoints_palm_m: NDArray[np.float64] | None = None,
) -> tuple[CalibrationSample, ...]:
    """Pair recorded operator data with the library's labels; every error names the pose."""
    angles = np.asarray(glove_angles_rad, dtype=np.float64)
    if angles.ndim != 2 or angles.shape[0] != len(pose_ids):
        raise InvalidInputError(f"expected glove angles of shape ({len(pose_ids)}, 20), got {angles.shape}")
    samples = []
    for i, pose_id in enumerate(pose_ids):
        pose = library.pose(pose_id)
        try:
            validated = validate_glove_angles(angles[i])
        except InvalidInputError as error:
            raise InvalidInputError(f"calibration pose {pose_id}: {error}") from None
        keypoints = None
        if keypoints_palm_m is not None:
            keypoints = np.asarray(keypoints_palm_m[i], dtype=np.float64)
            if not np.isfinite(keypoints).all():
                raise InvalidInputError(f"calibration pose {pose_id}: keypoints are not finite")
        samples.append(CalibrationSample(pose_id, validated, keypoints, pose.robot_q_rad.copy(), pose.active_fingers))
    return tuple(samples)
