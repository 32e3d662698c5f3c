"""Shaded offscreen renders of the simulated hand (and its scene) from named views of the hand.

Where it sits in the data path: beside it, at the end; nothing here feeds back into the control loop.
:class:`HandRenderer` draws a compiled model's state; :mod:`respilot.sim.pictures` draws the hand at given
configurations for the figures (contact sheet, qualitative comparison) and :mod:`respilot.sim.video` films runs.
The OpenGL backend and :func:`rendering_available` (figures fall back to stick figures without it) are in
:mod:`respilot.sim.gl`.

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

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.errors import ConfigError, SimulationError, UnknownNameError
from respilot.sim.gl import _require_rendering, rendering_available, rendering_unavailable_reason

__all__ = [
    "BACKDROP_RGBA",
    "VIEWS",
    "HandRenderer",
    "rendering_available",
    "rendering_unavailable_reason",
]

Image = NDArray[np.uint8]
"""An (H, W, 3) RGB picture."""
RGBA = Sequence[float]

BACKDROP_RGBA = (0.93, 0.94, 0.96, 1.0)
"""The light grey-blue behind the hand (dark links and light fingertips both read against it)."""

VIEWS: tuple[str, ...] = ("front", "side", "top", "palm", "task")
"""The named views of :class:`HandRenderer`."""

_SHADOW_MAP_PX = 2048  # MuJoCo's default 4096 costs 2-3x the render time under software OpenGL
_OFFSCREEN_SAMPLES = 4  # multisample anti-aliasing
_FILL_DISTANCE = 1.12  # margin around the hand: its extent fills 1 / 1.12 of the picture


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
        :func:`~respilot.sim.pictures.render_configurations` fits it to the configurations it draws.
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

        ``colours`` overrides geoms' rgba in this picture only (geom id -> rgba; see :func:`respilot.sim.pictures.finger_geoms`).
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
