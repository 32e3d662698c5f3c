"""Pictures of the simulated hand: shaded offscreen renders, task videos, strips and contact sheets.

Where it sits in the data path: beside it, at the end. Nothing here feeds back into the control loop;
a :class:`VideoRecorder` is one of the observers :func:`~respilot.sim.run.run_task` calls after each
control tick (it reads the simulation's state and draws it), :func:`render_configurations` draws the
hand at joint configurations from anywhere (retargeters' outputs, calibration poses), and the figures
(the calibration contact sheet, the qualitative comparison) use it instead of stick figures when
:func:`rendering_available` says an offscreen OpenGL context can be made.

Headless rendering. MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when ``mujoco`` is first
imported. On Linux without a display (no ``DISPLAY`` / ``WAYLAND_DISPLAY``) importing this module sets
``MUJOCO_GL=egl`` if it is unset (``os.environ.setdefault``; a value the user chose is kept), so import
it, or set ``MUJOCO_GL=egl`` yourself, before anything imports ``mujoco``. If ``mujoco`` was imported
earlier with no ``MUJOCO_GL`` on a headless machine (it then picked GLFW, which needs a display), the
first render switches MuJoCo's offscreen context class to EGL before any context is made (a failed GLFW
attempt would leave the process unable to make any context).

What a picture shows. Views are MuJoCo free cameras (world +z up the image) aimed at the hand's centre,
the middle of the bounding box of the palm (``base_link`` of the Allegro) and every link below it at the
model's reference configuration, so the palm and the fingers are framed whatever the fingers do. Views
are named relative to the mounted hand: ``front`` (from beyond the fingertips), ``side`` (from the
thumb side), ``top`` (straight down, fingers up the image), ``palm`` (onto the palm face from the wrist
side, fingers up the image, thumb to the right) and ``task`` (a 3/4 view: palm up, from above the wrist
and thumb side, looking into the palm; palm down, from low in front of the fingertips and thumb side,
under the hand, where the objects are). Lighting: MuJoCo's headlight, dimmed, plus a shadow-casting key
light from above and a fill light from below the other side; a light backdrop behind the scene.
"""

from __future__ import annotations

import os
import sys

_HEADLESS = sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
_GL_CHOSEN_BEFORE = bool(os.environ.get("MUJOCO_GL"))
_MUJOCO_IMPORTED_BEFORE = "mujoco" in sys.modules
if _HEADLESS:
    os.environ.setdefault("MUJOCO_GL", "egl")

import copy  # noqa: E402
import fractions  # noqa: E402
import math  # noqa: E402
from collections.abc import Mapping, Sequence  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import IO, Any  # noqa: E402

import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from respilot.errors import ConfigError, SimulationError, UnknownNameError  # noqa: E402
from respilot.hands.robot import RobotHand  # noqa: E402
from respilot.io.atomic import write_atomic  # noqa: E402

__all__ = [
    "BACKDROP_RGBA",
    "VIEWS",
    "HandRenderer",
    "VideoRecorder",
    "finger_geoms",
    "render_configurations",
    "rendering_available",
    "rendering_unavailable_reason",
    "write_strip",
]

Image = NDArray[np.uint8]
"""An (H, W, 3) RGB picture."""
RGBA = Sequence[float]

BACKDROP_RGBA = (0.93, 0.94, 0.96, 1.0)
"""The light grey-blue behind the hand (dark links and light fingertips both read against it)."""

VIEWS: tuple[str, ...] = ("front", "side", "top", "palm", "task")
"""The named views of :class:`HandRenderer`."""

MAX_VIDEO_FRAMES = 900
"""Frames a :class:`VideoRecorder` keeps in memory at most (then it halves its frame rate)."""

_SHADOW_MAP_PX = 2048  # MuJoCo's default 4096 costs 2-3x the render time under software OpenGL
_OFFSCREEN_SAMPLES = 4  # multisample anti-aliasing
_FILL_DISTANCE = 1.12  # margin around the hand: its extent fills 1 / 1.12 of the picture


# ------------------------------------------------------------------------------------------- backend
_AVAILABLE: bool | None = None
_UNAVAILABLE_REASON = ""


def _mujoco() -> Any:
    from respilot.sim import require_mujoco

    mujoco = require_mujoco()
    _select_backend(mujoco)
    return mujoco


