"""The control side of teleoperation: the latest q_c, filtered at the control rate, made safe to send.

The control loop ticks at the control rate (300 Hz by default), on its own clock, whether or not a new
q_c has arrived: each tick moves q_target toward the latest q_c with the exponential filter of the paper
(or, with ``filter="one_euro"``, the speed-adaptive filter of :mod:`respilot.pipeline.one_euro`), optionally
limits each joint's change per tick, and holds the last command when the input has gone stale. Staleness
is judged on the control clock only: how long ago (control time) the frame behind the latest q_c was
received. Every command is finite and inside the joint limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from respilot.errors import ConfigError
from respilot.hands.robot import RobotHand
from respilot.optim.report import Status
from respilot.pipeline.core import PipelineResult
from respilot.pipeline.filter import ExponentialFilter
from respilot.pipeline.one_euro import OneEuroFilter, OneEuroSettings

__all__ = ["FILTERS", "Command", "Controller", "ControllerConfig"]

FILTERS = ("exponential", "one_euro")
"""The command filters: the paper's exponential filter (the default) and the speed-adaptive One Euro filter."""


@dataclass(frozen=True)
class ControllerConfig:
    """Attributes:
    control_rate_hz: how often :meth:`Controller.tick` is called (the paper: 300).
    filter_alpha: exponential filter weight per tick (the paper: 0.01 at 300 Hz).
    stale_timeout_s: with no new q_c for this long (control clock) the command is held (status ``stale``).
    max_joint_speed_rad_s: optional per-joint speed limit of the command (None: the filter alone).
    filter: ``exponential`` (the paper's, with ``filter_alpha``) or ``one_euro`` (with ``one_euro``).
    one_euro: the One Euro filter's cutoffs and beta (used with ``filter="one_euro"``).
    """

    control_rate_hz: float = 300.0
    filter_alpha: float = 0.01
    stale_timeout_s: float = 0.25
    max_joint_speed_rad_s: float | None = None
    filter: Literal["exponential", "one_euro"] = "exponential"
    one_euro: OneEuroSettings = field(default_factory=OneEuroSettings)

    def __post_init__(self) -> None:
        if self.filter not in FILTERS:
            raise ConfigError(f"unknown command filter {self.filter!r}; known: {', '.join(FILTERS)}")
        if not isinstance(self.one_euro, OneEuroSettings):
            raise ConfigError(f"one_euro must be OneEuroSettings, got {type(self.one_euro).__name__}")
        if not (np.isfinite(self.control_rate_hz) and self.control_rate_hz > 0):
            raise ConfigError(f"control_rate_hz must be positive, got {self.control_rate_hz}")
        if not (np.isfinite(self.stale_timeout_s) and self.stale_timeout_s > 0):
            raise ConfigError(f"stale_timeout_s must be positive, got {self.stale_timeout_s}")
        if self.max_joint_speed_rad_s is not None and not self.max_joint_speed_rad_s > 0:
            raise ConfigError(f"max_joint_speed_rad_s must be positive or None, got {self.max_joint_speed_rad_s}")
        if self.filter == "one_euro":
            self.one_euro.check_rate(self.control_rate_hz)


class Command(NamedTuple):
    """One command to the robot.

    Attributes:
        time_s: control-clock time of the tick [s].
        q: (n,) joint targets [rad] in the hand's joint order, finite and within limits.
        status: ``converged`` normally; ``stale`` while holding for lack of input; the pipeline's status
            (``held``, ``infeasible``, ...) when the latest frame had a problem.
        message: why, when not converged.
        q_c: (n,) the latest desired configuration the filter moves toward (None before the first).
        constrained: R_c of the latest pipeline result.
    """

    time_s: float
    q: NDArray[np.float64]
    status: Status
    message: str
    q_c: NDArray[np.float64] | None = None
    constrained: frozenset[str] = frozenset()


class Controller:
    """Pipeline results in (at the input rate), filtered safe commands out (at the control rate)."""

    def __init__(self, hand: RobotHand, config: ControllerConfig | None = None) -> None:
        self.hand = hand
        self.config = config if config is not None else ControllerConfig()
        initial = hand.clip(np.zeros(hand.n_joints))
        self.filter: ExponentialFilter | OneEuroFilter
        if self.config.filter == "one_euro":
            self.filter = OneEuroFilter(self.config.one_euro, self.config.control_rate_hz, initial)
        else:
            self.filter = ExponentialFilter(self.config.filter_alpha, initial)
        self._latest_q_c = self.filter.value
        self._latest: PipelineResult | None = None
        self._received_s: float | None = None
        self._max_step = (
            None if self.config.max_joint_speed_rad_s is None else self.config.max_joint_speed_rad_s / self.config.control_rate_hz
        )

    @property
    def latest(self) -> PipelineResult | None:
        """The latest pipeline result."""
        return self._latest

    def update(self, result: PipelineResult, *, received_s: float) -> None:
        """Take a new q_c; ``received_s`` is when its frame arrived, on the control clock."""
        if not np.isfinite(received_s):
            raise ConfigError(f"received_s must be a finite control-clock time, got {received_s}")
        q_c = np.asarray(result.q_c, dtype=np.float64)
        if q_c.shape == (self.hand.n_joints,) and np.isfinite(q_c).all():
            self._latest_q_c = self.hand.clip(q_c)
        self._latest = result
        self._received_s = received_s

    def tick(self, now_s: float, *, periods: float = 1.0) -> Command:
        """One control tick at control-clock time ``now_s``; ``periods``: how many control periods it spans
        (1 on the fixed grid; less for a tick a new result brought forward, see
        :class:`~respilot.pipeline.loop.LoopRunner`'s ``responsive``), for the filter and the speed limit."""
        if self._received_s is None or now_s - self._received_s > self.config.stale_timeout_s:
            waited = "no frame yet" if self._received_s is None else f"no frame for {now_s - self._received_s:.3f} s"
            return Command(
                now_s,
                self.filter.hold(),
                Status.STALE,
                f"input stale ({waited}); holding the last command",
                *self._latest_fields(),
            )
        previous = self.filter.value
        target = self.filter.tick(self._latest_q_c, periods)
        if self._max_step is not None:
            step = self._max_step * periods
            target = previous + np.clip(target - previous, -step, step)
            self.filter.override(target)
        target = self.hand.clip(target)
        status, message = Status.CONVERGED, ""
        if self._latest is not None and self._latest.status not in (Status.CONVERGED, Status.ROUNDOFF):
            status, message = self._latest.status, self._latest.message
        return Command(now_s, target, status, message, *self._latest_fields())

    def _latest_fields(self) -> tuple[NDArray[np.float64] | None, frozenset[str]]:
        if self._latest is None:
            return None, frozenset()
        return self._latest_q_c.copy(), self._latest.constrained

    def reset(self) -> None:
        self.filter.reset()
        self._latest_q_c = self.filter.value
        self._latest = None
        self._received_s = None
