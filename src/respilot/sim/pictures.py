"""The simulated hand drawn at given joint configurations (no scene): the figures' renders.

Where it sits: beside the data path. :func:`render_configurations` draws a :class:`~respilot.hands.robot.RobotHand`
at configurations from anywhere (retargeters' outputs, calibration poses) for the calibration contact sheet and
the qualitative comparison; :func:`finger_geoms` tells which geoms belong to which finger, to colour them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.errors import ConfigError, UnknownNameError
from respilot.hands.robot import RobotHand
from respilot.sim.gl import _require_rendering
from respilot.sim.render import BACKDROP_RGBA, RGBA, HandRenderer, Image

__all__ = ["finger_geoms", "render_configurations"]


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