def _select_backend(mujoco: Any) -> None:
    """Use EGL where mujoco was imported before this module on a headless machine without ``MUJOCO_GL``."""
    if not (_HEADLESS and _MUJOCO_IMPORTED_BEFORE and not _GL_CHOSEN_BEFORE):
        return
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context.GLContext, "__module__", "").startswith("mujoco.egl"):
        return
    from mujoco import egl

    gl_context.GLContext = egl.GLContext


def rendering_available() -> bool:
    """True when MuJoCo imports and an offscreen OpenGL context can be made here (tried once, then cached).

    Callers fall back to stick figures when it is False; :func:`rendering_unavailable_reason` says why.
    """
    global _AVAILABLE, _UNAVAILABLE_REASON
    if _AVAILABLE is None:
        try:
            mujoco = _mujoco()
            model = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="sphere" size="0.1"/></worldbody></mujoco>')
            renderer = mujoco.Renderer(model, 8, 8)
            try:
                data = mujoco.MjData(model)
                mujoco.mj_forward(model, data)
                renderer.update_scene(data)
                image = renderer.render()
            finally:
                renderer.close()
            _AVAILABLE = image.shape == (8, 8, 3)
            _UNAVAILABLE_REASON = "" if _AVAILABLE else f"a test render came back with shape {image.shape}"
        except Exception as error:  # ImportError, mujoco.FatalError, RuntimeError from the GL backends, ...
            _AVAILABLE = False
            _UNAVAILABLE_REASON = f"{type(error).__name__}: {error}".strip()
    return _AVAILABLE


def rendering_unavailable_reason() -> str:
    """Why :func:`rendering_available` is False ("" when it is True or was not asked yet)."""
    return _UNAVAILABLE_REASON


def _require_rendering() -> Any:
    if not rendering_available():
        raise ConfigError(
            "rendering the simulated hand needs MuJoCo with an offscreen OpenGL context "
            f"(headless: MUJOCO_GL=egl and an EGL driver): {_UNAVAILABLE_REASON}"
        )
    return _mujoco()


# --------------------------------------------------------------------------------------------- views
@dataclass(frozen=True)
class _ViewSpec:
    """Where a view's camera sits: its horizontal direction from the hand (as a mix of the fingers' and the
    thumb side's world directions) and the world elevation of its line of sight [deg] (negative: looking down)."""

    along_fingers: float
    toward_thumb: float
    elevation_deg: float
    distance_scale: float = 1.0
    with_objects: bool = False
    """Frame the scene's free bodies (the task's objects, where they start) with the hand."""


def _view_specs(palm_normal_up: bool) -> dict[str, _ViewSpec]:
    facing = -1.0 if palm_normal_up else 1.0  # the palm view looks down onto an upturned palm, up at a downturned one
    return {
        "front": _ViewSpec(1.0, 0.0, -20.0),
        "side": _ViewSpec(0.0, 1.0, -12.0),
        "top": _ViewSpec(-1.0, 0.0, -89.9),
        "palm": _ViewSpec(-1.0, 0.15, facing * 62.0),
        "task": _ViewSpec(-0.7, 0.7, -40.0, 1.05, True) if palm_normal_up else _ViewSpec(0.75, 0.65, -18.0, 1.05, True),
    }


def finger_geoms(model: Any, hand: RobotHand) -> dict[str, list[int]]:
    """The geom ids of each finger (its joints' bodies and every body below them, the tip included) and,
    under ``"palm"``, the palm body's geoms."""
    body_fingers: dict[int, str] = {}
    for finger, joints in hand.fingers.items():
        for name in hand.joint_names[joints]:
            body_fingers[int(model.jnt_bodyid[model.joint(name).id])] = finger
    palm = model.body(hand.description.palm_frame).id
    out: dict[str, list[int]] = {finger: [] for finger in hand.fingers}
    out["palm"] = []
    for geom in range(model.ngeom):
        body = int(model.geom_bodyid[geom])
        while body > 0 and body not in body_fingers and body != palm:
            body = int(model.body_parentid[body])
        if body in body_fingers:
            out[body_fingers[body]].append(geom)
        elif body == palm:
            out["palm"].append(geom)
    return out


