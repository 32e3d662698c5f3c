"""A base retargeter plus a learned residual: Res-GP (the method) and Res-NN, on any base.

    q_d[f] = a( V(q_base[f]) + rows_f(q_h[f]) ),  clipped to the joint limits        (paper Algorithm 2, lines 2-7)

with q_base from any base retargeter (HKVM in the paper; DexPilot or IK work the same way), rows_f the
residual model's output for finger f at the operator's digit angles (:class:`~respilot.residual.ResidualModel`:
a GP per finger for Res-GP, an MLP per finger for Res-NN) and a() the per-row atan2. Frames that carry only
keypoints get their glove angles from the inverse human model, low-passed
(:mod:`respilot.retarget.derived_angles`: the inverse amplifies tracking noise). With anchors (a warm-started base and
:mod:`respilot.retarget.anchors`) the base is kept in the basin each calibration pose was labelled in.
In the data path: HandFrame -> base -> residual -> q_d (then constraints and the filter).
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from respilot.config.learned import AnchorOptions
from respilot.errors import ConfigError
from respilot.frames import HandFrame
from respilot.residual.model import ResidualModel
from respilot.retarget.anchors import AnchorCheck, BasinAnchors
from respilot.retarget.base import Retargeter, RetargetResult, Status, WarmStartedRetargeter
from respilot.retarget.derived_angles import DerivedAngleFilter

__all__ = ["ResidualRetargeter"]

_METHOD = {"gp": "resgp", "nn": "resnn"}


class ResidualRetargeter(Retargeter):
    """``base`` plus ``residual``; :attr:`name` is ``resgp`` for a GP residual, ``resnn`` for an NN one.

    Args:
        base: any retargeter (its hand is this one's).
        residual: per-finger V rows for some or all of the hand's fingers (the others keep the base's joints).
        anchors: the calibration poses and their base configurations (needs a warm-started base), or None.
        anchor_options: how the anchoring checks (default :class:`~respilot.config.AnchorOptions`).
        config: the settings this retargeter was built from (kept for reference).

    :attr:`derived_angles` gives the residual its angles: a glove's as they are, those derived from keypoints
    low-passed (:mod:`respilot.retarget.derived_angles`; replace it with ``DerivedAngleFilter(None)`` for none).
    """

    needs_glove_angles = True

    def __init__(
        self,
        base: Retargeter,
        residual: ResidualModel,
        *,
        anchors: BasinAnchors | None = None,
        anchor_options: AnchorOptions | None = None,
        config: object = None,
    ) -> None:
        super().__init__(base.hand, config)
        self.derived_angles = DerivedAngleFilter()
        self.base = base
        self.residual = residual
        self.human_hand = base.human_hand
        self.name = _METHOD.get(residual.kind, f"res{residual.kind}")
        hand = base.hand
        unknown = [f for f in residual.fingers if f not in hand.fingers]
        if unknown:
            raise ConfigError(
                f"the residual has fingers {unknown} that hand {hand.name!r} lacks (fingers: {', '.join(hand.fingers)})"
            )
        index = []
        for finger, rows in zip(residual.fingers, residual.rows_per_finger, strict=True):
            joints = np.arange(hand.n_joints)[hand.finger_slice(finger)]
            if len(joints) != rows:
                raise ConfigError(f"the residual predicts {rows} joints for {finger}, hand {hand.name!r} has {len(joints)}")
            index.append(joints)
        self._joints = np.concatenate(index)
        self.anchoring: AnchorCheck | None = None
        if anchors is not None:
            if not isinstance(base, WarmStartedRetargeter):
                raise ConfigError(f"anchors need a warm-started base retargeter; {base.name!r} is not one")
            if anchors.base_q_rad.shape[1] != hand.n_joints:
                raise ConfigError(f"anchor configurations have {anchors.base_q_rad.shape[1]} joints, the hand {hand.n_joints}")
            self.anchoring = AnchorCheck(anchors, anchor_options or AnchorOptions())
        self._q_previous = hand.clip(np.zeros(hand.n_joints))

    def reset(self) -> None:
        self.base.reset()
        self.derived_angles.reset()
        if self.anchoring is not None:
            self.anchoring.reset()
        self._q_previous = self.hand.clip(np.zeros(self.hand.n_joints))

    def compose(self, q_base: NDArray[np.float64], glove_angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """q_d (not clipped) from a (n,) base configuration and the operator's (20,) glove angles."""
        rows = self.residual.predict(glove_angles_rad)
        q = np.array(q_base, dtype=np.float64)
        base = q[self._joints]
        q[self._joints] = np.arctan2(np.sin(base) + rows[:, 1], np.cos(base) + rows[:, 0])
        return q

    def retarget(self, frame: HandFrame) -> RetargetResult:
        start = time.perf_counter()
        angles = self.derived_angles.angles(frame)
        after_angles = time.perf_counter()
        base = self.base.retarget(frame)
        if self.anchoring is not None:
            base = self.anchoring.apply(self.base, frame, angles, base)  # type: ignore[arg-type]
        after_base = time.perf_counter()
        q = self.compose(base.q, angles)
        status, message = base.status, base.message
        if not np.isfinite(q).all():
            q, status, message = self._q_previous, Status.HELD, f"{self.name} residual returned a non-finite configuration"
        q = self.hand.clip(q)
        self._q_previous = q
        end = time.perf_counter()
        residual_ms = (after_angles - start + end - after_base) * 1e3
        return RetargetResult(q, status, base.cost, base.n_evals, (end - start) * 1e3, message, residual_ms)
