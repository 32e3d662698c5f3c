"""Pipelines for worker-process tests: module-level, so a spawned child can import and build them."""

from __future__ import annotations

import os

from respilot.factory import build_pipeline
from respilot.frames import HandFrame
from respilot.hands.robot import RobotHand
from respilot.pipeline import Pipeline
from respilot.retarget.base import Retargeter, RetargetResult
from respilot.retarget.hkvm import HKVMRetargeter


def hkvm_pipeline() -> Pipeline:
    return build_pipeline(HKVMRetargeter(RobotHand.load("allegro_right")))


def failing_to_build() -> Pipeline:
    raise FileNotFoundError("no such calibration: op.json")


class _ExitsOnSecondFrame(Retargeter):
    name = "exits"

    def __init__(self, hand: RobotHand) -> None:
        super().__init__(hand)
        self.inner, self.calls = HKVMRetargeter(hand), 0

    def reset(self) -> None:
        self.inner.reset()

    def retarget(self, frame: HandFrame) -> RetargetResult:
        self.calls += 1
        if self.calls == 2:
            os._exit(3)  # the process dies as a segfaulting extension would
        return self.inner.retarget(frame)


def dying_pipeline() -> Pipeline:
    return build_pipeline(_ExitsOnSecondFrame(RobotHand.load("allegro_right")))
