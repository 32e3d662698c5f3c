"""Bound-constrained solvers shared by the optimisation-based retargeters."""

from respilot.optim.box_newton import BoxNewton
from respilot.optim.report import SolveReport
from respilot.optim.slsqp import SlsqpSolver

__all__ = ["BoxNewton", "SlsqpSolver", "SolveReport"]
