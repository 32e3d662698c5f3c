"""Base retargeters by their settings type: the one table from a base's settings to its class.

Used by the factory (:mod:`respilot.factory`) and by the calibration, which labels the poses with the
base a residual is added to. The learned methods are built by the factory (they need a calibration).
"""

from __future__ import annotations

from respilot.config.baselines import IKConfig
from respilot.config.learned import BaseConfig
from respilot.config.vector_matching import DexPilotConfig, HKVMConfig
from respilot.errors import ConfigError
from respilot.hands.robot import RobotHand
from respilot.retarget.base import Retargeter

__all__ = ["build_base"]


def build_base(config: BaseConfig, hand: RobotHand) -> Retargeter:
    """The base retargeter these settings describe (HKVM, DexPilot or IK) on ``hand``."""
    if isinstance(config, HKVMConfig):
        from respilot.retarget.hkvm import HKVMRetargeter

        return HKVMRetargeter(hand, config)
    if isinstance(config, DexPilotConfig):
        from respilot.retarget.dexpilot import DexPilotRetargeter

        return DexPilotRetargeter(hand, config)
    if isinstance(config, IKConfig):
        from respilot.retarget.ik import IKRetargeter

        return IKRetargeter(hand, config)
    raise ConfigError(f"{type(config).__name__} is not the settings of a base retargeter (hkvm, dexpilot or ik)")
