"""The simulated hand as a MuJoCo model, built from the project's URDF and hand description.

The URDF is compiled as it is through ``mujoco.MjSpec`` (one kinematic source: the joint axes, link
lengths, masses and collision primitives the retargeters use), with a ``mount`` link added in front of
the root that places the hand in the world, palm up or palm down. Then, in code: joint damping,
armature and a torque motor per declared joint (:mod:`respilot.sim.physics`), fingertip friction, a site
at every keypoint of the hand description (so simulated fingertips can be compared with
:class:`~respilot.hands.robot.RobotHand`'s), and contact exclusions between the palm and the links that
overlap it at rest (MuJoCo filters parent-child contacts only between moving bodies).

A left hand (``side: left``) compiles the same way from its own URDF; its sites sit in that URDF's palm
frame, the mirror image of the canonical one: ``RobotHand.canonical_from_palm`` maps them onto
:meth:`RobotHand.keypoint_positions`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.errors import SimulationError, UnknownNameError
from respilot.hands.robot import RobotHand
from respilot.sim import require_mujoco
from respilot.sim.physics import SimParameters

__all__ = ["MOUNTINGS", "Mounting", "build_hand_spec", "keypoint_site", "mounting"]

KEYPOINT_SITE_PREFIX = "respilot/"
MOTOR_PREFIX = "motor/"


@dataclass(frozen=True)
class Mounting:
    """Where the palm frame sits in the world.

    Attributes:
        name: ``palm_up`` or ``palm_down``.
        position_m: the palm frame's origin in the world [m].
        rpy_rad: roll, pitch, yaw of the palm frame in the world (URDF convention).
    """

    name: str
    position_m: tuple[float, float, float]
    rpy_rad: tuple[float, float, float]

    def rotation(self) -> NDArray[np.float64]:
        """World-from-palm rotation matrix."""
        roll, pitch, yaw = self.rpy_rad
        cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
        rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        return rz @ ry @ rx

    def to_world(self, points_palm_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """Palm-frame points [m] in the world frame [m]."""
        return np.asarray(points_palm_m) @ self.rotation().T + np.asarray(self.position_m)


MOUNTINGS: dict[str, Mounting] = {
    # palm normal (+x of the palm frame) up, fingers toward world -x; the palm surface about 0.2 m up
    "palm_up": Mounting("palm_up", (0.0, 0.0, 0.2), (0.0, -np.pi / 2, 0.0)),
    # palm normal down, fingers toward world +x, over a table top at z = 0 (the palm face 11 cm above it)
    "palm_down": Mounting("palm_down", (0.0, 0.0, 0.13), (0.0, np.pi / 2, 0.0)),
}


def mounting(name: str) -> Mounting:
    try:
        return MOUNTINGS[name]
    except KeyError:
        raise UnknownNameError("mounting", name, MOUNTINGS) from None


def keypoint_site(name: str) -> str:
    """The MuJoCo site name of a hand-description keypoint."""
    return KEYPOINT_SITE_PREFIX + name


def _palm_neighbours(hand: RobotHand, spec: Any) -> list[str]:
    """Links whose collision boxes overlap the palm box at q = 0: each finger's first two (the bases sit in the palm)."""
    body_of = {joint.name: joint.parent.name for joint in spec.joints}
    return [body_of[name] for joints in hand.description.fingers.values() for name in joints[:2]]


def _mounted_urdf(hand: RobotHand, mount: Mounting) -> str:
    text = hand.description.urdf_path.read_text()
    root = _root_link(text, hand)
    x, y, z = mount.position_m
    roll, pitch, yaw = mount.rpy_rad
    extra = (
        '<mujoco><compiler fusestatic="false" discardvisual="true" balanceinertia="false" angle="radian"/></mujoco>'
        '<link name="respilot_mount"/>'
        f'<joint name="respilot_mount_joint" type="fixed"><parent link="respilot_mount"/><child link="{root}"/>'
        f'<origin xyz="{x!r} {y!r} {z!r}" rpy="{roll!r} {pitch!r} {yaw!r}"/></joint>'
    )
    mounted, count = re.subn(r"(<robot\b[^>]*>)", lambda m: m.group(1) + extra, text, count=1)
    if count != 1:
        raise SimulationError(f"URDF {hand.description.urdf_path} has no <robot> element")
    return mounted


