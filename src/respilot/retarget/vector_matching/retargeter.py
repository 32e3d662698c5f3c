"""What every keypoint-vector-matching retargeter does each frame: targets, warm start, cold start, safety.

A subclass (HKVM, DexPilot) supplies the objective's targets and weights for a frame and, if it has
any, the state its heuristics keep between frames; this class solves from the previous output, solves a
cold start from several seeds with several solvers, holds the previous output when a solve fails, and
offers the stateless :meth:`solve_from` / :meth:`restart_at` of the warm-started contract. Opt-in
(settings ``continuity`` and ``recovery``, both off by default): a temporal term on the warm-started
solves and the periodic fresh solve with a smooth move to a better basin
(:mod:`~respilot.retarget.vector_matching.continuity`).
"""

from __future__ import annotations

import time
from abc import abstractmethod

import numpy as np
from numpy.typing import NDArray

from respilot.config.load import validated
from respilot.config.vector_matching import VectorMatchingConfig
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.optim import SlsqpSolver, SolveReport
from respilot.retarget.base import RetargetResult, Status, WarmStartedRetargeter
from respilot.retarget.vector_matching.continuity import BasinRecovery, usable
from respilot.retarget.vector_matching.objective import WeightedVectorObjective
from respilot.retarget.vector_matching.solvers import VectorMatchingSolvers, better_of, cold_start_seeds
from respilot.retarget.vector_matching.vectors import KeypointVectors

__all__ = ["VectorMatchingRetargeter"]


