"""The HKVM objective (paper eq. 1) with its exact gradient and Hessian.

    C(q) = sum_i || r_i(q) - beta h_i ||^2 + gamma ||q||^2

``r_i`` are robot keypoint vectors, ``h_i`` the operator's. This object is stateless apart from the
current target and its scratch buffers; the solvers in :mod:`respilot.retarget.hkvm` call it. The
Hessian is exact: besides the Gauss-Newton term it has the residual-weighted second derivatives of the
keypoints, which for revolute chains are d2p/dq_j dq_l = a_j x dp/dq_l (j an ancestor of l or l itself).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from respilot.hands.robot import RobotHand
from respilot.retarget.vectors import KeypointVectors


class HKVMObjective:
    """Evaluates C(q), its gradient and Hessian for one target at a time."""

    def __init__(self, hand: RobotHand, vectors: KeypointVectors, *, beta: float, gamma: float) -> None:
        self.hand = hand
        self.vectors = vectors
        self.beta = float(beta)
        self.gamma = float(gamma)
        n, k = hand.n_joints, len(hand.keypoint_names)
        self._incidence = vectors.incidence
        self._gram = vectors.incidence.T @ vectors.incidence  # (K, K)
        self._target = np.zeros((len(vectors), 3))
        self._positions = np.zeros((k, 3))
        self._jacobians = np.zeros((k, 3, n))
        self._axes = np.zeros((k, 3, n))
        self._upper = hand.ancestor_mask.astype(np.float64)
        self._skew_map = np.zeros((3, 9))  # w @ map -> M with M @ v = v x w
        for row, col, axis, sign in ((0, 1, 2, 1), (0, 2, 1, -1), (1, 0, 2, -1), (1, 2, 0, 1), (2, 0, 1, 1), (2, 1, 0, -1)):
            self._skew_map[axis, 3 * row + col] = sign

    def set_human_vectors(self, human_vectors_m: NDArray[np.float64]) -> None:
        """Set the operator's (V, 3) vectors [m]; the target becomes beta * h."""
        np.multiply(human_vectors_m, self.beta, out=self._target)

    @property
    def target_m(self) -> NDArray[np.float64]:
        """(V, 3) current scaled target vectors beta * h [m]."""
        return self._target

    def value(self, q: NDArray[np.float64]) -> float:
        """C(q)."""
        self.hand.keypoint_positions_into(q, self._positions)
        residual = self._incidence @ self._positions - self._target
        return float(np.vdot(residual, residual) + self.gamma * np.dot(q, q))

    def value_and_gradient(self, q: NDArray[np.float64], gradient_out: NDArray[np.float64]) -> float:
        """C(q), writing dC/dq into ``gradient_out`` (n,)."""
        self.hand.keypoint_kinematics_into(q, self._positions, self._jacobians)
        residual = self._incidence @ self._positions - self._target
        force = self._incidence.T @ residual  # (K, 3): dC/dp_k / 2
        n = q.shape[0]
        np.matmul(force.reshape(1, -1), self._jacobians.reshape(-1, n), out=gradient_out.reshape(1, n))
        gradient_out += self.gamma * q
        gradient_out *= 2.0
        return float(np.vdot(residual, residual) + self.gamma * np.dot(q, q))

    def value_gradient_hessian(self, q: NDArray[np.float64]) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
        """C(q), its (n,) gradient and exact (n, n) Hessian."""
        positions, jacobians, axes = self._positions, self._jacobians, self._axes
        self.hand.keypoint_kinematics_into(q, positions, jacobians, axes)
        n = q.shape[0]
        residual = self._incidence @ positions - self._target
        force = self._incidence.T @ residual  # (K, 3)
        flat_j = jacobians.reshape(-1, n)
        gradient = 2.0 * (force.reshape(-1) @ flat_j + self.gamma * q)
        # Gauss-Newton part: J^T (G kron I3) J with G the incidence Gram matrix.
        weighted = (self._gram @ jacobians.reshape(len(positions), -1)).reshape(-1, n)
        hessian = flat_j.T @ weighted
        # Second-order part: sum_k w_k . (a_j x J_l) = a_j . (J_l x w_k), for j ancestor-or-self of l.
        cross = np.matmul((force @ self._skew_map).reshape(-1, 3, 3), jacobians)  # J_l x w_k
        upper = (axes.reshape(-1, n).T @ cross.reshape(-1, n)) * self._upper
        hessian += upper
        hessian += upper.T
        diagonal = hessian.reshape(-1)[:: n + 1]  # a view: the diagonal was counted twice above
        diagonal -= upper.reshape(-1)[:: n + 1]
        diagonal += self.gamma
        hessian *= 2.0
        value = float(np.vdot(residual, residual) + self.gamma * np.dot(q, q))
        return value, gradient, hessian
