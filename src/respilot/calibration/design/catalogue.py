"""The calibration poses by intent: what the operator is asked to do and the human side of the explicit poses.

Data for the library builder (:mod:`.library`): the instructions, the human relaxed posture, the human
thumb targets and the human joint angles of the joint-space poses (flat hand, fist, ...). None of it
depends on the robot hand; the robot side of every pose comes from the hand's
:class:`~.parameters.DesignParameters` and the solver.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from respilot.glove import DIGIT_SLICES

__all__ = [
    "HUMAN_JOINT_POSES",
    "HUMAN_RELAXED",
    "HUMAN_THUMB_TARGETS",
    "JOINT_POSE_TEXT",
    "PINCH_TEXT",
    "THUMB_TEXT",
    "deg",
    "human_base",
]


def deg(values: list[float]) -> NDArray[np.float64]:
    return np.deg2rad(np.asarray(values, dtype=float))


# Relaxed human posture for digits a pose does not label (glove angles).
HUMAN_RELAXED = np.r_[deg([10, 5, 15, 10]), np.tile(deg([0, 15, 20, 10]), 4)]


def human_base(overrides: dict[str, list[float]] | None = None) -> NDArray[np.float64]:
    """The relaxed human hand with some digits set [deg]."""
    angles = HUMAN_RELAXED.copy()
    for digit, values in (overrides or {}).items():
        angles[DIGIT_SLICES[digit]] = deg(values)
    return angles


PINCH_TEXT = {
    "near": "as close to your palm as you can, fingers curled in",
    "half": "halfway between the near and the far pinch",
    "far": "as far from your palm as you can, finger nearly straight",
}
GRASP_TEXT = {
    "tripod": "Bring the tips of thumb, index and middle finger together as if holding a pen cap.",
    "quadpod": "Bring the tips of thumb, index, middle and ring finger together around one point (a screwdriver handle).",
}
GRASP_FINGERS = {"tripod": ("thumb", "index", "middle"), "quadpod": ("thumb", "index", "middle", "ring")}

THUMB_TEXT = {
    "thumb_palm_base": "Reach your thumb tip down to the base of your palm, near the wrist, below the little finger.",
    "thumb_palm_centre": "Lay your thumb across the palm with its tip over the middle of the palm (halfway to the base).",
    "thumb_out": "Stretch your thumb straight out to the side, in the plane of the palm, well away from the fingers.",
    "thumb_up": "Lift your thumb straight up, away from the palm (as if hitch-hiking with a flat hand).",
    "thumb_index_side": "Press your thumb tip against the side of your index finger's base knuckle.",
}
# Human thumb targets in the palm frame [hand lengths], or explicit thumb angles [deg] where a target would
# let the thumb bend (thumb_up: a straight thumb lifted palmar).
HUMAN_THUMB_TARGETS: dict[str, NDArray[np.float64] | dict[str, list[float]]] = {
    "thumb_palm_base": np.array([0.15, -0.1, 0.18]),
    "thumb_palm_centre": np.array([0.15, -0.02, 0.25]),
    "thumb_out": np.array([0.02, 0.6, 0.35]),
    "thumb_up": {"thumb": [25, 35, 0, 0]},
    "thumb_index_side": np.array([0.08, 0.2, 0.45]),
}
HUMAN_STRAIGHT_FINGERS: dict[str, list[float]] = {f: [0, 0, 0, 0] for f in ("index", "middle", "ring", "pinky")}

# Joint-space poses: (group, instruction, human angles per digit [deg]). Group "hand" poses label every finger
# of the robot, "fingers" poses every finger but the thumb; "spread" labels the thumb and the fingers that spread.
JOINT_POSE_TEXT: dict[str, tuple[str, str]] = {
    "flat": ("hand", "Hold your hand flat, fingers straight and together, thumb alongside."),
    "fist": ("hand", "Make a tight fist with the thumb wrapped over the fingers (power grasp)."),
    "power_cylinder": ("hand", "Wrap your hand around a large bottle (about 7 cm across)."),
    "spread": ("hand", "Spread all fingers and the thumb as wide as you can, fingers straight."),
    "claw": ("fingers", "Spread your fingers wide and curl them halfway, like a claw holding a large ball from above."),
    "hook": ("fingers", "Curl the fingers into a hook: knuckles straight, middle and end joints fully bent."),
    "table_top": ("fingers", "Bend the fingers 90 degrees at the knuckles, keeping them straight (a table top)."),
    "hyperextend": ("fingers", "Bend your straight fingers backwards as far as is comfortable."),
}


def _all_fingers(values: list[float]) -> dict[str, list[float]]:
    return {f: list(values) for f in ("index", "middle", "ring", "pinky")}


HUMAN_JOINT_POSES: dict[str, dict[str, list[float]]] = {
    "flat": {"thumb": [0, 0, 0, 0], **_all_fingers([0, 0, 0, 0])},
    "fist": {"thumb": [-10, 35, 60, 50], **_all_fingers([0, 88, 98, 60])},
    "power_cylinder": {"thumb": [20, 20, 25, 20], **_all_fingers([0, 45, 45, 30])},
    "spread": {
        "thumb": [55, -20, 0, 0],
        "index": [38, 5, 0, 0],
        "middle": [5, 5, 0, 0],
        "ring": [-18, 5, 0, 0],
        "pinky": [-30, 5, 0, 0],
    },
    "claw": {"index": [30, 40, 40, 25], "middle": [5, 40, 40, 25], "ring": [-18, 40, 40, 25], "pinky": [-28, 40, 40, 25]},
    "hook": _all_fingers([0, 0, 98, 75]),
    "table_top": _all_fingers([0, 88, 0, 0]),
    "hyperextend": _all_fingers([0, -40, 0, -8]),
}