def _root_link(text: str, hand: RobotHand) -> str:
    links = re.findall(r'<link\s+name="([^"]+)"', text)
    children = set(re.findall(r'<child\s+link="([^"]+)"', text))
    roots = [link for link in links if link not in children]
    if len(roots) != 1:
        raise SimulationError(f"URDF {hand.description.urdf_path} must have one root link, found {roots}")
    if roots[0] != hand.description.palm_frame:
        raise SimulationError(
            f"the simulation mounts the hand at its palm frame {hand.description.palm_frame!r}, "
            f"but URDF {hand.description.urdf_path} is rooted at {roots[0]!r}"
        )
    return roots[0]


def build_hand_spec(hand: RobotHand, mount: Mounting | str = "palm_up", params: SimParameters | None = None) -> Any:
    """An editable ``mujoco.MjSpec`` of the hand, mounted, with motors and keypoint sites (scenes add objects)."""
    mujoco: Any = require_mujoco()
    mount = mounting(mount) if isinstance(mount, str) else mount
    params = params if params is not None else SimParameters()
    try:
        spec = mujoco.MjSpec.from_string(_mounted_urdf(hand, mount))
    except Exception as error:
        raise SimulationError(f"MuJoCo could not read URDF {hand.description.urdf_path}: {error}") from None
    spec.modelname = f"{hand.name}_{mount.name}"
    spec.compiler.discardvisual = False  # the URDF's visuals were skipped while parsing; visual-only geoms added later stay
    spec.option.timestep = params.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0  # stiffer friction, less slip in a held grasp (MuJoCo's advice for grasping)
    spec.option.noslip_iterations = params.noslip_iterations  # static friction: a held object does not creep
    bodies = {body.name: body for body in spec.bodies}
    tip_bodies = set()
    for keypoint in hand.description.keypoints:
        body = bodies.get(keypoint.frame)
        if body is None:
            raise SimulationError(f"keypoint {keypoint.name!r}: frame {keypoint.frame!r} is not a body of the compiled model")
        body.add_site(name=keypoint_site(keypoint.name), pos=list(keypoint.offset_m), size=[0.002, 0, 0])
        if keypoint.finger is not None:
            tip_bodies.add(keypoint.frame)
    for joint in spec.joints:
        if joint.name in hand.joint_names:
            joint.damping = [params.joint_damping_nms_per_rad, 0.0, 0.0]  # MuJoCo 4: linear, then higher-order terms
            joint.armature = params.armature_kgm2
    for geom in spec.geoms:
        parent = geom.parent.name if geom.parent is not None else ""
        on_tip = parent in tip_bodies
        geom.friction = [
            params.fingertip_friction if on_tip else params.link_friction,
            params.torsional_friction_m if on_tip else 0.0,
            params.rolling_friction_m if on_tip else 0.0,
        ]
        geom.condim = 6 if on_tip else 3
        geom.rgba = [0.86, 0.86, 0.88, 1.0] if on_tip else [0.16, 0.17, 0.2, 1.0]
    for name in hand.joint_names:
        spec.add_actuator(
            name=MOTOR_PREFIX + name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gear=[1.0, 0, 0, 0, 0, 0],
            ctrllimited=True,
            ctrlrange=[-params.torque_limit_nm, params.torque_limit_nm],
        )
    palm = hand.description.palm_frame
    for link in _palm_neighbours(hand, spec):
        spec.add_exclude(bodyname1=palm, bodyname2=link)
    return spec


def compile_spec(spec: Any, what: str) -> Any:
    """Compile a spec, naming ``what`` when MuJoCo refuses it."""
    try:
        return spec.compile()
    except Exception as error:
        raise SimulationError(f"the {what} model does not compile: {error}") from None
