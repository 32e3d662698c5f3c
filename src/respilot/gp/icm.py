"""Exact intrinsic-coregionalisation (ICM) GP: one per robot finger in Res-GP.

Model (paper section 3.2 and eq. 4): targets Y (n, T) (n calibration poses, T = 2|f| outputs: the
finger's residual rows flattened), zero mean, covariance of the stacked targets K_t kron K_sigma with
K_sigma = K + sigma^2 I, K the wrapped-angle kernel (eq. 2) between the poses' human finger angles and
K_t a full-rank T x T task covariance (parameterised by its Cholesky factor with a positive diagonal,
so it is positive definite by construction). With this covariance

    log p(Y) = -1/2 tr(K_sigma^-1 Y K_t^-1 Y^T) - T/2 log|K_sigma| - n/2 log|K_t| - nT/2 log 2 pi

and the posterior mean at x* is k*^T K_sigma^-1 Y (Appendix A): K_t shapes the fit but not the mean,
so one prediction is one kernel row and one (n, T) product with a cached alpha = K_sigma^-1 Y.

Regularisation (documented behaviour for near-duplicate poses): the noise variance has a floor of
:data:`NOISE_VARIANCE_FLOOR`, so K_sigma stays well conditioned even when two poses coincide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.optimize import minimize

from respilot.errors import InvalidInputError
from respilot.gp.kernel import angle_kernel, wrapped_difference

NOISE_VARIANCE_FLOOR = 1e-6
"""Smallest noise variance sigma^2 (in squared residual units) the GP uses."""
MIN_POINTS = 3
LENGTHSCALE_BOUNDS_RAD = (0.02, 20.0)
NOISE_STD_BOUNDS = (1e-4, 1.0)


@dataclass(frozen=True)
class IcmParameters:
    """Hyperparameters theta of one ICM GP.

    Attributes:
        lengthscales_rad: (d,) one per input angle.
        noise_std: sigma (the noise variance is sigma^2 + the floor).
        task_cholesky: (T, T) lower-triangular factor L of K_t = L L^T, positive diagonal.
    """

    lengthscales_rad: NDArray[np.float64]
    noise_std: float
    task_cholesky: NDArray[np.float64]

    @property
    def noise_variance(self) -> float:
        return float(self.noise_std**2 + NOISE_VARIANCE_FLOOR)

    @property
    def task_covariance(self) -> NDArray[np.float64]:
        return self.task_cholesky @ self.task_cholesky.T

    def to_vector(self) -> NDArray[np.float64]:
        """Unconstrained vector: log lengthscales, log noise std, L's lower triangle with log diagonal."""
        lower = self.task_cholesky.copy()
        diagonal = np.diag_indices_from(lower)
        lower[diagonal] = np.log(lower[diagonal])
        rows, cols = np.tril_indices_from(lower)
        return np.concatenate([np.log(self.lengthscales_rad), [np.log(self.noise_std)], lower[rows, cols]])

    @classmethod
    def from_vector(cls, vector: NDArray[np.float64], n_inputs: int, n_tasks: int) -> IcmParameters:
        vector = np.asarray(vector, dtype=np.float64)
        lower = np.zeros((n_tasks, n_tasks))
        rows, cols = np.tril_indices(n_tasks)
        lower[rows, cols] = vector[n_inputs + 1 :]
        diagonal = np.diag_indices(n_tasks)
        lower[diagonal] = np.exp(lower[diagonal])
        return cls(np.exp(vector[:n_inputs]), float(np.exp(vector[n_inputs])), lower)


def _check_data(inputs: object, targets: object) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    x = np.asarray(inputs, dtype=np.float64)
    y = np.asarray(targets, dtype=np.float64)
    if x.ndim != 2 or y.ndim != 2 or x.shape[0] != y.shape[0]:
        raise InvalidInputError(f"GP data must be inputs (n, d) and targets (n, T) with the same n, got {x.shape} and {y.shape}")
    if x.shape[0] < MIN_POINTS:
        raise InvalidInputError(f"a GP needs at least {MIN_POINTS} labelled poses, got {x.shape[0]}")
    for name, array in (("inputs", x), ("targets", y)):
        if not np.isfinite(array).all():
            row = int(np.flatnonzero(~np.isfinite(array).all(axis=1))[0])
            raise InvalidInputError(f"GP {name} of pose {row} are not finite: {array[row].tolist()}")
    return x, y