class HandRenderer:
    """Offscreen renders of a compiled model (a hand alone or a task scene) from named views of the hand.

    Args:
        model: the compiled ``mujoco.MjModel`` (a hand from :func:`~respilot.sim.hand_model.build_hand_spec`,
            with or without scene objects). The renderer draws a copy of it, with its own visual settings
            (offscreen buffer size, headlight, shadow map), so the caller's model is left as it was.
        width, height: the pictures' size [px].
        palm_body: the hand's root body (the palm).
        shadows: whether the key light casts shadows (costs about twice the render time without a GPU).
        backdrop_rgba: the colour behind the scene (exactly this colour where nothing is in front of it),
            or None for MuJoCo's black.

    The views (:data:`VIEWS`) are ``mujoco.MjvCamera`` free cameras in :attr:`cameras`; their look-at
    point and distance come from the hand's bounding box at the reference configuration (see the module
    docstring), and a caller may move them.
    """

    def __init__(
        self,
        model: Any,
        width: int = 480,
        height: int = 360,
        *,
        palm_body: str = "base_link",
        shadows: bool = True,
        backdrop_rgba: RGBA | None = BACKDROP_RGBA,
    ) -> None:
        mujoco = _require_rendering()
        self.mujoco: Any = mujoco
        if width < 2 or height < 2:
            raise ConfigError(f"a render needs at least 2 x 2 pixels, got {width} x {height}")
        self.width, self.height = int(width), int(height)
        self.shadows = shadows
        self.backdrop_rgba = None if backdrop_rgba is None else np.asarray(backdrop_rgba, dtype=np.float32)
        try:
            palm = model.body(palm_body).id
        except KeyError:
            names = [model.body(i).name for i in range(model.nbody)]
            raise UnknownNameError("body", palm_body, names) from None
        self._model = model
        drawn = copy.copy(model)  # MjModel copies are deep (mj_copyModel)
        drawn.vis.global_.offwidth = max(int(drawn.vis.global_.offwidth), self.width)
        drawn.vis.global_.offheight = max(int(drawn.vis.global_.offheight), self.height)
        drawn.vis.quality.shadowsize = _SHADOW_MAP_PX
        drawn.vis.quality.offsamples = _OFFSCREEN_SAMPLES
        drawn.vis.headlight.ambient[:] = [0.28, 0.28, 0.28]
        drawn.vis.headlight.diffuse[:] = [0.32, 0.32, 0.32]
        drawn.vis.headlight.specular[:] = [0.08, 0.08, 0.08]
        self._drawn = drawn
        try:
            self.renderer = mujoco.Renderer(drawn, self.height, self.width)
        except Exception as error:
            raise SimulationError(f"could not make a {self.width} x {self.height} offscreen renderer: {error}") from None
        self._palm = palm
        points, axes = _hand_frame(mujoco, model, palm)
        self._object_points_m = _free_body_geoms(mujoco, model)
        self.fingers_world, self.thumb_side_world, self.palm_normal_world = axes
        self._specs = _view_specs(axes[2][2] > 0)
        self.cameras: dict[str, Any] = {}
        self.fit(points)

    def fit(self, points_m: NDArray[np.float64]) -> None:
        """Aim and zoom every named view so that all ``points_m`` (world, (N, 3) [m]) are in its picture.

        The renderer starts fitted to the space the hand takes (see the module docstring);
        :func:`render_configurations` fits it to the configurations it draws.
        """
        points = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        if not len(points) or not np.isfinite(points).all():
            raise ConfigError("fit needs finite points to frame")
        self._points_m = points
        self.centre_m = 0.5 * (points.min(axis=0) + points.max(axis=0))
        self.cameras = {name: self._camera(spec) for name, spec in self._specs.items()}

    def hand_corners(self, data: Any) -> NDArray[np.float64]:
        """The world corners [m] of the hand's geoms' bounding boxes in the state ``data`` (for :meth:`fit`)."""
        return _geom_corners(self._model, data, _subtree_geoms(self._model, self._palm))

    def _camera(self, spec: _ViewSpec) -> Any:
        """A free camera for ``spec``, aimed and zoomed so the whole space the hand takes is in the picture."""
        horizontal = spec.along_fingers * self.fingers_world[:2] + spec.toward_thumb * self.thumb_side_world[:2]
        if np.linalg.norm(horizontal) < 1e-9:
            horizontal = -self.fingers_world[:2]
        # the camera sits along `horizontal` from the hand and looks back along -horizontal
        camera = self.mujoco.MjvCamera()
        camera.type = self.mujoco.mjtCamera.mjCAMERA_FREE
        camera.azimuth = math.degrees(math.atan2(-horizontal[1], -horizontal[0]))
        camera.elevation = spec.elevation_deg
        forward, right, up = _camera_axes(camera.azimuth, camera.elevation)
        fovy = math.radians(float(self._model.vis.global_.fovy))
        tan_y = math.tan(fovy / 2.0) / _FILL_DISTANCE
        tan_x = tan_y * self.width / self.height
        points = self._points_m
        if spec.with_objects and len(self._object_points_m):
            points = np.concatenate([points, self._object_points_m])
        offsets = points - self.centre_m
        x, y, toward = offsets @ right, offsets @ up, -(offsets @ forward)
        # centre the picture on the extent across the screen, then back off until all of it fits
        shift = 0.5 * (x.min() + x.max()) * right + 0.5 * (y.min() + y.max()) * up
        x, y = x - shift @ right, y - shift @ up
        distance = float(np.max(toward + np.maximum(np.abs(x) / tan_x, np.abs(y) / tan_y)))
        camera.lookat[:] = self.centre_m + shift
        camera.distance = spec.distance_scale * distance
        return camera

    def camera(self, view: str) -> Any:
        """The free camera of a named view."""
        try:
            return self.cameras[view]
        except KeyError:
            raise UnknownNameError("view", view, self.cameras) from None

    def render(self, data: Any, view: str | Any = "task", *, colours: Mapping[int, RGBA] | None = None) -> Image:
        """The scene in ``data`` seen from ``view`` (a name or an ``MjvCamera``): (H, W, 3) uint8.

        ``colours`` overrides geoms' rgba in this picture only (geom id -> rgba; see :func:`finger_geoms`).
        """
        mujoco = self.mujoco
        camera = self.camera(view) if isinstance(view, str) else view
        self.renderer.update_scene(data, camera)
        scene = self.renderer.scene
        if colours:
            for k in range(scene.ngeom):
                geom = scene.geoms[k]
                if int(geom.objtype) == int(mujoco.mjtObj.mjOBJ_GEOM) and int(geom.objid) in colours:
                    geom.rgba[:] = np.asarray(colours[geom.objid], dtype=np.float32)
        self._add_lights(scene)
        if self.backdrop_rgba is not None:
            self._add_backdrop(scene, camera)
        image: Image = self.renderer.render()
        return image

    def _add_lights(self, scene: Any) -> None:
        # The key light comes from above, behind the camera's left shoulder in the hand's terms; the fill from below.
        up = np.array([0.0, 0.0, 1.0])
        key = -up * 1.0 - 0.35 * self.fingers_world + 0.3 * self.thumb_side_world
        fill = 0.5 * up + 0.6 * self.fingers_world - 0.5 * self.thumb_side_world
        for direction, diffuse, specular, shadow in ((key, 0.45, 0.2, self.shadows), (fill, 0.18, 0.0, False)):
            if scene.nlight >= len(scene.lights):
                return
            light = scene.lights[scene.nlight]
            scene.nlight += 1
            unit = direction / np.linalg.norm(direction)
            light.id = -1
            light.type = self.mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
            light.texid = -1
            light.dir[:] = unit
            light.pos[:] = self.centre_m - 2.0 * unit
            light.attenuation[:] = [1.0, 0.0, 0.0]
            light.cutoff = 180.0
            light.exponent = 0.0
            light.ambient[:] = [0.0, 0.0, 0.0]
            light.diffuse[:] = [diffuse] * 3
            light.specular[:] = [specular] * 3
            light.headlight = 0
            light.castshadow = int(shadow)
            light.bulbradius = 0.02
            light.intensity = 0.0
            light.range = 10.0
            light.softness = 0.0

    def _add_backdrop(self, scene: Any, camera: Any) -> None:
        """A large flat panel facing the camera, beyond everything near the hand (call after :meth:`_add_lights`)."""
        rgba = self.backdrop_rgba
        if rgba is None or scene.ngeom >= scene.maxgeom:
            return
        forward, right, up = _camera_axes(camera.azimuth, camera.elevation)
        beyond_m = 1.0
        extent_m = 4.0 * (camera.distance + beyond_m)
        rotation = np.stack([right, up, -forward], axis=1)
        geom = scene.geoms[scene.ngeom]
        self.mujoco.mjv_initGeom(
            geom,
            self.mujoco.mjtGeom.mjGEOM_BOX,
            np.array([extent_m, extent_m, 0.001]),
            np.asarray(camera.lookat) + beyond_m * forward,
            rotation.reshape(-1),
            rgba,
        )
        # Flat colour: emission tops the lighting the panel gets (headlight, key, fill) up to exactly rgba.
        normal = -forward
        lit = float(self._drawn.vis.headlight.ambient[0] + self._drawn.vis.headlight.diffuse[0])
        for k in range(scene.nlight):
            light = scene.lights[k]
            if not light.headlight:
                lit += float(light.ambient[0]) + float(light.diffuse[0]) * max(0.0, float(-np.dot(normal, light.dir)))
        if lit > 1.0:
            geom.rgba[:3] = rgba[:3] / lit
        geom.emission = max(0.0, 1.0 - lit)
        geom.specular = 0.0
        geom.shininess = 0.0
        geom.reflectance = 0.0
        geom.category = self.mujoco.mjtCatBit.mjCAT_DECOR
        scene.ngeom += 1

    def close(self) -> None:
        """Free the OpenGL context (the renderer cannot draw afterwards)."""
        renderer = getattr(self, "renderer", None)
        if renderer is not None:
            renderer.close()
            self.renderer = None

    def __enter__(self) -> HandRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _camera_axes(
    azimuth_deg: float, elevation_deg: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """A free camera's line of sight, screen right and screen up in the world."""
    azimuth, elevation = math.radians(azimuth_deg), math.radians(elevation_deg)
    forward = np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation)])
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right = (
        right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([math.sin(azimuth), -math.cos(azimuth), 0.0])
    )
    return forward, right, np.cross(right, forward)


