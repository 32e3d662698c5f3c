"""Retargeters: HandFrame in, robot configuration out (the contract: :mod:`respilot.retarget.base`).

Bases: :class:`JointRetargeter`, :class:`IKRetargeter`, :class:`HKVMRetargeter`, :class:`DexPilotRetargeter`.
A base plus a residual model (GP, NN): :class:`ResidualRetargeter`. The direct learned baselines:
:class:`LearnedRetargeter`. Build any of them by name from settings and a calibration with
:func:`respilot.factory.build_retargeter`.
"""

from respilot.retarget.base import Retargeter, RetargetResult, Status, WarmStartedRetargeter
from respilot.retarget.dexpilot import DexPilotRetargeter
from respilot.retarget.hkvm import HKVMConfig, HKVMRetargeter
from respilot.retarget.ik import IKRetargeter
from respilot.retarget.joint import JointRetargeter
from respilot.retarget.learned import LearnedRetargeter
from respilot.retarget.residual import ResidualRetargeter
from respilot.retarget.vector_matching import DEXPILOT_VECTORS, KeypointVectors

__all__ = [
    "DEXPILOT_VECTORS",
    "DexPilotRetargeter",
    "HKVMConfig",
    "HKVMRetargeter",
    "IKRetargeter",
    "JointRetargeter",
    "KeypointVectors",
    "LearnedRetargeter",
    "ResidualRetargeter",
    "RetargetResult",
    "Retargeter",
    "Status",
    "WarmStartedRetargeter",
]