def log_marginal_likelihood(
    vector: NDArray[np.float64], inputs: NDArray[np.float64], targets: NDArray[np.float64]
) -> tuple[float, NDArray[np.float64]]:
    """Exact log marginal likelihood (eq. 4) and its gradient w.r.t. the unconstrained vector."""
    n, d = inputs.shape
    t = targets.shape[1]
    params = IcmParameters.from_vector(vector, d, t)
    differences = wrapped_difference(inputs, inputs)  # (n, n, d)
    kernel = angle_kernel(inputs, inputs, params.lengthscales_rad)
    k_sigma = kernel + params.noise_variance * np.eye(n)
    factor = cho_factor(k_sigma, lower=True)
    a_y = cho_solve(factor, targets)  # K_sigma^-1 Y
    lower = params.task_cholesky
    inv_lower = solve_triangular(lower, np.eye(t), lower=True)
    b = inv_lower.T @ inv_lower  # K_t^-1
    w = a_y @ b  # K_sigma^-1 Y K_t^-1
    fit = float(np.sum(w * targets))
    log_det_sigma = 2.0 * float(np.sum(np.log(np.diag(factor[0]))))
    log_det_task = 2.0 * float(np.sum(np.log(np.diag(lower))))
    value = -0.5 * fit - 0.5 * t * log_det_sigma - 0.5 * n * log_det_task - 0.5 * n * t * np.log(2 * np.pi)

    inv_sigma = cho_solve(factor, np.eye(n))
    g_sigma = 0.5 * (w @ a_y.T) - 0.5 * t * inv_sigma  # d value / d K_sigma
    g_task = 0.5 * (b @ (targets.T @ a_y) @ b) - 0.5 * n * b  # d value / d K_t
    grad_log_lengthscales = np.einsum("nm,nm,nmd->d", g_sigma, kernel, differences**2) / params.lengthscales_rad**2
    grad_log_noise = np.trace(g_sigma) * 2.0 * params.noise_std**2
    grad_lower = 2.0 * g_task @ lower
    diagonal = np.diag_indices(t)
    grad_lower[diagonal] *= lower[diagonal]
    rows, cols = np.tril_indices(t)
    gradient = np.concatenate([grad_log_lengthscales, [grad_log_noise], grad_lower[rows, cols]])
    return value, gradient


def _initial_vector(inputs: NDArray[np.float64], targets: NDArray[np.float64]) -> NDArray[np.float64]:
    """A data-scaled start: lengthscales from the input spread, K_t from the target covariance."""
    spread = np.std(inputs, axis=0)
    lengthscales = np.clip(np.where(spread > 1e-3, spread, 1.0), *LENGTHSCALE_BOUNDS_RAD)
    covariance = np.cov(targets, rowvar=False, bias=True) if targets.shape[0] > 1 else np.eye(targets.shape[1])
    covariance = np.atleast_2d(covariance) + 1e-4 * np.eye(targets.shape[1])
    noise = float(np.clip(0.1 * np.sqrt(np.mean(np.diag(covariance))), *NOISE_STD_BOUNDS))
    return IcmParameters(lengthscales, noise, np.linalg.cholesky(covariance)).to_vector()


def _bounds(d: int, t: int) -> list[tuple[float | None, float | None]]:
    log_l = (float(np.log(LENGTHSCALE_BOUNDS_RAD[0])), float(np.log(LENGTHSCALE_BOUNDS_RAD[1])))
    log_s = (float(np.log(NOISE_STD_BOUNDS[0])), float(np.log(NOISE_STD_BOUNDS[1])))
    rows, cols = np.tril_indices(t)
    task = [(-12.0, 5.0) if r == c else (None, None) for r, c in zip(rows, cols, strict=True)]
    return [log_l] * d + [log_s] + task


