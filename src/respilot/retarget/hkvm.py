"""HKVM: the hand keypoint vector matching base retargeter (paper eq. 1).

    q_o*(q_h) = argmin_q  sum_i ||r_i(q) - beta h_i(q_h)||^2 + gamma ||q||^2,  lower <= q <= upper

with the 10 DexPilot vectors, beta = 1.6, gamma = 0.0025 (the paper's settings, in the ``hkvm`` preset).
Two solvers: ``newton`` (default; projected Newton with the exact Hessian, :mod:`respilot.optim.box_newton`)
and ``slsqp`` (the paper's NLopt LD_SLSQP with the analytic gradient, kept as the reference mode). Both
warm-start at the previous output (the zero configuration, clipped into the limits, at the start) and
honour an optional per-frame time budget. In the data path: HandFrame -> HKVM -> q_d (then residual,
constraints, filter).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from respilot.errors import ConfigError
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.optim import BoxNewton, SlsqpSolver, SolveReport
from respilot.retarget.base import Retargeter, RetargetResult, Status
from respilot.retarget.hkvm_objective import HKVMObjective
from respilot.retarget.presets import PresetConfig, check_keys, preset_body
from respilot.retarget.vectors import DEXPILOT_VECTORS, KeypointVectors

SOLVERS = ("newton", "slsqp")


@dataclass(frozen=True)
class NewtonOptions:
    """Stopping rules of the projected Newton solver (see :class:`respilot.optim.BoxNewton`)."""

    decrease_tol: float = 1e-10
    gradient_tol: float = 1e-9
    max_evals: int = 30


@dataclass(frozen=True)
class SlsqpOptions:
    """Stopping rules of NLopt SLSQP."""

    ftol_rel: float = 1e-6
    xtol_rel: float = 0.0
    max_evals: int = 200


def vector_matching_kwargs(raw: dict[str, Any], source: str) -> dict[str, Any]:
    """Config keyword arguments from the preset keys every vector-matching method shares: ``solver``,
    ``vectors``, ``newton``, ``slsqp`` and ``human_hand`` (HKVM and DexPilot). Raises ConfigError,
    TypeError or ValueError on malformed values."""
    kwargs: dict[str, Any] = {}
    if "solver" in raw:
        kwargs["solver"] = str(raw["solver"])
    if "vectors" in raw:
        kwargs["vectors"] = tuple((str(a), str(b)) for a, b in raw["vectors"])
    if "newton" in raw:
        check_keys(raw["newton"], {f.name for f in fields(NewtonOptions)}, f"{source} newton")
        kwargs["newton"] = NewtonOptions(**raw["newton"])
    if "slsqp" in raw:
        check_keys(raw["slsqp"], {f.name for f in fields(SlsqpOptions)}, f"{source} slsqp")
        kwargs["slsqp"] = SlsqpOptions(**raw["slsqp"])
    if "human_hand" in raw:
        check_keys(raw["human_hand"], {"length_m", "breadth_m"}, f"{source} human_hand")
        kwargs["human_hand_length_m"] = float(raw["human_hand"].get("length_m", 0.19))
        kwargs["human_hand_breadth_m"] = float(raw["human_hand"].get("breadth_m", 0.085))
    return kwargs


@dataclass(frozen=True)
class HKVMConfig(PresetConfig):
    """HKVM settings; :meth:`from_preset` / :meth:`from_yaml` read them from a YAML preset.

    Attributes:
        beta: scale from human to robot vectors.
        gamma: weight of the ``||q||^2`` regulariser [1/rad^2, in the cost's m^2 units].
        vectors: (origin, target) robot keypoint names of the matched vectors.
        solver: ``"newton"`` or ``"slsqp"``.
        time_budget_ms: per-frame solver time cap [ms] or None (the paper: 100).
        human_hand_length_m, human_hand_breadth_m: the human model used for frames that carry only
            glove angles.
        cold_start_both_solvers: on the first frame (no warm start yet) run both solvers from the
            initial configuration and keep the lower cost. The objective has several local minima
            (e.g. mirrored abductions) and the first frame picks the basin later frames track; the two
            solvers' different paths often end in different basins, so this costs one extra solve once.
    """

    PRESET: ClassVar[str] = "hkvm"

    beta: float = 1.6
    gamma: float = 0.0025
    vectors: tuple[tuple[str, str], ...] = DEXPILOT_VECTORS
    solver: str = "newton"
    time_budget_ms: float | None = 100.0
    newton: NewtonOptions = field(default_factory=NewtonOptions)
    slsqp: SlsqpOptions = field(default_factory=SlsqpOptions)
    human_hand_length_m: float = 0.19
    human_hand_breadth_m: float = 0.085
    cold_start_both_solvers: bool = True

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ConfigError(f"HKVM solver must be one of {SOLVERS}, got {self.solver!r}")
        if not (np.isfinite(self.beta) and self.beta > 0):
            raise ConfigError(f"HKVM beta must be positive, got {self.beta}")
        if not (np.isfinite(self.gamma) and self.gamma >= 0):
            raise ConfigError(f"HKVM gamma must be >= 0, got {self.gamma}")
        if self.time_budget_ms is not None and not self.time_budget_ms > 0:
            raise ConfigError(f"HKVM time_budget_ms must be positive or null, got {self.time_budget_ms}")

    @classmethod
    def from_dict(cls, raw: dict[str, Any], *, source: str = "<dict>") -> HKVMConfig:
        raw = preset_body(raw, ("hkvm",), source)
        check_keys(raw, {f.name for f in fields(cls)} - {"human_hand_length_m", "human_hand_breadth_m"} | {"human_hand"}, source)
        kwargs: dict[str, Any] = {}
        try:
            for key in ("beta", "gamma"):
                if key in raw:
                    kwargs[key] = float(raw[key])
            if "cold_start_both_solvers" in raw:
                kwargs["cold_start_both_solvers"] = bool(raw["cold_start_both_solvers"])
            if "time_budget_ms" in raw:
                kwargs["time_budget_ms"] = None if raw["time_budget_ms"] is None else float(raw["time_budget_ms"])
            kwargs.update(vector_matching_kwargs(raw, source))
        except (TypeError, ValueError) as error:
            if isinstance(error, ConfigError):
                raise
            raise ConfigError(f"{source}: malformed HKVM preset: {error}") from None
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """The preset form of this config (``from_dict(to_dict())`` gives it back)."""
        return {
            "method": "hkvm",
            "beta": self.beta,
            "gamma": self.gamma,
            "vectors": [list(pair) for pair in self.vectors],
            "solver": self.solver,
            "time_budget_ms": self.time_budget_ms,
            "cold_start_both_solvers": self.cold_start_both_solvers,
            "newton": {f.name: getattr(self.newton, f.name) for f in fields(NewtonOptions)},
            "slsqp": {f.name: getattr(self.slsqp, f.name) for f in fields(SlsqpOptions)},
            "human_hand": {"length_m": self.human_hand_length_m, "breadth_m": self.human_hand_breadth_m},
        }

    def with_(self, **changes: Any) -> HKVMConfig:
        """A copy with some fields changed (``config.with_(solver="slsqp")``)."""
        return replace(self, **changes)


class VectorMatchingSolvers:
    """The two solvers of a keypoint-vector-matching objective (HKVM, DexPilot) and their dispatch.

    Args:
        hand: the robot hand (joint bounds).
        newton, slsqp: solver options.
        solver: the configured default (``"newton"`` or ``"slsqp"``).
        time_budget_ms: per-frame budget, counted from the frame's start (None: no limit).
        method: the method's name, for error messages.
    """

    def __init__(
        self,
        hand: RobotHand,
        newton: NewtonOptions,
        slsqp: SlsqpOptions,
        solver: str,
        time_budget_ms: float | None,
        method: str,
    ) -> None:
        self.newton = BoxNewton(
            hand.lower_rad,
            hand.upper_rad,
            decrease_tol=newton.decrease_tol,
            gradient_tol=newton.gradient_tol,
            max_evals=newton.max_evals,
        )
        self.slsqp = SlsqpSolver(
            hand.lower_rad, hand.upper_rad, ftol_rel=slsqp.ftol_rel, xtol_rel=slsqp.xtol_rel, max_evals=slsqp.max_evals
        )
        self.solver, self.time_budget_ms, self.method = solver, time_budget_ms, method

    @property
    def other(self) -> str:
        """The solver that is not the default (the second opinion of a cold start)."""
        return "slsqp" if self.solver == "newton" else "newton"

    def solve(
        self,
        objective: Any,
        q_init: NDArray[np.float64],
        *,
        solver: str | None = None,
        start_s: float | None = None,
        slsqp: SlsqpSolver | None = None,
    ) -> SolveReport:
        """Minimise ``objective`` (already set to this frame's human vectors) from ``q_init``."""
        budget = self.time_budget_ms
        deadline = None if budget is None else (start_s if start_s is not None else time.perf_counter()) + budget * 1e-3
        kind = solver or self.solver
        if slsqp is not None or kind == "slsqp":
            return (slsqp or self.slsqp).solve(objective.value_and_gradient, q_init, deadline_s=deadline)
        if kind != "newton":
            raise ConfigError(f"{self.method} solver must be one of {SOLVERS}, got {kind!r}")
        return self.newton.solve(objective.value_gradient_hessian, q_init, deadline_s=deadline)


def better_of(first: SolveReport, second: SolveReport) -> SolveReport:
    """The lower-cost of two solves of one frame (a held one never wins), counting both solves' evaluations."""
    best = second if second.status is not Status.HELD and second.value < first.value else first
    return best._replace(n_evals=first.n_evals + second.n_evals)


class HKVMRetargeter(Retargeter):
    """HKVM with warm start. ``retarget()`` uses the previous output as the initial guess."""

    name = "hkvm"

    def __init__(self, hand: RobotHand, config: HKVMConfig | None = None) -> None:
        super().__init__(hand)
        self.config = config if config is not None else HKVMConfig.from_preset("hkvm")
        self.vectors = KeypointVectors(hand, self.config.vectors)
        self.objective = HKVMObjective(hand, self.vectors, beta=self.config.beta, gamma=self.config.gamma)
        self.human_hand = HumanHand(self.config.human_hand_length_m, self.config.human_hand_breadth_m)
        config = self.config
        self.solvers = VectorMatchingSolvers(hand, config.newton, config.slsqp, config.solver, config.time_budget_ms, "HKVM")
        self._initial_q = hand.clip(np.zeros(hand.n_joints))
        self._q_previous = self._initial_q.copy()
        self._cold = True

    def reset(self) -> None:
        self._q_previous = self._initial_q.copy()
        self._cold = True

    @property
    def previous_q(self) -> NDArray[np.float64]:
        """The warm start of the next frame (the last output)."""
        return self._q_previous.copy()

    def human_keypoints(self, frame: HandFrame) -> NDArray[np.float64]:
        """The frame's canonical keypoints, from the human model when the frame has only angles."""
        if frame.keypoints_palm_m is not None:
            return frame.keypoints_palm_m
        return self.human_hand.keypoints(frame.glove_angles_rad)

    def retarget(self, frame: HandFrame) -> RetargetResult:
        start = time.perf_counter()
        human_vectors = self.vectors.human(self.human_keypoints(frame))
        report = self.solve(human_vectors, self._q_previous, start_s=start)
        if self._cold and self.config.cold_start_both_solvers:
            report = better_of(report, self.solve(human_vectors, self._q_previous, solver=self.solvers.other, start_s=start))
        q = report.x
        status, message = report.status, report.message
        if status is Status.HELD or not np.isfinite(q).all():
            q = self._q_previous
            status = Status.HELD
            message = message or "solver returned a non-finite configuration"
        q = self.hand.clip(q)
        self._q_previous = q
        self._cold = False
        elapsed_ms = (time.perf_counter() - start) * 1e3
        return RetargetResult(q.copy(), status, report.value, report.n_evals, elapsed_ms, message)

    def solve(
        self,
        human_vectors_m: NDArray[np.float64],
        q_init: NDArray[np.float64],
        *,
        solver: str | None = None,
        start_s: float | None = None,
        slsqp: SlsqpSolver | None = None,
    ) -> SolveReport:
        """One stateless solve of eq. 1 for (V, 3) human vectors from ``q_init``.

        Args:
            solver: override the configured solver (``"newton"`` / ``"slsqp"``).
            start_s: ``time.perf_counter()`` instant the time budget counts from (default: now).
            slsqp: an SLSQP solver with other tolerances (the benchmark's tight reference).
        """
        self.objective.set_human_vectors(human_vectors_m)
        return self.solvers.solve(self.objective, q_init, solver=solver, start_s=start_s, slsqp=slsqp)
