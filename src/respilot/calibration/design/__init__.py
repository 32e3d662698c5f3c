"""Designing a robot hand's calibration pose library from its URDF and hand description.

Offline, before any operator is calibrated: a hand (URDF + hand description, optionally a design file)
is measured (:mod:`.geometry`), its design numbers are derived (:mod:`.parameters`), every pose is solved
by intent on the robot and on the parametric human hand (:mod:`.solver`, poses listed in
:mod:`.catalogue`) and the library is written (:mod:`.library`) in the format
:func:`respilot.calibration.poses.load_pose_library` reads. The operator then matches its poses
(``respilot calibrate --library FILE``) and Res-GP is fitted on them. ``respilot calibration-poses`` runs
it; ``tools/make_calibration_poses.py`` writes the Allegro's shipped library with it.
"""

from respilot.calibration.design.library import MIN_POSES_PER_FINGER, DesignedLibrary, design_library, write_library
from respilot.calibration.design.parameters import DesignParameters, design_parameters

__all__ = ["MIN_POSES_PER_FINGER", "DesignParameters", "DesignedLibrary", "design_library", "design_parameters", "write_library"]