def _free_body_geoms(mujoco: Any, model: Any) -> NDArray[np.float64]:
    """Bounding-box corners [m] of the geoms of bodies with a free joint, at the model's reference state."""
    free = {int(model.jnt_bodyid[j]) for j in range(model.njnt) if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)}
    geoms = np.array([g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in free], dtype=int)
    if not len(geoms):
        return np.zeros((0, 3))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return _geom_corners(model, data, geoms)


_CORNERS = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0) for z in (-1.0, 1.0)])


def _geom_corners(model: Any, data: Any, geoms: NDArray[np.int_]) -> NDArray[np.float64]:
    """The world corners [m] of the geoms' bounding boxes (MuJoCo's ``geom_aabb``, in each geom's frame): (8 n, 3)."""
    aabb = model.geom_aabb[geoms]  # centre offset, then half sizes, in the geom frame
    local = aabb[:, None, :3] + _CORNERS[None] * aabb[:, None, 3:]
    rotations = data.geom_xmat[geoms].reshape(-1, 3, 3)
    world = np.einsum("gij,gkj->gki", rotations, local) + data.geom_xpos[geoms][:, None, :]
    return world.reshape(-1, 3)


def _subtree_geoms(model: Any, root: int) -> NDArray[np.int_]:
    """The geoms of body ``root`` and of every body below it."""
    below = np.zeros(model.nbody, dtype=bool)
    for body in range(model.nbody):
        b = body
        while b > 0 and b != root:
            b = int(model.body_parentid[b])
        below[body] = b == root
    return np.array([g for g in range(model.ngeom) if below[model.geom_bodyid[g]]], dtype=int)


