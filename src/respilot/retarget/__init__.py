"""Retargeters: HandFrame in, robot configuration out (see :mod:`respilot.retarget.base`)."""

from respilot.retarget.base import Retargeter, RetargetResult, Status
from respilot.retarget.hkvm import HKVMConfig, HKVMRetargeter
from respilot.retarget.registry import build_retargeter, method_names
from respilot.retarget.vectors import DEXPILOT_VECTORS, KeypointVectors

__all__ = [
    "DEXPILOT_VECTORS",
    "HKVMConfig",
    "HKVMRetargeter",
    "KeypointVectors",
    "RetargetResult",
    "Retargeter",
    "Status",
    "build_retargeter",
    "method_names",
]
