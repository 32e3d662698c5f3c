"""The keypoint-vector-matching objective with its exact gradient and Hessian, shared by HKVM and DexPilot.

    C(q) = 1/2 sum_i w_i ||r_i(q) - t_i||^2 + gamma ||q||^2

``r_i`` are robot keypoint vectors (:class:`~respilot.retarget.vector_matching.vectors.KeypointVectors`),
the targets ``t_i`` and weights ``w_i`` are set per frame: HKVM (paper eq. 1) is ``w = 2``, ``t = beta h``;
DexPilot chooses them from its pinch heuristics. The object is stateless apart from the current target
and its scratch buffers; the solvers call it.

An optional temporal term ``w ||q - q_ref||^2`` (:meth:`set_temporal`; off unless set, and then skipped
entirely) is added to the value, gradient and Hessian; :meth:`vector_value` is the cost without it.

The Hessian is exact: besides the Gauss-Newton term it has the residual-weighted second derivatives of
the keypoints, which for revolute chains are ``d2p/dq_j dq_l = a_j x dp/dq_l`` when joint j is joint l or
one of its ancestors (a_j the joint axis in the palm frame).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from respilot.hands.robot import RobotHand
from respilot.retarget.vector_matching.vectors import KeypointVectors

__all__ = ["WeightedVectorObjective"]


class WeightedVectorObjective:
    """Evaluates C(q), its gradient and Hessian for one target at a time.

    Args:
        hand: the robot hand.
        vectors: the matched vectors.
        gamma: weight of ``||q||^2``.
        weights: (V,) initial weights (default 2 for every vector: HKVM's cost).
    """

    def __init__(
        self, hand: RobotHand, vectors: KeypointVectors, *, gamma: float, weights: NDArray[np.float64] | None = None
    ) -> None:
        self.hand = hand
        self.vectors = vectors
        self.gamma = float(gamma)
        n, k, v = hand.n_joints, len(hand.keypoint_names), len(vectors)
        self._incidence = vectors.incidence  # (V, K)
        self._weights = np.full(v, 2.0) if weights is None else np.array(weights, dtype=np.float64)
        self._weight_column = self._weights[:, None].copy()
        self._gram = self._incidence.T @ (self._weight_column * self._incidence)  # (K, K): A^T diag(w) A
        self._targets = np.zeros((v, 3))
        self._positions = np.zeros((k, 3))
        self._jacobians = np.zeros((k, 3, n))
        self._axes = np.zeros((k, 3, n))
        # _chain[j, l] = 1 when joint j is joint l or an ancestor of it: where a_j x J_l is d2p/dq_j dq_l.
        self._chain = hand.ancestor_mask.astype(np.float64)
        self._strict_chain = self._chain * (1.0 - np.eye(n))
        # (w @ _cross_map).reshape(3, 3) is the matrix M with M @ x = x x w (row r of M_i is e_i x e_r).
        self._cross_map = np.stack([np.cross(unit, np.eye(3)).reshape(-1) for unit in np.eye(3)])
        self._temporal_weight = 0.0
        self._reference = np.zeros(n)

    # ------------------------------------------------------------------------------- temporal term
    def set_temporal(self, weight: float, reference_rad: NDArray[np.float64] | None = None) -> None:
        """Add ``weight ||q - reference||^2`` to the cost (weight 0: off; the cost is then exactly the one without it)."""
        if not weight >= 0.0:
            raise ValueError(f"the temporal weight must be >= 0, got {weight}")
        self._temporal_weight = float(weight)
        if reference_rad is not None:
            self._reference[:] = reference_rad

    def vector_value(self, q: NDArray[np.float64]) -> float:
        """C(q) without the temporal term (paper eq. 1 for HKVM)."""
        weight, self._temporal_weight = self._temporal_weight, 0.0
        try:
            return self.value(q)
        finally:
            self._temporal_weight = weight

    # ------------------------------------------------------------------------------------ targets
    def set_targets(self, targets_m: NDArray[np.float64], weights: NDArray[np.float64] | None = None) -> None:
        """Set the (V, 3) robot target vectors [m] and, optionally, new (V,) non-negative weights."""
        targets = np.asarray(targets_m, dtype=np.float64)
        if targets.shape != self._targets.shape:
            raise ValueError(f"expected targets of shape {self._targets.shape}, got {targets.shape}")
        self._targets[:] = targets
        if weights is not None:
            self.set_weights(weights)

    def set_scaled_targets(self, vectors_m: NDArray[np.float64], scale: float) -> None:
        """Set the targets to ``scale * vectors_m`` ((V, 3) [m]; HKVM's ``beta h``), weights unchanged."""
        np.multiply(vectors_m, scale, out=self._targets)

    def set_weights(self, weights: NDArray[np.float64]) -> None:
        """Set the (V,) non-negative weights (the Gram matrix is rebuilt only when they change)."""
        weights = np.asarray(weights, dtype=np.float64)
        if weights.shape != self._weights.shape:
            raise ValueError(f"expected weights of shape {self._weights.shape}, got {weights.shape}")
        if not np.array_equal(weights, self._weights):
            self._weights[:] = weights
            self._weight_column[:, 0] = weights
            self._gram = self._incidence.T @ (self._weight_column * self._incidence)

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

    # -------------------------------------------------------------------------------- evaluations
    def value(self, q: NDArray[np.float64]) -> float:
        """C(q)."""
        self.hand.keypoint_positions_into(q, self._positions)
        residual = self._incidence @ self._positions - self._targets
        value = float(0.5 * np.vdot(residual, self._weight_column * residual) + self.gamma * np.dot(q, q))
        if self._temporal_weight:
            step = q - self._reference
            value += self._temporal_weight * float(np.dot(step, step))
        return value

    def value_and_gradient(self, q: NDArray[np.float64], gradient_out: NDArray[np.float64]) -> float:
        """C(q), writing dC/dq into ``gradient_out`` (n,) (the SLSQP callback form)."""
        self.hand.keypoint_kinematics_into(q, self._positions, self._jacobians)
        residual = self._incidence @ self._positions - self._targets
        weighted = self._weight_column * residual
        pull = self._incidence.T @ weighted  # (K, 3): dC/dp_k
        n = q.shape[0]
        np.matmul(pull.reshape(1, -1), self._jacobians.reshape(-1, n), out=gradient_out.reshape(1, n))
        gradient_out += (2.0 * self.gamma) * q
        value = float(0.5 * np.vdot(residual, weighted) + self.gamma * np.dot(q, q))
        if self._temporal_weight:
            step = q - self._reference
            gradient_out += (2.0 * self._temporal_weight) * step
            value += self._temporal_weight * float(np.dot(step, step))
        return value

    def value_gradient_hessian(self, q: NDArray[np.float64]) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
        """C(q), its (n,) gradient and exact (n, n) Hessian (the BoxNewton callback form)."""
        positions, jacobians, axes = self._positions, self._jacobians, self._axes
        self.hand.keypoint_kinematics_into(q, positions, jacobians, axes)
        n, k = q.shape[0], positions.shape[0]
        residual = self._incidence @ positions - self._targets
        weighted = self._weight_column * residual
        pull = self._incidence.T @ weighted  # (K, 3): dC/dp_k
        stacked = jacobians.reshape(-1, n)  # (3K, n)
        gradient = pull.reshape(-1) @ stacked + (2.0 * self.gamma) * q
        # Gauss-Newton term: sum_kl G_kl J_k^T J_l.
        hessian = stacked.T @ (self._gram @ jacobians.reshape(k, -1)).reshape(-1, n)
        # Curvature term: sum_k pull_k . d2p_k/dq_j dq_l with d2p/dq_j dq_l = a_j x J_l for j in chain(l)
        # (symmetric; the entries with l an ancestor of j follow by symmetry).
        # pull . (a_j x J_l) = a_j . (J_l x pull): M_k = J_l x pull_k for all l at once, then contract a_j.
        crossed = np.matmul((pull @ self._cross_map).reshape(k, 3, 3), jacobians)  # (K, 3, n)
        curvature = axes.reshape(-1, n).T @ crossed.reshape(-1, n)  # [j, l] = sum_k a_j . (J_l x pull_k)
        hessian += curvature * self._chain
        hessian += (curvature * self._strict_chain).T
        hessian.reshape(-1)[:: n + 1] += 2.0 * self.gamma
        value = float(0.5 * np.vdot(residual, weighted) + self.gamma * np.dot(q, q))
        if self._temporal_weight:
            step = q - self._reference
            gradient += (2.0 * self._temporal_weight) * step
            hessian.reshape(-1)[:: n + 1] += 2.0 * self._temporal_weight
            value += self._temporal_weight * float(np.dot(step, step))
        return value, gradient, hessian