def _hand_frame(
    mujoco: Any, model: Any, palm: int
) -> tuple[NDArray[np.float64], tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]]:
    """Where the hand can be and how it is mounted.

    Returns the corners [m] of the palm's and its links' geoms' bounding boxes at the reference
    configuration (clipped to the joint ranges) and with every hand joint at the low end and at the middle
    of its range (about the space the hand takes in the postures it is used in, so every picture of a hand is
    framed alike; the high ends, every joint fully flexed, would curl the fingers through the palm), and the
    world directions of the fingers (palm +z), the thumb side (palm +y) and the palm normal (palm +x).
    """
    geoms = _subtree_geoms(model, palm)
    if not len(geoms):
        raise SimulationError(f"body {model.body(palm).name!r} and the bodies below it have no geoms to look at")
    moving = set(int(b) for b in model.geom_bodyid[geoms])
    hinge_or_slide = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    joints = [j for j in range(model.njnt) if int(model.jnt_bodyid[j]) in moving and int(model.jnt_type[j]) in hinge_or_slide]
    addresses = np.array([model.jnt_qposadr[j] for j in joints], dtype=int)
    reference = model.qpos0[addresses].copy()
    ranges = np.array(
        [model.jnt_range[j] if model.jnt_limited[j] else (reference[k], reference[k]) for k, j in enumerate(joints)]
    )
    data = mujoco.MjData(model)
    corners = []
    for q in (np.clip(reference, ranges[:, 0], ranges[:, 1]), ranges[:, 0], ranges.mean(axis=1)) if len(joints) else (reference,):
        data.qpos[:] = model.qpos0
        data.qpos[addresses] = q
        mujoco.mj_kinematics(model, data)
        corners.append(_geom_corners(model, data, geoms))
    data.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, data)
    rotation = data.xmat[palm].reshape(3, 3)
    axes = (rotation[:, 2].copy(), rotation[:, 1].copy(), rotation[:, 0].copy())
    return np.concatenate(corners), axes


