"""The live view in the browser (optional extra ``respilot[view]``, viser).

Where it sits in the data path: beside the control loop. :class:`LiveView` is a ``LoopRunner`` ``on_frame`` /
``on_result`` callback and a command sink; it shows the operator's keypoints and the robot hand at the
commanded q side by side, R_c, the pinch intent per finger, the stage timings and the status (the panels' texts:
:mod:`respilot.view.panels`), and hosts guided calibration's pose display.
"""

from __future__ import annotations

from respilot.view.hand_geometry import HandGeometry, MujocoHandGeometry, Shape, UrdfHandGeometry, hand_geometry
from respilot.view.live import COMMANDS, CalibrationPose, LiveView

__all__ = [
    "COMMANDS",
    "CalibrationPose",
    "HandGeometry",
    "LiveView",
    "MujocoHandGeometry",
    "Shape",
    "UrdfHandGeometry",
    "hand_geometry",
]
