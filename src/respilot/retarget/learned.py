"""The direct learned baselines of the paper: GP and NN, per finger straight from digit angles to V rows.

    q_d[f] = a( rows_f(q_h[f]) ),  clipped to the joint limits

with rows_f a per-finger model (:class:`~respilot.residual.ResidualModel`): a constant-mean GP for the GP
baseline, an MLP for the NN baseline, and no base retargeter. They learn only from the calibration poses,
which is why they overfit them (paper section 5.2). Joints of fingers the model does not cover stay at rest.
"""

from __future__ import annotations

import time

import numpy as np

from respilot.errors import ConfigError
from respilot.frames import HandFrame
from respilot.hands.robot import RobotHand
from respilot.residual.model import ResidualModel
from respilot.retarget.base import Retargeter, RetargetResult, Status, glove_angles_of

__all__ = ["LearnedRetargeter"]


class LearnedRetargeter(Retargeter):
    """The direct baseline of one operator; :attr:`name` is the model's kind (``gp`` or ``nn``)."""

    needs_glove_angles = True

    def __init__(self, hand: RobotHand, model: ResidualModel, *, config: object = None) -> None:
        super().__init__(hand, config)
        self.model = model
        self.name = model.kind
        index = []
        for finger, rows in zip(model.fingers, model.rows_per_finger, strict=True):
            if finger not in hand.fingers:
                raise ConfigError(f"the {model.kind} model has finger {finger!r} that hand {hand.name!r} lacks")
            joints = np.arange(hand.n_joints)[hand.finger_slice(finger)]
            if len(joints) != rows:
                raise ConfigError(
                    f"the {model.kind} model predicts {rows} joints for {finger}, hand {hand.name!r} has {len(joints)}"
                )
            index.append(joints)
        self._joints = np.concatenate(index)
        self._rest = hand.clip(np.zeros(hand.n_joints))
        self._q_previous = self._rest.copy()

    def reset(self) -> None:
        self._q_previous = self._rest.copy()

    def retarget(self, frame: HandFrame) -> RetargetResult:
        start = time.perf_counter()
        rows = self.model.predict(glove_angles_of(frame))
        q = self._rest.copy()
        q[self._joints] = np.arctan2(rows[:, 1], rows[:, 0])
        status, message = Status.CONVERGED, ""
        if not np.isfinite(q).all():
            q, status, message = self._q_previous, Status.HELD, f"{self.name} model returned a non-finite configuration"
        q = self.hand.clip(q)
        self._q_previous = q
        elapsed_ms = (time.perf_counter() - start) * 1e3
        return RetargetResult(q, status, float("nan"), 0, elapsed_ms, message, elapsed_ms)