# ------------------------------------------------------------------------------- configurations
def render_configurations(
    hand: RobotHand,
    configurations: Sequence[NDArray[np.float64]] | NDArray[np.float64],
    *,
    views: Sequence[str] = ("front", "side"),
    width: int = 320,
    height: int = 240,
    colours: Sequence[Mapping[str, RGBA]] | Mapping[str, RGBA] | None = None,
    shadows: bool = True,
    backdrop_rgba: RGBA | None = BACKDROP_RGBA,
) -> list[list[Image]]:
    """The hand alone (palm-up mounting, no scene) at each configuration, from each view.

    Every picture of a view is at one scale, framed on the space all the configurations take together.

    Args:
        hand: the robot hand; configurations are in its declared joint order [rad] and are set by joint name.
        configurations: (N, n_joints) joint angles [rad].
        views: names from :data:`VIEWS`.
        width, height: each picture's size [px].
        colours: rgba per part (a finger name of the hand, or ``"palm"``), for every configuration (one
            mapping) or per configuration (a sequence of N); parts not named keep the model's colours.
        shadows: whether the key light casts shadows.
        backdrop_rgba: the colour behind the hand (exactly this colour in the pictures).

    Returns:
        ``out[i][j]``: configuration ``i`` from ``views[j]``, (height, width, 3) uint8.
    """
    mujoco = _require_rendering()
    from respilot.sim.hand_model import build_hand_spec, compile_spec

    q_all = np.atleast_2d(np.asarray(configurations, dtype=np.float64))
    if q_all.ndim != 2 or q_all.shape[1] != hand.n_joints or not np.isfinite(q_all).all():
        raise ConfigError(f"configurations must be finite and (N, {hand.n_joints}), got shape {q_all.shape}")
    per_configuration: list[Mapping[str, RGBA]]
    if colours is None:
        per_configuration = [{}] * len(q_all)
    elif isinstance(colours, Mapping):
        per_configuration = [colours] * len(q_all)
    else:
        per_configuration = list(colours)
        if len(per_configuration) != len(q_all):
            raise ConfigError(f"{len(per_configuration)} colour sets for {len(q_all)} configurations")
    model = compile_spec(build_hand_spec(hand, "palm_up"), f"{hand.name} (rendering)")
    data = mujoco.MjData(model)
    addresses = np.array([model.jnt_qposadr[model.joint(name).id] for name in hand.joint_names])
    parts = finger_geoms(model, hand)
    for colour_set in per_configuration:
        unknown = set(colour_set) - set(parts)
        if unknown:
            raise UnknownNameError("hand part", sorted(unknown)[0], parts)
    out: list[list[Image]] = []
    with HandRenderer(
        model, width, height, palm_body=hand.description.palm_frame, shadows=shadows, backdrop_rgba=backdrop_rgba
    ) as renderer:
        for name in views:
            renderer.camera(name)  # an unknown view fails before anything is drawn
        corners = []
        for q in q_all:
            data.qpos[addresses] = q
            mujoco.mj_kinematics(model, data)
            corners.append(renderer.hand_corners(data))
        renderer.fit(np.concatenate(corners))  # one scale and framing for all the configurations
        for q, colour_set in zip(q_all, per_configuration, strict=True):
            data.qpos[addresses] = q
            mujoco.mj_forward(model, data)
            overrides = {geom: rgba for part, rgba in colour_set.items() for geom in parts[part]}
            out.append([renderer.render(data, name, colours=overrides) for name in views])
    return out


