"""Settings and results of the fingertip constraint projection (paper eq. 5)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import nlopt
import numpy as np
from numpy.typing import NDArray

from respilot.errors import ConfigError
from respilot.optim.report import Status

__all__ = ["CLOSEST_WEIGHT", "NLOPT_STATUS", "THUMB", "ConstraintConfig", "ConstraintResult"]

THUMB = "thumb"
"""The finger the others are constrained to (the finger of that name in the hand description)."""

CLOSEST_WEIGHT = 1e-8
"""Weight [m^2/rad^2] of ||q - q_d||^2 in the closest-feasible objective: picks one configuration among
the equally close ones and moves the distance by about 1e-8 m/rad of joint travel, nothing measurable."""

NLOPT_STATUS = {
    nlopt.SUCCESS: Status.CONVERGED,
    nlopt.STOPVAL_REACHED: Status.CONVERGED,
    nlopt.FTOL_REACHED: Status.CONVERGED,
    nlopt.XTOL_REACHED: Status.CONVERGED,
    nlopt.ROUNDOFF_LIMITED: Status.CONVERGED,  # as good as converged; feasibility is checked separately
    nlopt.MAXEVAL_REACHED: Status.MAX_EVALS,
    nlopt.MAXTIME_REACHED: Status.TIMEOUT,
}


@dataclass(frozen=True)
class ConstraintConfig:
    """Settings of the constraint projection.

    Attributes:
        distance_m: d, the fingertip-to-thumb-tip keypoint distance to hold [m] (the paper: 0.01).
        ftol_rel, xtol_rel: NLopt's relative stopping tolerances on the cost and on q.
        max_evals: SLSQP evaluations per solve (the closest-feasible solve, run when SLSQP ends off
            the constraints, gets max(max_evals, 200) more).
        tolerance_m: a constraint counts as satisfied when the distance is within this of d [m].
        time_budget_ms: per-projection time cap [ms] or None.
        self_collision_margin_m: None (the default: the paper's projection), or the clearance [m] the
            hand's collision proxies of different fingers, or of a finger and the palm, keep in q_c (see
            :mod:`respilot.constraints.separation`; the fingertips of an active constraint are exempt, the
            thumb's and an unconstrained finger's fingertips may touch).
            The stage solves only in frames where a pair is closer than this. 0.001 is the suggested
            value: the proxies (the URDF's link boxes and tip spheres) already enclose the links, so 1 mm
            only keeps solver tolerances and the 1 mm penetration that counts as a collision away.
    """

    distance_m: float = 0.01
    ftol_rel: float = 1e-8
    xtol_rel: float = 1e-8
    max_evals: int = 100
    tolerance_m: float = 1e-5
    time_budget_ms: float | None = None
    self_collision_margin_m: float | None = None

    @property
    def feasible_m(self) -> float:
        """The band within which the solvers hold an equality constraint [m] (1e-3 of ``tolerance_m``)."""
        return 1e-3 * self.tolerance_m

    @property
    def held_distance_m(self) -> float:
        """The distance the projection aims at: d plus the solvers' feasibility band, so a solved fingertip
        distance lies in [d, d + 2 x band] and never below d (the tips are not pressed closer than asked)."""
        return self.distance_m + self.feasible_m

    def __post_init__(self) -> None:
        if not (np.isfinite(self.distance_m) and self.distance_m > 0):
            raise ConfigError(f"constraint distance_m must be positive, got {self.distance_m}")
        for name in ("ftol_rel", "xtol_rel"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"constraint {name} must be >= 0, got {value}")
        if self.max_evals < 1:
            raise ConfigError(f"constraint max_evals must be >= 1, got {self.max_evals}")
        if not (np.isfinite(self.tolerance_m) and self.tolerance_m > 0):
            raise ConfigError(f"constraint tolerance_m must be positive, got {self.tolerance_m}")
        if self.time_budget_ms is not None and not self.time_budget_ms > 0:
            raise ConfigError(f"constraint time_budget_ms must be positive or None, got {self.time_budget_ms}")
        margin = self.self_collision_margin_m
        if margin is not None and not (np.isfinite(margin) and 0.0 <= margin <= 0.02):
            raise ConfigError(f"constraint self_collision_margin_m must be in [0, 0.02] m or None, got {margin}")


class ConstraintResult(NamedTuple):
    """One projection.

    Attributes:
        q: (n,) constrained configuration q_c [rad], declared joint order; finite, within limits.
        status: CONVERGED, INFEASIBLE (closest feasible returned), TIMEOUT, MAX_EVALS or HELD.
        cost: ||q - q_d||^2 [rad^2].
        residual_m: max over R_c of | ||tip_i - tip_thumb|| - d | at ``q`` [m] (0.0 for an empty R_c).
        n_evals: constraint (kinematics) evaluations used.
        time_ms: wall time of the call [ms].
        message: detail for a status other than CONVERGED ("" otherwise).
        separated_pairs: proxy pairs the self-collision stage constrained (0: it did not solve, or is off).
    """

    q: NDArray[np.float64]
    status: Status
    cost: float
    residual_m: float
    n_evals: int
    time_ms: float
    message: str = ""
    separated_pairs: int = 0
