"""Method name -> retargeter, for the command line and scripts (``respilot retarget --method``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from respilot.errors import MissingInputError, UnknownNameError
from respilot.hands.robot import RobotHand
from respilot.retarget.base import Retargeter
from respilot.retarget.hkvm import HKVMConfig, HKVMRetargeter


def _build_hkvm(hand: RobotHand, preset: str | Path | None, calibration: str | Path | None) -> Retargeter:
    config = HKVMConfig.from_preset("hkvm") if preset is None else HKVMConfig.from_yaml(preset)
    return HKVMRetargeter(hand, config)


def _needs_calibration(method: str, calibration: str | Path | None, hand: RobotHand):  # type: ignore[no-untyped-def]
    if calibration is None:
        raise MissingInputError(
            f"method {method!r} needs an operator calibration (respilot calibrate ... --out FILE; then --calibration FILE)"
        )
    from respilot.calibration.file import load_calibration

    return load_calibration(calibration, hand=hand)


def _build_resgp(hand: RobotHand, preset: str | Path | None, calibration: str | Path | None) -> Retargeter:
    from respilot.retarget.residual import ResGPRetargeter

    return ResGPRetargeter(hand, _needs_calibration("resgp", calibration, hand))


def _build_gp(hand: RobotHand, preset: str | Path | None, calibration: str | Path | None) -> Retargeter:
    from respilot.retarget.learned import GPRetargeter

    return GPRetargeter(hand, _needs_calibration("gp", calibration, hand))


def _build_ik(hand: RobotHand, preset: str | Path | None, calibration: str | Path | None) -> Retargeter:
    from respilot.retarget.ik import IKConfig, IKRetargeter

    return IKRetargeter(hand, IKConfig.from_preset("ik") if preset is None else IKConfig.from_yaml(preset))


def _build_dexpilot(hand: RobotHand, preset: str | Path | None, calibration: str | Path | None) -> Retargeter:
    from respilot.retarget.dexpilot import DexPilotConfig, DexPilotRetargeter

    return DexPilotRetargeter(
        hand, DexPilotConfig.from_preset("dexpilot") if preset is None else DexPilotConfig.from_yaml(preset)
    )


def _build_neural(method: str) -> Callable[[RobotHand, str | Path | None, str | Path | None], Retargeter]:
    def build(hand: RobotHand, preset: str | Path | None, calibration: str | Path | None) -> Retargeter:
        from respilot.retarget.neural import NNConfig, NNRetargeter, ResNNRetargeter

        config = NNConfig.from_preset("nn") if preset is None else NNConfig.from_yaml(preset)
        cls = NNRetargeter if method == "nn" else ResNNRetargeter
        return cls(hand, _needs_calibration(method, calibration, hand), config)  # trains the networks (seeded)

    return build


def _build_joint(hand: RobotHand, preset: str | Path | None, calibration: str | Path | None) -> Retargeter:
    from respilot.retarget.joint import JointRetargeter
    from respilot.retarget.presets import load_preset_dict

    operator = _needs_calibration("joint", calibration, hand)  # the operator's recorded range: their calibration poses
    angles = np.stack([sample.glove_angles_rad for sample in operator.samples])
    return JointRetargeter.from_recording(hand, angles, load_preset_dict(preset if preset is not None else "joint"))


_BUILDERS: dict[str, Callable[[RobotHand, str | Path | None, str | Path | None], Retargeter]] = {
    "hkvm": _build_hkvm,
    "joint": _build_joint,
    "ik": _build_ik,
    "dexpilot": _build_dexpilot,
    "nn": _build_neural("nn"),
    "gp": _build_gp,
    "resnn": _build_neural("resnn"),
    "resgp": _build_resgp,
}


def method_names() -> tuple[str, ...]:
    """Methods available to ``build_retargeter``."""
    return tuple(_BUILDERS)


def build_retargeter(
    method: str, hand: RobotHand, *, preset: str | Path | None = None, calibration: str | Path | None = None
) -> Retargeter:
    """A retargeter by method name, configured from its shipped preset or a preset file; the learned
    methods (``gp``, ``resgp``) load the operator's calibration file."""
    try:
        builder = _BUILDERS[method]
    except KeyError:
        raise UnknownNameError("retargeting method", method, _BUILDERS) from None
    return builder(hand, preset, calibration)
