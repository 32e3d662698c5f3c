"""Retargeters and pipelines from settings: the one place that turns a method name or a settings struct
(and, for the learned methods, an operator's calibration) into a working object.

Above the core: it may read calibration files and train networks; nothing in the core imports it. Used
by the command line, the evaluation, the benchmarks and anyone building a pipeline::

    retargeter = build_retargeter("resgp", hand, calibration="operator.json")
    pipeline = build_pipeline(retargeter, distance_m=0.01)

Settings come from, in order: an explicit ``preset`` (a shipped name or a YAML/JSON file), the
calibration's own settings (``resgp``: the base its residuals were fitted against), the shipped preset
named like the method.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
from numpy.typing import NDArray

from respilot.calibration.file import load_calibration
from respilot.calibration.model import Calibration
from respilot.config.baselines import JointConfig
from respilot.config.learned import GPConfig, NNConfig, ResGPConfig, ResidualMethodConfig, ResNNConfig
from respilot.config.load import METHODS, AnyMethodConfig, load_config, method_of, validated
from respilot.config.pipeline_methods import INTENT_METHODS, PIPELINE_METHODS
from respilot.config.schema import MethodConfig
from respilot.config.vector_matching import VectorMatchingConfig, without_continuity
from respilot.constraints import ConstraintConfig, ConstraintProjector
from respilot.errors import ConfigError, MissingInputError, UnknownNameError
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.io.toggles import ConstraintToggles
from respilot.pipeline.core import Pipeline
from respilot.pipeline.intent import PinchIntent
from respilot.retarget.anchors import BasinAnchors
from respilot.retarget.base import Retargeter
from respilot.retarget.bases import build_base
from respilot.retarget.joint import JointRetargeter
from respilot.retarget.learned import LearnedRetargeter
from respilot.retarget.residual import ResidualRetargeter
from respilot.retarget.vector_matching.vectors import MissingVectorKeypointError

__all__ = [
    "build_pipeline",
    "build_retargeter",
    "constraint_for",
    "human_hand_of",
    "intent_for",
    "method_names",
    "pipeline_recipe",
    "resolve_config",
    "retargeting_method",
    "with_epochs",
]

CALIBRATED = ("joint", "nn", "gp", "resnn", "resgp")
"""Methods that need an operator calibration (Joint: the operator's range of motion from it)."""


def retargeting_method(method: str) -> str:
    """The retargeting method of a method name (``resgp_intent`` -> ``resgp``; others unchanged)."""
    return INTENT_METHODS.get(method, method)


def intent_for(method: str, calibration: Calibration | str | Path | None, hand: RobotHand | None = None) -> PinchIntent | None:
    """The pinch-intent stage of a pipeline method (None for the plain methods): the calibration's thresholds
    (:meth:`PinchIntent.from_samples`, with the calibration settings' human model), or the documented defaults without one."""
    if method not in INTENT_METHODS:
        return None
    fingers = PIPELINE_METHODS[method].intent_fingers
    if calibration is None:
        return PinchIntent.default(max_intent=fingers)
    if not isinstance(calibration, Calibration):
        calibration = load_calibration(calibration, hand=hand)
    return PinchIntent.from_samples(calibration.samples, human_hand_of(calibration.settings), max_intent=fingers)


def constraint_for(method: str, distance_m: float = 0.01) -> ConstraintConfig:
    """The constraint projection's settings of a method name: the paper's (``distance_m``) for the plain
    methods, with the self-collision stage for the pipeline methods that have it (``resgp_intent``)."""
    recipe = PIPELINE_METHODS.get(method)
    margin_m = None if recipe is None else recipe.self_collision_margin_m
    return ConstraintConfig(distance_m=distance_m, self_collision_margin_m=margin_m)


def method_names() -> tuple[str, ...]:
    """Every method :func:`build_retargeter` knows, in the paper's table order."""
    return tuple(METHODS)


def resolve_config(
    method: str | MethodConfig, *, preset: str | Path | None = None, calibration: Calibration | None = None
) -> Any:
    """The settings of ``method``: given, from ``preset``, from the calibration (``resgp``) or the shipped preset."""
    if not isinstance(method, str):
        return validated(method)
    method = retargeting_method(method)
    if method not in METHODS:
        raise UnknownNameError("retargeting method", method, METHODS)
    if preset is not None:
        config = load_config(preset)
        if method_of(config) != method:
            raise ConfigError(f"preset {preset} is for method {method_of(config)!r}, not {method!r}")
        return config
    if method == "resgp" and calibration is not None:
        return calibration.settings
    return load_config(method)


def _calibration(method: str, calibration: Calibration | str | Path | None, hand: RobotHand) -> Calibration:
    if calibration is None:
        raise MissingInputError(
            f"method {method!r} needs an operator calibration (respilot calibrate ... --out FILE; then --calibration FILE)"
        )
    if isinstance(calibration, Calibration):
        calibration.check_hand(hand)
        return calibration
    return load_calibration(calibration, hand=hand)


def build_retargeter(
    method: str | AnyMethodConfig,
    hand: RobotHand,
    *,
    preset: str | Path | None = None,
    calibration: Calibration | str | Path | None = None,
    recorded_angles_rad: NDArray[np.float64] | None = None,
) -> Retargeter:
    """A retargeter by method name (or settings), for ``hand``.

    Args:
        method: ``joint``, ``ik``, ``hkvm``, ``dexpilot``, ``nn``, ``gp``, ``resnn``, ``resgp``, or settings.
        preset: settings to use instead of the method's shipped preset (a name or a file).
        calibration: the operator's calibration (a :class:`Calibration` or its file) for the learned
            methods and Joint.
        recorded_angles_rad: Joint only: (T, 20) recorded glove angles whose range to map (default: the
            calibration's poses).

    Raises:
        ConfigError: settings for another hand, a residual method whose base differs from the base the
            calibration was fitted against, a calibration without the GP baseline.
        MissingInputError: a learned method (or Joint without ``recorded_angles_rad``) without a calibration.
    """
    if isinstance(method, str):
        method = retargeting_method(method)
    name = method if isinstance(method, str) else method_of(method)
    try:
        return _build(method, name, hand, preset, calibration, recorded_angles_rad)
    except MissingVectorKeypointError as error:
        source = (
            f"preset {str(preset)!r}"
            if preset is not None
            else (f"preset {name!r}" if isinstance(method, str) else "the settings")
        )
        if isinstance(method, str) and preset is None and name == "resgp" and calibration is not None:
            source = "the calibration's settings"
        raise MissingVectorKeypointError(error.kind, error.name, error.known, f"{source}: {error}") from None


def _build(
    method: str | AnyMethodConfig,
    name: str,
    hand: RobotHand,
    preset: str | Path | None,
    calibration: Calibration | str | Path | None,
    recorded_angles_rad: NDArray[np.float64] | None,
) -> Retargeter:
    loaded = None
    if name in CALIBRATED and not (name == "joint" and recorded_angles_rad is not None):
        loaded = _calibration(name, calibration, hand)
    config = resolve_config(method, preset=preset, calibration=loaded)
    if config.hand is not None and config.hand != hand.name:
        raise ConfigError(f"the {name} settings are for hand {config.hand!r}, not {hand.name!r}")
    if isinstance(config, JointConfig):
        if recorded_angles_rad is None:
            assert loaded is not None
            recorded_angles_rad = np.stack([sample.glove_angles_rad for sample in loaded.samples])
        return JointRetargeter.from_recording(hand, recorded_angles_rad, config)
    if loaded is None:
        return build_base(config, hand)
    if isinstance(config, ResGPConfig):
        _check_base(config, loaded)
        return _residual(config, hand, loaded.residual, loaded.anchors())
    if isinstance(config, GPConfig):
        if loaded.direct is None:
            raise ConfigError("this calibration has no GP baseline (it was fitted without it); recalibrate to use --method gp")
        return LearnedRetargeter(hand, loaded.direct, config=config)
    if isinstance(config, (NNConfig, ResNNConfig)):
        return _neural(config, hand, loaded)
    raise ConfigError(f"no retargeter for {type(config).__name__}")


def _same_labels(config: ResidualMethodConfig, calibration: Calibration) -> bool:
    """Whether ``config`` labels the calibration poses as the calibration did (same base settings, whichever
    hand the presets name, and the same labelling)."""
    mine, theirs = (_labelling(config.base), _labelling(calibration.settings.base))
    return bool(mine == theirs and config.labels == calibration.settings.labels)


def _labelling(base: MethodConfig) -> MethodConfig:
    """The part of base settings that decides the labels: not the hand the preset names, nor the run-time
    continuity and recovery (the labels are eq. 1's basins)."""
    base = msgspec.structs.replace(base, hand=None)
    return without_continuity(base) if isinstance(base, VectorMatchingConfig) else base


def _check_base(config: ResidualMethodConfig, calibration: Calibration) -> None:
    if not _same_labels(config, calibration):
        raise ConfigError(
            f"this calibration's residuals were fitted against a {method_of(calibration.settings.base)} base labelled "
            f"'{calibration.settings.labels}'; a residual only applies to the base it was fitted against "
            "(recalibrate with these settings: respilot calibrate --preset ...)"
        )


def _residual(config: ResidualMethodConfig, hand: RobotHand, model: Any, anchors: BasinAnchors) -> ResidualRetargeter:
    base = build_base(config.base, hand)
    return ResidualRetargeter(
        base, model, anchors=anchors if config.anchors is not None else None, anchor_options=config.anchors, config=config
    )


def _neural(config: NNConfig | ResNNConfig, hand: RobotHand, calibration: Calibration) -> Retargeter:
    """Train the NN baselines' networks on the calibration (torch; seeded, so the same networks every time)."""
    from respilot.calibration.dataset import build_datasets
    from respilot.calibration.labels import base_labels, labelling_base
    from respilot.residual.nn_training import train_residual

    base_q = calibration.base_q_rad
    if isinstance(config, ResNNConfig) and not _same_labels(config, calibration):
        base_q = base_labels(calibration.samples, labelling_base(config.base, hand), config.labels).q_rad  # labels for this base
    datasets = build_datasets(calibration.samples, base_q, hand)
    residual = isinstance(config, ResNNConfig)
    jobs = {f: (d.inputs_rad, d.label_targets, d.base_targets if residual else None) for f, d in datasets.items()}
    model, training = train_residual(jobs, config.network)
    if isinstance(config, ResNNConfig):
        angles = np.stack([s.glove_angles_rad for s in calibration.samples])
        retargeter: Retargeter = _residual(config, hand, model, BasinAnchors(angles, base_q))
    else:
        retargeter = LearnedRetargeter(hand, model, config=config)
    retargeter.training = training  # type: ignore[attr-defined]
    return retargeter


def build_pipeline(
    retargeter: Retargeter,
    *,
    distance_m: float = 0.01,
    constrained: Iterable[str] = (),
    constraint: ConstraintConfig | None = None,
    intent: PinchIntent | None = None,
) -> Pipeline:
    """Algorithm 2 around ``retargeter``: its hand's constraint projection (``distance_m``, the paper's 1 cm,
    unless ``constraint`` is given) and toggles of every non-thumb finger with a tip (``constrained`` on at
    the start); ``intent``: the opt-in pinch-intent stage (:func:`intent_for`)."""
    hand = retargeter.hand
    config = constraint if constraint is not None else ConstraintConfig(distance_m=distance_m)
    fingers = tuple(f for f in hand.fingertips if f != "thumb")
    toggles = ConstraintToggles(fingers, initial=tuple(constrained))
    return Pipeline(retargeter, ConstraintProjector(hand, config), toggles, intent=intent)


def with_epochs(config: NNConfig | ResNNConfig, epochs: int) -> NNConfig | ResNNConfig:
    """NN settings trained for ``epochs`` instead (the learning-rate step moved to 40 % of them, at most the preset's)."""
    network = msgspec.structs.replace(config.network, epochs=epochs, drop_epoch=min(config.network.drop_epoch, int(0.4 * epochs)))
    return msgspec.structs.replace(config, network=network)


def human_hand_of(config: MethodConfig) -> HumanHand:
    """The human model a method's settings use for glove-only frames (the base's for a residual method)."""
    size = getattr(config, "human_hand", None) or getattr(getattr(config, "base", None), "human_hand", None)
    return HumanHand() if size is None else HumanHand(size.length_m, size.breadth_m)


def _pipeline_from_recipe(
    method: str | AnyMethodConfig,
    hand: RobotHand,
    preset: str | Path | None,
    calibration: Calibration | str | Path | None,
    distance_m: float,
    constrained: tuple[str, ...],
) -> Pipeline:
    retargeter = build_retargeter(method, hand, preset=preset, calibration=calibration)
    if not isinstance(method, str):
        return build_pipeline(retargeter, distance_m=distance_m, constrained=constrained)
    constraint, intent = constraint_for(method, distance_m), intent_for(method, calibration, hand)
    return build_pipeline(retargeter, constrained=constrained, constraint=constraint, intent=intent)


def pipeline_recipe(
    method: str | AnyMethodConfig,
    hand: RobotHand,
    *,
    preset: str | Path | None = None,
    calibration: Calibration | str | Path | None = None,
    distance_m: float = 0.01,
    constrained: Iterable[str] = (),
) -> Callable[[], Pipeline]:
    """A picklable function that builds this pipeline (for :class:`respilot.pipeline.ProcessWorker`, which
    calls it in the worker process: a retargeter's solvers cannot be sent between processes, its recipe can)."""
    return functools.partial(_pipeline_from_recipe, method, hand, preset, calibration, distance_m, tuple(constrained))