class VectorMatchingRetargeter(WarmStartedRetargeter):
    """Base of HKVM and DexPilot.

    Attributes:
        config: the method's settings.
        vectors: the matched keypoint vectors.
        objective: the weighted vector objective (targets set per frame by the subclass).
        human_hand: the human model for frames without keypoints.
        solvers: the two solvers.
    """

    config: VectorMatchingConfig

    def __init__(self, hand: RobotHand, config: VectorMatchingConfig) -> None:
        super().__init__(hand, validated(config))
        self.vectors = KeypointVectors(hand, config.vectors)
        self.objective = WeightedVectorObjective(hand, self.vectors, gamma=config.gamma)
        self.human_hand = HumanHand(config.human_hand.length_m, config.human_hand.breadth_m)
        self.solvers = VectorMatchingSolvers(hand, config)
        self._seeds = cold_start_seeds(hand, config.cold_start.seeds)
        self._initial_q = hand.clip(np.zeros(hand.n_joints))
        self._q_previous = self._initial_q.copy()
        self._last_output = self._initial_q.copy()
        self._cold = True
        self.recovery = BasinRecovery(config.recovery) if config.recovery is not None else None
        """The tracking-loss recovery's state (None when off)."""

    # ----------------------------------------------------------------------------- subclass hooks
    def _advance(self, human_vectors_m: NDArray[np.float64]) -> None:
        """Update the state the method keeps between frames (DexPilot's pinch hysteresis); none here."""

    @abstractmethod
    def _set_targets(self, human_vectors_m: NDArray[np.float64], q_init: NDArray[np.float64]) -> None:
        """Set the objective's targets and weights for these (V, 3) operator vectors."""

    def _output(self, solution: NDArray[np.float64], first: bool) -> NDArray[np.float64]:
        """The output for a new (clipped) solution, inside the limits (DexPilot's optional low-pass filter
        of the outputs, which starts at the first output after a reset); the solution itself here."""
        return solution

    # ---------------------------------------------------------------------------------- contract
    def reset(self) -> None:
        self._q_previous = self._initial_q.copy()
        self._last_output = self._initial_q.copy()
        self._cold = True
        if self.recovery is not None:
            self.recovery.reset()

    @property
    def previous_q(self) -> NDArray[np.float64]:
        return self._q_previous.copy()

    def restart_at(self, q: NDArray[np.float64]) -> None:
        restart = self.hand.clip(np.asarray(q, dtype=np.float64))
        if self.recovery is not None and self.recovery.blending and np.abs(restart - self._q_previous).max() > 0.05:
            self.recovery.abort()  # restarted in another basin: that replaces the blend
        self._q_previous = restart
        self._cold = False

    def blend_to(self, q: NDArray[np.float64], t_s: float) -> bool:
        """Move the output smoothly to the basin of ``q`` (the recovery's blend, from the frame at ``t_s``)
        instead of restarting there; False (nothing done) when recovery is off. While a blend is under way
        a new one is not started (True: the output is already moving)."""
        if self.recovery is None or self._cold:
            return False
        if not self.recovery.blending:
            self.recovery.start(self.hand.clip(np.asarray(q, dtype=np.float64)), t_s)
        return True

    def human_keypoints(self, frame: HandFrame) -> NDArray[np.float64]:
        """The frame's canonical keypoints, from the human model when the frame has only angles."""
        if frame.keypoints_palm_m is not None:
            return frame.keypoints_palm_m
        return self.human_hand.keypoints(frame.glove_angles_rad)

    def retarget(self, frame: HandFrame) -> RetargetResult:
        start = time.perf_counter()
        human_vectors = self.vectors.human(self.human_keypoints(frame))
        self._advance(human_vectors)
        deadline = self.solvers.deadline(start)
        report = (
            self._cold_solve(human_vectors, deadline) if self._cold else self._solve(human_vectors, self._q_previous, deadline)
        )
        blended = None
        if self.recovery is not None and not self._cold and usable(report):
            report, blended = self._recover(frame.timestamp_s, human_vectors, report, deadline)
        if report.status is Status.HELD or not (np.isfinite(report.x).all() and np.isfinite(report.value)):
            q = self._last_output  # the previous output stays the command; the warm start stays too
            status, message = Status.HELD, report.message or "solver returned a non-finite configuration"
        else:
            solution = self.hand.clip(report.x)
            q = self._output(solution if blended is None else blended, first=self._cold)
            self._q_previous, self._last_output, self._cold = solution, q, False
            status, message = report.status, report.message
        # the cost is the objective at the output (a filtered or blended output is not the solution)
        cost = float(report.value) if q is self._q_previous else self.objective.vector_value(q)
        elapsed_ms = (time.perf_counter() - start) * 1e3
        return RetargetResult(q.copy(), status, cost, report.n_evals, elapsed_ms, message)

    def solve_from(self, frame: HandFrame, q_init: NDArray[np.float64]) -> RetargetResult:
        start = time.perf_counter()
        human_vectors = self.vectors.human(self.human_keypoints(frame))
        report = self._solve(human_vectors, self.hand.clip(q_init), self.solvers.deadline(start))
        q, status, message = self.hand.clip(report.x), report.status, report.message
        if status is Status.HELD or not (np.isfinite(report.x).all() and np.isfinite(report.value)):
            q, status, message = (
                self.hand.clip(q_init),
                Status.HELD,
                report.message or "solver returned a non-finite configuration",
            )
        return RetargetResult(q, status, float(report.value), report.n_evals, (time.perf_counter() - start) * 1e3, message)

    def solve(
        self,
        human_vectors_m: NDArray[np.float64],
        q_init: NDArray[np.float64],
        *,
        solver: str | None = None,
        start_s: float | None = None,
        slsqp: SlsqpSolver | None = None,
    ) -> SolveReport:
        """One stateless solve for (V, 3) operator vectors from ``q_init`` (the method's current heuristic state).

        Args:
            solver: override the configured solver (``newton`` / ``slsqp``).
            start_s: ``time.perf_counter()`` instant the time budget counts from (default: now).
            slsqp: an SLSQP solver with other tolerances (the benchmark's tight reference).
        """
        return self._solve(human_vectors_m, q_init, self.solvers.deadline(start_s), solver=solver, slsqp=slsqp)

    # ----------------------------------------------------------------------------------- solving
    def _solve(
        self,
        human_vectors_m: NDArray[np.float64],
        q_init: NDArray[np.float64],
        deadline_s: float | None,
        *,
        solver: str | None = None,
        slsqp: SlsqpSolver | None = None,
        temporal: bool = True,
    ) -> SolveReport:
        self._set_targets(human_vectors_m, q_init)
        continuity = self.config.continuity
        if continuity is None or not temporal:
            self.objective.set_temporal(0.0)
            return self.solvers.solve(self.objective, q_init, solver=solver, deadline_s=deadline_s, slsqp=slsqp)
        self.objective.set_temporal(continuity.weight, q_init)
        report = self.solvers.solve(self.objective, q_init, solver=solver, deadline_s=deadline_s, slsqp=slsqp)
        return report._replace(value=self.objective.vector_value(report.x))  # report eq. 1's cost, not the term's

    def _cold_solve(
        self, human_vectors_m: NDArray[np.float64], deadline_s: float | None, solvers: tuple[str, ...] | None = None
    ) -> SolveReport:
        """The lowest-cost solve over the cold-start seeds and solvers (the first frame picks the basin)."""
        best: SolveReport | None = None
        for seed in self._seeds:
            for solver in solvers or self.config.cold_start.solvers:
                report = self._solve(human_vectors_m, seed, deadline_s, solver=solver, temporal=False)
                best = report if best is None else better_of(best, report)
        assert best is not None  # the schema requires a seed and a solver
        return best

    def _recover(
        self, t_s: float, human_vectors_m: NDArray[np.float64], tracked: SolveReport, deadline_s: float | None
    ) -> tuple[SolveReport, NDArray[np.float64] | None]:
        """Tracking-loss recovery after this frame's warm-started solve: the report to continue from and,
        while a blend is under way, the blended output."""
        recovery = self.recovery
        assert recovery is not None
        if recovery.blending:
            target = self._solve(human_vectors_m, recovery.target_q, deadline_s)
            n_evals = tracked.n_evals + target.n_evals
            if not usable(target):
                recovery.abort()
                return tracked._replace(n_evals=n_evals), None
            blended, done = recovery.blend(self.hand.clip(tracked.x), self.hand.clip(target.x), t_s)
            return (target._replace(n_evals=n_evals), None) if done else (tracked._replace(n_evals=n_evals), blended)
        if not recovery.due(float(tracked.value)):
            return tracked, None
        fresh = self._cold_solve(human_vectors_m, deadline_s, solvers=("newton",))
        recovery.consider(tracked, fresh, self.hand.clip(tracked.x), t_s)
        return tracked._replace(n_evals=tracked.n_evals + fresh.n_evals), None