# ------------------------------------------------------------------------------------------- strips
def write_strip(
    frames: Sequence[Image],
    path: str | Path,
    *,
    columns: int = 6,
    labels: Sequence[str] | None = None,
    count: int | None = None,
) -> Path:
    """A PNG contact grid of ``count`` evenly chosen frames (default: up to two rows), written atomically.

    Args:
        frames: (H, W, 3) uint8 pictures, all of one size.
        path: the PNG to write (parent folders are created).
        columns: pictures per row.
        labels: one caption per frame (of ``frames``, not of the chosen ones), drawn under its picture.
        count: how many frames to show (all when larger than ``len(frames)``).
    """
    try:
        from PIL import Image as PILImage
        from PIL import ImageDraw, ImageFont
    except ImportError:
        raise ConfigError("writing a PNG strip needs Pillow: pip install 'respilot[viz]'") from None
    if not len(frames):
        raise ConfigError("a strip needs at least one frame")
    if columns < 1:
        raise ConfigError(f"columns must be at least 1, got {columns}")
    if labels is not None and len(labels) != len(frames):
        raise ConfigError(f"{len(labels)} labels for {len(frames)} frames")
    shape = np.asarray(frames[0]).shape
    if len(shape) != 3 or shape[2] != 3 or any(np.asarray(f).shape != shape for f in frames):
        raise ConfigError(f"strip frames must all be (H, W, 3) like the first, {shape}")
    count = min(len(frames), count if count is not None else 2 * columns)
    chosen = np.unique(np.round(np.linspace(0, len(frames) - 1, max(count, 1))).astype(int))
    height, width = shape[:2]
    gap = 6
    caption = 0 if labels is None else max(16, height // 12)
    rows = -(-len(chosen) // columns)
    shown_columns = min(columns, len(chosen))
    sheet = PILImage.new("RGB", (shown_columns * (width + gap) + gap, rows * (height + caption + gap) + gap), "white")
    draw = ImageDraw.Draw(sheet)
    font = _font(ImageFont, max(10, caption - 4)) if labels is not None else None
    for k, index in enumerate(chosen):
        row, column = divmod(k, columns)
        left, top = gap + column * (width + gap), gap + row * (height + caption + gap)
        sheet.paste(PILImage.fromarray(np.ascontiguousarray(frames[index], dtype=np.uint8)), (left, top))
        if labels is not None:
            draw.text((left + width / 2, top + height + caption / 2), labels[index], fill="#333333", font=font, anchor="mm")
    target = Path(path)
    write_atomic(target, lambda file: sheet.save(file, format="PNG"))
    return target


def _font(image_font: Any, size: int) -> Any:
    try:
        return image_font.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one bitmap size
        return image_font.load_default()


# ------------------------------------------------------------------------------------------- videos
class VideoRecorder:
    """An observer for :func:`~respilot.sim.run.run_task` that films the run from one view.

    Every ``round(control_rate / fps)`` control ticks (the first included) it keeps the state (rendered when
    the recorder is closed, so filming does not slow a live loop); at most
    ``max_frames`` are kept (when a long run would exceed them every second frame is dropped and the
    capture interval doubles, so the video keeps real time at half the frame rate). :meth:`close` writes
    an MP4 (PyAV: H.264 ``libx264`` if the build has it, else MPEG-4 Part 2; yuv420p, even dimensions)
    or, when the path ends in ``.png`` or PyAV is not installed, a PNG strip of evenly chosen frames.
    Either is written atomically (a temporary file beside the target, then a rename).

    Args:
        path: the file to write (``.mp4`` or ``.png``).
        fps: the frames per second to capture (of simulated time).
        view: the view (:data:`VIEWS`).
        width, height: the frames' size [px] (an odd size is cropped by one pixel in an MP4).
        max_frames: frames kept in memory at most.
        shadows: whether the key light casts shadows.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        fps: float = 30.0,
        view: str = "task",
        width: int = 480,
        height: int = 360,
        max_frames: int = MAX_VIDEO_FRAMES,
        shadows: bool = True,
    ) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ConfigError(f"fps must be positive, got {fps}")
        if view not in VIEWS:
            raise UnknownNameError("view", view, VIEWS)
        if max_frames < 2:
            raise ConfigError(f"max_frames must be at least 2, got {max_frames}")
        self.path = Path(path)
        self.fps = float(fps)
        self.view = view
        self.width, self.height = int(width), int(height)
        self.max_frames = int(max_frames)
        self.shadows = shadows
        self.frames: list[Image] = []
        self.times_s: list[float] = []
        self.stride: int | None = None
        self.control_rate_hz: float | None = None
        self._tick = 0
        self._renderer: HandRenderer | None = None
        self._model: Any = None
        self._states: list[Any] = []
        self._closed = False

    def __call__(self, simulation: Any, command: Any) -> None:
        """Called after each control tick; renders the tick's state when a frame is due."""
        if self._closed:
            raise ConfigError(f"video recorder for {self.path} is closed")
        if self._renderer is None:
            self.control_rate_hz = float(simulation.params.control_rate_hz)
            self.stride = max(1, round(self.control_rate_hz / self.fps))
            self._model = simulation.model
            self._renderer = HandRenderer(
                simulation.model,
                self.width,
                self.height,
                palm_body=simulation.hand.description.palm_frame,
                shadows=self.shadows,
            )
        assert self.stride is not None
        if self._tick % self.stride == 0:
            # only the state is kept here (cheap: a live loop is not slowed); frames are drawn in close()
            self._states.append(simulation.data.qpos.copy())
            self.times_s.append(float(simulation.data.time))
            if len(self._states) > self.max_frames:
                self._states, self.times_s = self._states[::2], self.times_s[::2]
                self.stride *= 2
        self._tick += 1

    def _draw(self) -> None:
        """Render the kept states (once), then free the renderer."""
        if self._renderer is None or not self._states:
            return
        mujoco = _mujoco()
        model = self._model
        data = mujoco.MjData(model)
        for qpos in self._states:
            data.qpos[:] = qpos
            mujoco.mj_forward(model, data)
            self.frames.append(self._renderer.render(data, self.view))
        self._states = []

    @property
    def frame_rate(self) -> fractions.Fraction:
        """The frames per second of simulated time of the frames kept (the video's frame rate)."""
        if self.stride is None or self.control_rate_hz is None:
            return fractions.Fraction(self.fps).limit_denominator(1000)
        return fractions.Fraction(self.control_rate_hz).limit_denominator(1000) / self.stride

    def close(self) -> Path:
        """Write the video (or strip) and free the renderer; returns the path written.

        With PyAV missing a ``.mp4`` path becomes the same name with ``.png`` (a strip).
        """
        if self._renderer is not None:
            self._draw()
            self._renderer.close()
            self._renderer = None
        self._closed = True
        if not self.frames:
            raise ConfigError(f"video {self.path}: no frames were recorded (was the recorder passed as an observer?)")
        labels = [f"t = {t:.2f} s" for t in self.times_s]
        if self.path.suffix.lower() == ".png":
            return write_strip(self.frames, self.path, labels=labels)
        try:
            import av
        except ImportError:
            return write_strip(self.frames, self.path.with_suffix(".png"), labels=labels)
        write_mp4(self.frames, self.path, self.frame_rate, av_module=av)
        return self.path

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._closed and exc[0] is None:
            self.close()
        elif self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def write_mp4(frames: Sequence[Image], path: str | Path, fps: float | fractions.Fraction, *, av_module: Any = None) -> Path:
    """Encode (H, W, 3) uint8 frames into an MP4 at ``path`` atomically (libx264 if available, else mpeg4; yuv420p)."""
    if av_module is None:
        try:
            import av as av_module
        except ImportError:
            raise ConfigError("writing an MP4 needs PyAV: pip install 'respilot[sim]'") from None
    av: Any = av_module
    if not len(frames):
        raise ConfigError(f"video {path}: no frames")
    height, width = np.asarray(frames[0]).shape[:2]
    height, width = height - height % 2, width - width % 2  # yuv420p halves the chroma planes
    if width < 2 or height < 2:
        raise ConfigError(f"video {path}: frames of {width} x {height} px are too small")
    rate = fractions.Fraction(fps).limit_denominator(1000)
    codec = _video_codec(av)

    def encode(file: IO[bytes]) -> None:
        with av.open(file, mode="w", format="mp4") as container:
            stream = container.add_stream(codec, rate=rate)
            stream.width, stream.height = width, height
            stream.pix_fmt = "yuv420p"
            if codec == "libx264":
                stream.options = {"crf": "20", "preset": "medium"}
            else:
                stream.bit_rate = 4_000_000
            for image in frames:
                frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(np.asarray(image)[:height, :width]), format="rgb24")
                for packet in stream.encode(frame.reformat(format="yuv420p")):
                    container.mux(packet)
            for packet in stream.encode():
                container.mux(packet)

    target = Path(path)
    write_atomic(target, encode)
    return target


def _video_codec(av: Any) -> str:
    for name in ("libx264", "mpeg4"):
        try:
            av.codec.Codec(name, "w")
        except Exception:  # av.codec.codec.UnknownCodecError and friends
            continue
        return name
    raise ConfigError("this PyAV build has neither the libx264 nor the mpeg4 encoder")
