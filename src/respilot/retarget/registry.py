"""Method name -> retargeter, for the command line and scripts (``respilot retarget --method``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from respilot.errors import UnknownNameError
from respilot.hands.robot import RobotHand
from respilot.retarget.base import Retargeter
from respilot.retarget.hkvm import HKVMConfig, HKVMRetargeter


def _build_hkvm(hand: RobotHand, preset: str | Path | None) -> Retargeter:
    config = HKVMConfig.from_preset("hkvm") if preset is None else HKVMConfig.from_yaml(preset)
    return HKVMRetargeter(hand, config)


_BUILDERS: dict[str, Callable[[RobotHand, str | Path | None], Retargeter]] = {
    "hkvm": _build_hkvm,
}


def method_names() -> tuple[str, ...]:
    """Methods available to ``build_retargeter``."""
    return tuple(_BUILDERS)


def build_retargeter(method: str, hand: RobotHand, *, preset: str | Path | None = None) -> Retargeter:
    """A retargeter by method name, configured from its shipped preset or a preset file."""
    try:
        builder = _BUILDERS[method]
    except KeyError:
        raise UnknownNameError("retargeting method", method, _BUILDERS) from None
    return builder(hand, preset)
