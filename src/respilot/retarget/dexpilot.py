"""DexPilot: keypoint vector matching with pinch projection and collision avoidance (Handa et al. 2019).

    C(q) = 1/2 sum_i s_i ||r_i(q) - f_i rhat_i||^2 + gamma ||q||^2,   lower <= q <= upper

with the 10 HKVM / DexPilot vectors, ``rhat_i = h_i / ||h_i||`` the direction of the operator's vector and
``d_i = ||h_i||`` its length. The heuristics (FACTS.md section 2):

- finger->thumb vectors (set S1): while *projected* (the operator pinches that finger with the thumb),
  ``s = 200`` and ``f = eta1 = 1e-4 m``: the robot fingertips are snapped together. Otherwise ``s = 1``,
  ``f = beta d``.
- finger->finger vectors (set S2) whose two fingers are both projected (both pinching the thumb):
  ``s = 400``, ``f = eta2 = 0.03 m``, which keeps the two pinching fingers apart. Otherwise ``s = 1``,
  ``f = beta d``.
- the other vectors (wrist->tip): ``s = 10`` (as a widely used implementation weights them), ``f = beta d``.

The paper gives no projection threshold; as in that implementation each finger->thumb vector latches
on when the operator's distance drops below 0.03 m and off when it rises above 0.05 m (hysteresis,
state kept per vector by :class:`DexPilotRetargeter`). ``beta = 1.6`` and ``gamma = 0.0025`` are HKVM's.

Note the regulariser: DexPilot's vector term carries a factor 1/2 that HKVM's (paper eq. 1) does not, so
with the same gamma the ``||q||^2`` pull is twice as strong relative to unit-weight vectors as in HKVM
(the wrist weight of 10 more than compensates for those vectors). With all weights 1, no projection and
``gamma_dexpilot = gamma_hkvm / 2`` the cost is exactly half of HKVM's.

The optional first-order low-pass filter on the output (``filter_alpha``) is off in the ``dexpilot``
preset: respilot's pipeline filters downstream, and filtering twice would add lag. The warm start is
the previous *solution*, not the filtered output (as in that implementation).

:class:`WeightedVectorObjective` is the general per-vector weighted form with exact gradient and Hessian;
HKVM's objective is its special case ``weights = 2``, ``targets = beta h``.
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
from respilot.optim import SlsqpSolver, SolveReport
from respilot.retarget.base import Retargeter, RetargetResult, Status
from respilot.retarget.hkvm import SOLVERS, NewtonOptions, SlsqpOptions, VectorMatchingSolvers, better_of, vector_matching_kwargs
from respilot.retarget.presets import PresetConfig, check_keys, preset_body
from respilot.retarget.vectors import DEXPILOT_VECTORS, KeypointVectors

__all__ = [
    "DexPilotConfig",
    "DexPilotObjective",
    "DexPilotRetargeter",
    "VectorRoles",
    "WeightedVectorObjective",
]

_DEGENERATE_M = 1e-9  # an operator vector shorter than this has no usable direction


# --------------------------------------------------------------------------------------------- config
@dataclass(frozen=True)
class DexPilotConfig(PresetConfig):
    """DexPilot settings; :meth:`from_preset` / :meth:`from_yaml` read them from a YAML preset.

    Attributes:
        beta: scale from human to robot vectors (unprojected targets are ``beta h``).
        gamma: weight of ``||q||^2`` (the cost's vector term carries 1/2; see the module docstring).
        vectors: (origin, target) robot keypoint names. Roles follow from the names: both endpoints
            fingertips with one the thumb's -> S1; both fingertips, neither the thumb -> S2; else "wrist".
        wrist_weight: s of the vectors that are neither S1 nor S2.
        projection: enable the pinch projection (S1) and the collision term (S2).
        project_on_m, project_off_m: hysteresis of each finger->thumb vector on the operator's distance:
            projected once it is below ``project_on_m``, released once it is above ``project_off_m``.
        eta1_m: robot target length of a projected finger->thumb vector.
        eta2_m: robot target length of a finger->finger vector whose fingers both pinch the thumb.
        s1_weight, s2_weight: s of projected S1 / S2 vectors.
        collision_avoidance: enable the S2 term (off: S2 vectors always have s = 1, f = beta d; the
            finger->thumb projection still works).
        s2_max_human_m: if set, an S2 vector is projected only when, in addition, the operator's two
            fingertips are closer than this (dex-retargeting uses 0.03 m); None (the paper) = no extra
            condition.
        filter_alpha: first-order low-pass filter on the output, ``y += alpha (q - y)``; None = off.
        solver, time_budget_ms, newton, slsqp, cold_start_both_solvers: as in HKVM.
        human_hand_length_m, human_hand_breadth_m: the human model for frames with only glove angles.
    """

    PRESET: ClassVar[str] = "dexpilot"

    beta: float = 1.6
    gamma: float = 0.0025
    vectors: tuple[tuple[str, str], ...] = DEXPILOT_VECTORS
    wrist_weight: float = 10.0
    projection: bool = True
    project_on_m: float = 0.03
    project_off_m: float = 0.05
    eta1_m: float = 1e-4
    eta2_m: float = 0.03
    s1_weight: float = 200.0
    s2_weight: float = 400.0
    collision_avoidance: bool = True
    s2_max_human_m: float | None = None
    filter_alpha: float | None = None
    solver: str = "newton"
    time_budget_ms: float | None = 100.0
    newton: NewtonOptions = field(default_factory=NewtonOptions)
    slsqp: SlsqpOptions = field(default_factory=SlsqpOptions)
    human_hand_length_m: float = 0.19
    human_hand_breadth_m: float = 0.085
    cold_start_both_solvers: bool = True

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ConfigError(f"DexPilot solver must be one of {SOLVERS}, got {self.solver!r}")
        positive = {
            "beta": self.beta,
            "wrist_weight": self.wrist_weight,
            "project_on_m": self.project_on_m,
            "project_off_m": self.project_off_m,
            "eta1_m": self.eta1_m,
            "eta2_m": self.eta2_m,
            "s1_weight": self.s1_weight,
            "s2_weight": self.s2_weight,
        }
        for name, value in positive.items():
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"DexPilot {name} must be positive, got {value}")
        if not (np.isfinite(self.gamma) and self.gamma >= 0):
            raise ConfigError(f"DexPilot gamma must be >= 0, got {self.gamma}")
        if self.project_off_m < self.project_on_m:
            raise ConfigError(f"DexPilot project_off_m ({self.project_off_m}) must be >= project_on_m ({self.project_on_m})")
        if self.s2_max_human_m is not None and not self.s2_max_human_m > 0:
            raise ConfigError(f"DexPilot s2_max_human_m must be positive or null, got {self.s2_max_human_m}")
        if self.filter_alpha is not None and not 0.0 < self.filter_alpha <= 1.0:
            raise ConfigError(f"DexPilot filter_alpha must be in (0, 1] or null, got {self.filter_alpha}")
        if self.time_budget_ms is not None and not self.time_budget_ms > 0:
            raise ConfigError(f"DexPilot time_budget_ms must be positive or null, got {self.time_budget_ms}")

    @classmethod
    def from_dict(cls, raw: dict[str, Any], *, source: str = "<dict>") -> DexPilotConfig:
        raw = preset_body(raw, ("dexpilot",), source)
        floats = ("beta", "gamma", "wrist_weight", "project_on_m", "project_off_m", "eta1_m", "eta2_m", "s1_weight", "s2_weight")
        optional_floats = ("s2_max_human_m", "filter_alpha", "time_budget_ms")
        allowed = {f.name for f in fields(cls)} - {"human_hand_length_m", "human_hand_breadth_m"} | {"human_hand"}
        check_keys(raw, allowed, source)
        kwargs: dict[str, Any] = {}
        try:
            for key in floats:
                if key in raw:
                    kwargs[key] = float(raw[key])
            for key in optional_floats:
                if key in raw:
                    kwargs[key] = None if raw[key] is None else float(raw[key])
            for key in ("projection", "collision_avoidance", "cold_start_both_solvers"):
                if key in raw:
                    if not isinstance(raw[key], bool):
                        raise ConfigError(f"{source}: {key} must be true or false, got {raw[key]!r}")
                    kwargs[key] = raw[key]
            kwargs.update(vector_matching_kwargs(raw, source))
        except (TypeError, ValueError) as error:
            raise ConfigError(f"{source}: malformed DexPilot preset: {error}") from None
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """The preset form of this config (``from_dict(to_dict())`` gives it back)."""
        out: dict[str, Any] = {"method": "dexpilot"}
        for f in fields(self):
            if f.name in ("newton", "slsqp", "human_hand_length_m", "human_hand_breadth_m"):
                continue
            value = getattr(self, f.name)
            out[f.name] = [list(pair) for pair in value] if f.name == "vectors" else value
        out["newton"] = {f.name: getattr(self.newton, f.name) for f in fields(NewtonOptions)}
        out["slsqp"] = {f.name: getattr(self.slsqp, f.name) for f in fields(SlsqpOptions)}
        out["human_hand"] = {"length_m": self.human_hand_length_m, "breadth_m": self.human_hand_breadth_m}
        return out

    def with_(self, **changes: Any) -> DexPilotConfig:
        """A copy with some fields changed (``config.with_(projection=False)``)."""
        return replace(self, **changes)


# ------------------------------------------------------------------------------------------ objective
class WeightedVectorObjective:
    """``C(q) = 1/2 sum_i w_i ||r_i(q) - t_i||^2 + gamma ||q||^2`` with exact gradient and Hessian.

    ``r_i`` are the robot keypoint vectors of ``vectors``; the per-vector weights ``w`` (V,) and targets
    ``t`` (V, 3) are set per frame with :meth:`set_targets`. HKVM (paper eq. 1) is ``w = 2``,
    ``t = beta h``. Second derivatives of the keypoints come from the joint axes: for revolute chains
    ``d2p/dq_j dq_l = a_j x dp/dq_l`` when joint j is joint l or one of its ancestors.
    """

    def __init__(self, hand: RobotHand, vectors: KeypointVectors, *, gamma: float) -> None:
        self.hand = hand
        self.vectors = vectors
        self.gamma = float(gamma)
        n, k, v = hand.n_joints, len(hand.keypoint_names), len(vectors)
        self._incidence = vectors.incidence  # (V, K)
        self._weights = np.ones(v)
        self._targets = np.zeros((v, 3))
        self._gram = self._incidence.T @ self._incidence  # (K, K): A^T diag(w) A
        self._positions = np.zeros((k, 3))
        self._jacobians = np.zeros((k, 3, n))
        self._axes = np.zeros((k, 3, n))
        # _chain[j, l] = 1 when joint j is joint l or an ancestor of it: where a_j x J_l is d2p/dq_j dq_l.
        self._chain = hand.ancestor_mask.astype(np.float64)
        self._strict_chain = self._chain * (1.0 - np.eye(n))
        # (w @ _cross_map).reshape(3, 3) is the matrix M with M @ x = x x w (row r of M_i is e_i x e_r).
        self._cross_map = np.stack([np.cross(unit, np.eye(3)).reshape(-1) for unit in np.eye(3)])

    def set_targets(self, targets_m: NDArray[np.float64], weights: NDArray[np.float64]) -> None:
        """Set the (V, 3) robot target vectors [m] and the (V,) non-negative weights."""
        targets = np.asarray(targets_m, dtype=np.float64)
        weights = np.asarray(weights, dtype=np.float64)
        if targets.shape != self._targets.shape or weights.shape != self._weights.shape:
            raise ValueError(f"expected targets {self._targets.shape} and weights {self._weights.shape}")
        self._targets[:] = targets
        if not np.array_equal(weights, self._weights):
            self._weights[:] = weights
            self._gram = self._incidence.T @ (weights[:, None] * self._incidence)

    @property
    def targets_m(self) -> NDArray[np.float64]:
        """(V, 3) current target vectors [m] (read-only view)."""
        view = self._targets.view()
        view.flags.writeable = False
        return view

    @property
    def weights(self) -> NDArray[np.float64]:
        """(V,) current weights (read-only view)."""
        view = self._weights.view()
        view.flags.writeable = False
        return view

    def _residual(self) -> NDArray[np.float64]:
        return self._incidence @ self._positions - self._targets

    def _value(self, residual: NDArray[np.float64], q: NDArray[np.float64]) -> float:
        return float(0.5 * (self._weights @ np.einsum("vc,vc->v", residual, residual)) + self.gamma * np.dot(q, q))

    def value(self, q: NDArray[np.float64]) -> float:
        """C(q)."""
        self.hand.keypoint_positions_into(q, self._positions)
        return self._value(self._residual(), q)

    def value_and_gradient(self, q: NDArray[np.float64], gradient_out: NDArray[np.float64]) -> float:
        """C(q), writing dC/dq into ``gradient_out`` (n,) (the SLSQP callback form)."""
        self.hand.keypoint_kinematics_into(q, self._positions, self._jacobians)
        residual = self._residual()
        pull = self._incidence.T @ (self._weights[:, None] * residual)  # (K, 3) dC/dp_k
        n = q.shape[0]
        np.matmul(pull.reshape(1, -1), self._jacobians.reshape(-1, n), out=gradient_out.reshape(1, n))
        gradient_out += (2.0 * self.gamma) * q
        return self._value(residual, q)

    def value_gradient_hessian(self, q: NDArray[np.float64]) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
        """C(q), its (n,) gradient and exact (n, n) Hessian (the BoxNewton callback form)."""
        positions, jacobians, axes = self._positions, self._jacobians, self._axes
        self.hand.keypoint_kinematics_into(q, positions, jacobians, axes)
        n, k = q.shape[0], positions.shape[0]
        residual = self._residual()
        pull = self._incidence.T @ (self._weights[:, None] * residual)  # (K, 3) dC/dp_k
        stacked = jacobians.reshape(-1, n)  # (3K, n)
        gradient = pull.reshape(-1) @ stacked + (2.0 * self.gamma) * q
        # Gauss-Newton term: sum_kl G_kl J_k^T J_l.
        hessian = stacked.T @ (self._gram @ jacobians.reshape(k, -1)).reshape(-1, n)
        # Curvature term: sum_k pull_k . d2p_k/dq_j dq_l, with d2p/dq_j dq_l = a_j x J_l for j in chain(l)
        # (the matrix is symmetric; the entries with l an ancestor of j follow by symmetry).
        # pull . (a_j x J_l) = a_j . (J_l x pull): M_k = J_l x pull_k for all l at once, then contract a_j.
        crossed = np.matmul((pull @ self._cross_map).reshape(k, 3, 3), jacobians)  # (K, 3, n)
        curvature = axes.reshape(-1, n).T @ crossed.reshape(-1, n)  # [j, l] = sum_k a_j . (J_l x pull_k)
        hessian += curvature * self._chain + (curvature * self._strict_chain).T
        hessian.reshape(-1)[:: n + 1] += 2.0 * self.gamma
        return self._value(residual, q), gradient, hessian


class VectorRoles:
    """Which vectors are finger->thumb (S1), finger->finger (S2) and the rest, from keypoint names.

    Attributes:
        s1: indices of the finger->thumb vectors (one endpoint the thumb's tip, the other a fingertip).
        s2: indices of the finger->finger vectors (both endpoints fingertips, neither the thumb's).
        s2_pairs: for each S2 vector, the positions in ``s1`` of its two fingers' finger->thumb vectors
            (-1 where a finger has none; such an S2 vector is never projected).
        other: indices of the remaining vectors (wrist->tip).
    """

    def __init__(self, hand: RobotHand, pairs: tuple[tuple[str, str], ...], thumb: str = "thumb") -> None:
        finger_of = {hand.keypoint_names[k]: finger for finger, k in hand.fingertips.items()}
        s1: list[int] = []
        s1_finger: dict[str, int] = {}
        s2: list[int] = []
        s2_fingers: list[tuple[str, str]] = []
        other: list[int] = []
        for i, (origin, target) in enumerate(pairs):
            a, b = finger_of.get(origin), finger_of.get(target)
            if a is None or b is None:
                other.append(i)
            elif thumb in (a, b):
                finger = b if a == thumb else a
                if finger not in s1_finger:  # the first vector of a finger drives its pinch state
                    s1_finger[finger] = len(s1)
                s1.append(i)
            else:
                s2.append(i)
                s2_fingers.append((a, b))
        self.s1 = np.array(s1, dtype=np.intp)
        self.s2 = np.array(s2, dtype=np.intp)
        self.s2_pairs = np.array([[s1_finger.get(a, -1), s1_finger.get(b, -1)] for a, b in s2_fingers], dtype=np.intp)
        self.s2_pairs = self.s2_pairs.reshape(-1, 2)
        self.other = np.array(other, dtype=np.intp)


class DexPilotObjective(WeightedVectorObjective):
    """The DexPilot cost: :class:`WeightedVectorObjective` with targets and weights from the heuristics."""

    def __init__(self, hand: RobotHand, vectors: KeypointVectors, config: DexPilotConfig) -> None:
        super().__init__(hand, vectors, gamma=config.gamma)
        self.config = config
        self.roles = roles = VectorRoles(hand, vectors.pairs)
        v = len(vectors)
        self._base_weights = np.ones(v)
        self._base_weights[roles.other] = config.wrist_weight
        self._projected_weights = self._base_weights.copy()
        self._projected_weights[roles.s1] = config.s1_weight
        self._projected_weights[roles.s2] = config.s2_weight
        self._projected_lengths = np.zeros(v)
        self._projected_lengths[roles.s1] = config.eta1_m
        self._projected_lengths[roles.s2] = config.eta2_m
        self._s2_enabled = config.projection and config.collision_avoidance and roles.s2.size > 0
        self._mask = np.zeros(v, dtype=bool)
        self._padded = np.zeros(roles.s1.size + 1, dtype=bool)  # last entry stays False (index -1)

    def s2_projected(self, s1_projected: NDArray[np.bool_], human_vectors_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(len(S2),) which finger->finger vectors are projected, given the finger->thumb state."""
        roles = self.roles
        if not self._s2_enabled:
            return np.zeros(roles.s2.size, dtype=bool)
        padded = self._padded
        padded[:-1] = s1_projected
        both = padded[roles.s2_pairs[:, 0]] & padded[roles.s2_pairs[:, 1]]
        if self.config.s2_max_human_m is not None and both.any():
            both &= np.linalg.norm(human_vectors_m[roles.s2], axis=1) < self.config.s2_max_human_m
        return both

    def projection_mask(self, s1_projected: NDArray[np.bool_] | None, human_vectors_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(V,) which vectors are projected (S1 by the given state, S2 when both its fingers are)."""
        mask = np.zeros(len(self.vectors), dtype=bool)
        if s1_projected is None or not self.config.projection or not np.any(s1_projected):
            return mask
        mask[self.roles.s1] = s1_projected
        mask[self.roles.s2] = self.s2_projected(s1_projected, human_vectors_m)
        return mask

    def set_human_vectors(
        self,
        human_vectors_m: NDArray[np.float64],
        s1_projected: NDArray[np.bool_] | None = None,
        *,
        fallback_directions: NDArray[np.float64] | None = None,
    ) -> None:
        """Targets and weights from the (V, 3) operator vectors and the finger->thumb projection state.

        Args:
            s1_projected: (len(S1),) projection state (None: nothing projected).
            fallback_directions: (V, 3) directions for projected vectors whose operator vector is too short
                to have one (e.g. the robot's current vectors); without them such targets are zero.
        """
        human = np.asarray(human_vectors_m, dtype=np.float64)
        mask = self.projection_mask(s1_projected, human)
        np.multiply(human, self.config.beta, out=self._targets)
        if not mask.any():
            weights = self._base_weights
        else:
            weights = np.where(mask, self._projected_weights, self._base_weights)
            rows = np.flatnonzero(mask)
            directions = human[rows]
            norms = np.sqrt(np.einsum("vc,vc->v", directions, directions))
            short = norms < _DEGENERATE_M
            if short.any():
                if fallback_directions is not None:
                    directions[short] = fallback_directions[rows[short]]
                    norms[short] = np.linalg.norm(directions[short], axis=1)
                short = norms < _DEGENERATE_M
                directions[short] = 0.0
                norms[short] = 1.0
            self._targets[rows] = directions * (self._projected_lengths[rows] / norms)[:, None]
        if not np.array_equal(weights, self._weights):
            self._weights[:] = weights
            self._gram = self._incidence.T @ (weights[:, None] * self._incidence)


# ---------------------------------------------------------------------------------------- retargeter
class DexPilotRetargeter(Retargeter):
    """DexPilot with warm start and per-vector pinch hysteresis.

    ``retarget()`` updates the projection state of each finger->thumb vector from the operator's
    distances, solves from the previous solution and (optionally) low-pass filters the output.
    """

    name = "dexpilot"

    def __init__(self, hand: RobotHand, config: DexPilotConfig | None = None) -> None:
        super().__init__(hand)
        self.config = config if config is not None else DexPilotConfig.from_preset("dexpilot")
        self.vectors = KeypointVectors(hand, self.config.vectors)
        self.objective = DexPilotObjective(hand, self.vectors, self.config)
        self.human_hand = HumanHand(self.config.human_hand_length_m, self.config.human_hand_breadth_m)
        config = self.config
        self.solvers = VectorMatchingSolvers(hand, config.newton, config.slsqp, config.solver, config.time_budget_ms, "DexPilot")
        self._initial_q = hand.clip(np.zeros(hand.n_joints))
        self._q_previous = self._initial_q.copy()  # warm start: the last solution
        self._q_output = self._initial_q.copy()  # the last output (filtered, if the filter is on)
        self._projected = np.zeros(self.objective.roles.s1.size, dtype=bool)
        self._cold = True
        self._filter_started = False

    # ------------------------------------------------------------------------------------------ state
    def reset(self) -> None:
        self._q_previous = self._initial_q.copy()
        self._q_output = self._initial_q.copy()
        self._projected[:] = False
        self._cold = True
        self._filter_started = False

    @property
    def previous_q(self) -> NDArray[np.float64]:
        """The warm start of the next frame (the last solution, before the output filter)."""
        return self._q_previous.copy()

    @property
    def projected(self) -> NDArray[np.bool_]:
        """(len(S1),) current projection state of the finger->thumb vectors, in vector order."""
        return self._projected.copy()

    def update_projection(self, human_vectors_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Advance the hysteresis of each finger->thumb vector with the operator's (V, 3) vectors."""
        if not self.config.projection:
            self._projected[:] = False
            return self.projected
        distances = np.linalg.norm(np.asarray(human_vectors_m)[self.objective.roles.s1], axis=1)
        self._projected[distances < self.config.project_on_m] = True
        self._projected[distances > self.config.project_off_m] = False
        return self.projected

    def human_keypoints(self, frame: HandFrame) -> NDArray[np.float64]:
        """The frame's canonical keypoints, from the human model when the frame has only angles."""
        if frame.keypoints_palm_m is not None:
            return frame.keypoints_palm_m
        return self.human_hand.keypoints(frame.glove_angles_rad)

    # ------------------------------------------------------------------------------------------ solve
    def retarget(self, frame: HandFrame) -> RetargetResult:
        start = time.perf_counter()
        human_vectors = self.vectors.human(self.human_keypoints(frame))
        projected = self.update_projection(human_vectors)
        report = self.solve(human_vectors, self._q_previous, projected=projected, start_s=start)
        if self._cold and self.config.cold_start_both_solvers:
            other = self.solve(human_vectors, self._q_previous, projected=projected, solver=self.solvers.other, start_s=start)
            report = better_of(report, other)
        status, message, cost = report.status, report.message, report.value
        if status is Status.HELD or not np.isfinite(report.x).all() or not np.isfinite(cost):
            q = self._q_output.copy()
            status = Status.HELD
            message = message or "solver returned a non-finite configuration"
        else:
            solution = self.hand.clip(report.x)
            self._q_previous = solution
            self._cold = False
            alpha = self.config.filter_alpha
            if alpha is None or not self._filter_started:
                q = solution.copy()
            else:
                q = self.hand.clip(self._q_output + alpha * (solution - self._q_output))
                cost = self.objective.value(q)
            self._filter_started = True
            self._q_output = q
        elapsed_ms = (time.perf_counter() - start) * 1e3
        return RetargetResult(q.copy(), status, float(cost), report.n_evals, elapsed_ms, message)

    def solve(
        self,
        human_vectors_m: NDArray[np.float64],
        q_init: NDArray[np.float64],
        *,
        projected: NDArray[np.bool_] | None = None,
        solver: str | None = None,
        start_s: float | None = None,
        slsqp: SlsqpSolver | None = None,
    ) -> SolveReport:
        """One solve for (V, 3) human vectors from ``q_init``; does not touch the hysteresis state.

        Args:
            projected: (len(S1),) finger->thumb projection state (default: the current state).
            solver: override the configured solver (``"newton"`` / ``"slsqp"``).
            start_s: ``time.perf_counter()`` instant the time budget counts from (default: now).
            slsqp: an SLSQP solver with other tolerances (a tight reference).
        """
        state = self._projected if projected is None else np.asarray(projected, dtype=bool)
        fallback = None
        if state.any() and (np.linalg.norm(human_vectors_m, axis=1) < _DEGENERATE_M).any():
            fallback = self.vectors.robot(self.hand.keypoint_positions(self.hand.clip(q_init)))
        self.objective.set_human_vectors(human_vectors_m, state, fallback_directions=fallback)
        return self.solvers.solve(self.objective, q_init, solver=solver, start_s=start_s, slsqp=slsqp)
