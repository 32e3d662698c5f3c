"""The outcome of one bound-constrained solve, and the status vocabulary every result uses."""

from __future__ import annotations

import enum
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray


class Status(str, enum.Enum):
    """How a per-frame solve ended."""

    CONVERGED = "converged"
    """Stopping tolerances met."""
    MAX_EVALS = "max_evals"
    """The evaluation limit stopped the solver; the best point so far is returned."""
    TIMEOUT = "timeout"
    """The time budget stopped the solver; the best point so far is returned."""
    ROUNDOFF = "roundoff_limited"
    """The solver could not make progress at machine precision (as good as converged)."""
    INFEASIBLE = "infeasible"
    """The requested constraint cannot be met; the closest feasible configuration is returned."""
    STALE = "stale"
    """The input went stale; the last safe command is held."""
    HELD = "held"
    """The solve failed (non-finite values, solver error); the previous safe output is returned."""

    def __str__(self) -> str:
        return self.value


class SolveReport(NamedTuple):
    """Attributes: the best point ``x`` found, its ``value``, how the solve ended, evaluations used."""

    x: NDArray[np.float64]
    value: float
    status: Status
    n_evals: int
    message: str = ""
