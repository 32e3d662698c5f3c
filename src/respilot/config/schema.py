"""The building blocks of every configuration: a strict frozen struct and the shared option groups.

Every setting of respilot (a method's preset, the settings embedded in a calibration file, what the
command line builds) is one of these declarative structs. They are decoded from YAML/JSON by
:func:`respilot.config.load.convert_config`, which rejects wrong types and unknown keys and names the
key path; constraints on values are declared next to the field (``Meta(gt=0)``) and checked by the
same decoder, so a preset, a calibration file and a struct made in Python are validated by one set of
rules (:func:`respilot.config.load.validated` checks a struct built in code).

Why msgspec and not pydantic: the core stays light (msgspec is one small compiled package with no
dependencies, pydantic brings pydantic-core, annotated-types and typing-extensions), decoding is strict
by default (``"false"`` is not a bool, ``1.5`` is not an int), tagged unions on a ``method`` field are
built in, and errors carry the key path (``$.newton.max_evals``).
"""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec

__all__ = [
    "ColdStart",
    "Config",
    "HumanHandSize",
    "MethodConfig",
    "NewtonOptions",
    "NonNegativeFloat",
    "NonNegativeInt",
    "PositiveFloat",
    "PositiveInt",
    "SlsqpOptions",
]

PositiveFloat = Annotated[float, msgspec.Meta(gt=0)]
NonNegativeFloat = Annotated[float, msgspec.Meta(ge=0)]
PositiveInt = Annotated[int, msgspec.Meta(ge=1)]
NonNegativeInt = Annotated[int, msgspec.Meta(ge=0)]
Solver = Literal["newton", "slsqp"]


class Config(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Base of every settings struct: immutable, keyword-only, unknown keys rejected."""


class MethodConfig(Config, tag_field="method", frozen=True, kw_only=True):
    """Base of a retargeting method's settings; the ``method`` key names the method.

    Attributes:
        hand: the robot hand the preset was written for (None: any). The factory refuses a preset for
            another hand instead of dropping the key.
    """

    hand: str | None = None


class NewtonOptions(Config, frozen=True, kw_only=True):
    """Stopping rules of the projected Newton solver (:class:`respilot.optim.BoxNewton`).

    Attributes:
        decrease_tol: stop when the predicted decrease of the next step is below this (cost units).
        gradient_tol: stop when the largest projected gradient entry is below this.
        max_evals: (f, g, H) evaluations per solve.
    """

    decrease_tol: NonNegativeFloat = 1e-10
    gradient_tol: NonNegativeFloat = 1e-9
    max_evals: PositiveInt = 30


class SlsqpOptions(Config, frozen=True, kw_only=True):
    """Stopping rules of NLopt SLSQP (0 disables a rule; with all of them 0 only the time budget stops it).

    Attributes:
        ftol_rel, xtol_rel: relative tolerances on the cost and on q.
        max_evals: evaluations per solve (0: unlimited).
    """

    ftol_rel: NonNegativeFloat = 1e-6
    xtol_rel: NonNegativeFloat = 0.0
    max_evals: NonNegativeInt = 200


class HumanHandSize(Config, frozen=True, kw_only=True):
    """The parametric human hand used where a frame carries glove angles but no keypoints [m]."""

    length_m: PositiveFloat = 0.19
    breadth_m: PositiveFloat = 0.085


class ColdStart(Config, frozen=True, kw_only=True):
    """How an optimisation-based retargeter solves its first frame, when there is no warm start yet.

    The vector-matching objective has several local minima (a finger's twist at either limit with a
    small flexion of either sign, a thumb tucked in or held out); the first frame picks the basin the
    following frames track. Each seed is solved with each solver and the lowest cost wins.

    Attributes:
        seeds: initial configurations: ``rest`` (zero, clipped into the limits) and ``mid`` (the middle
            of every joint range).
        solvers: the solvers run from each seed.
    """

    seeds: tuple[Literal["rest", "mid"], ...] = ("rest", "mid")
    solvers: tuple[Solver, ...] = ("newton", "slsqp")

    def __post_init__(self) -> None:
        if not self.seeds or not self.solvers:
            raise ValueError("a cold start needs at least one seed and one solver")