def fit_lbfgs(inputs: object, targets: object, *, restarts: int = 3, seed: int = 0) -> tuple[IcmParameters, float]:
    """Maximise the exact log marginal likelihood with L-BFGS-B (analytic gradient), from a data-scaled
    start and ``restarts`` seeded perturbations of it; returns the best parameters and their value."""
    x, y = _check_data(inputs, targets)
    d, t = x.shape[1], y.shape[1]
    bounds = _bounds(d, t)
    start = _initial_vector(x, y)
    rng = np.random.default_rng(seed)
    best_value, best_vector = -np.inf, start

    def negative(vector: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        value, gradient = log_marginal_likelihood(vector, x, y)
        return -value, -gradient

    for attempt in range(restarts + 1):
        initial = start if attempt == 0 else start + rng.normal(scale=0.5, size=start.shape)
        initial = np.clip(
            initial,
            [b[0] if b[0] is not None else -np.inf for b in bounds],
            [b[1] if b[1] is not None else np.inf for b in bounds],
        )
        try:
            result = minimize(negative, initial, jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": 500})
        except np.linalg.LinAlgError:
            continue
        if np.isfinite(result.fun) and -result.fun > best_value:
            best_value, best_vector = -float(result.fun), result.x
    if not np.isfinite(best_value):
        raise InvalidInputError("GP fit failed: the kernel matrix was never positive definite")
    return IcmParameters.from_vector(best_vector, d, t), best_value


def fit_adam(
    inputs: object, targets: object, *, learning_rate: float = 0.01, epochs: int = 3000, seed: int = 0
) -> tuple[IcmParameters, float]:
    """The paper's fitter (Algorithm 3): random initialisation, Adam on the exact marginal likelihood."""
    x, y = _check_data(inputs, targets)
    d, t = x.shape[1], y.shape[1]
    rng = np.random.default_rng(seed)
    vector = np.concatenate([rng.uniform(-1.0, 1.0, d), [rng.uniform(-3.0, -1.0)], _random_lower(rng, t)])
    first, second = np.zeros_like(vector), np.zeros_like(vector)
    beta_1, beta_2, epsilon = 0.9, 0.999, 1e-8
    scale = 1.0 / (x.shape[0] * t)  # per-datum loss, as GPyTorch's ExactMarginalLogLikelihood
    for epoch in range(1, epochs + 1):
        _, gradient = log_marginal_likelihood(vector, x, y)
        step = -gradient * scale  # minimise the negative
        first = beta_1 * first + (1 - beta_1) * step
        second = beta_2 * second + (1 - beta_2) * step**2
        vector = vector - learning_rate * (first / (1 - beta_1**epoch)) / (np.sqrt(second / (1 - beta_2**epoch)) + epsilon)
    value, _ = log_marginal_likelihood(vector, x, y)
    return IcmParameters.from_vector(vector, d, t), float(value)


def _random_lower(rng: np.random.Generator, t: int) -> NDArray[np.float64]:
    rows, cols = np.tril_indices(t)
    return np.where(rows == cols, rng.uniform(-2.5, -1.0, rows.size), rng.normal(scale=0.05, size=rows.size))


class IcmGP:
    """A fitted ICM GP with its posterior mean cached (``alpha = K_sigma^-1 Y``)."""

    def __init__(self, inputs: object, targets: object, parameters: IcmParameters) -> None:
        x, y = _check_data(inputs, targets)
        self.inputs = x
        self.targets = y
        self.parameters = parameters
        k_sigma = angle_kernel(x, x, parameters.lengthscales_rad) + parameters.noise_variance * np.eye(x.shape[0])
        self.alpha = cho_solve(cho_factor(k_sigma, lower=True), y)
        self._inverse_lengthscales = 1.0 / parameters.lengthscales_rad

    @classmethod
    def fit(cls, inputs: object, targets: object, *, method: str = "lbfgs", seed: int = 0) -> IcmGP:
        """Fit the hyperparameters (``"lbfgs"``: fast default; ``"adam"``: the paper's) and cache the posterior."""
        if method == "lbfgs":
            parameters, _ = fit_lbfgs(inputs, targets, seed=seed)
        elif method == "adam":
            parameters, _ = fit_adam(inputs, targets, seed=seed)
        else:
            raise InvalidInputError(f"GP fit method must be 'lbfgs' or 'adam', got {method!r}")
        return cls(inputs, targets, parameters)

    def log_marginal_likelihood(self) -> float:
        value, _ = log_marginal_likelihood(self.parameters.to_vector(), self.inputs, self.targets)
        return value

    def predict_mean(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """(T,) posterior mean at one (d,) input (per-frame path: one kernel row, one product)."""
        difference = x - self.inputs
        wrapped = np.arctan2(np.sin(difference), np.cos(difference)) * self._inverse_lengthscales
        row = np.exp(-0.5 * np.einsum("nd,nd->n", wrapped, wrapped))
        return row @ self.alpha

    def predict_mean_batch(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """(m, T) posterior means at (m, d) inputs."""
        return angle_kernel(np.asarray(x, dtype=np.float64), self.inputs, self.parameters.lengthscales_rad) @ self.alpha
