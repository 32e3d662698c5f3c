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
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import cho_factor, cho_solve
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotri as _dpotri
from scipy.linalg.lapack import dtrtri as _dtrtri
from scipy.optimize import minimize

from respilot.errors import InvalidInputError
from respilot.gp.kernel import angle_kernel, wrapped_difference

NOISE_VARIANCE_FLOOR = 1e-6
"""Smallest noise variance sigma^2 (in squared residual units) the GP uses."""
MIN_POINTS = 3
LENGTHSCALE_BOUNDS_RAD = (0.2, 20.0)
"""Allowed lengthscales [rad]. The lower bound (about 11 deg) is about how repeatably a person places a
finger joint and how accurately a glove reads it: a shorter lengthscale would fit the operator's
matching noise between poses rather than the pose-to-pose structure, and make the map jumpy."""
NOISE_STD_BOUNDS = (1e-4, 0.05)
"""Allowed noise standard deviation sigma (residual V-row units). The labels are exact robot
configurations, so the GP must (nearly) interpolate them: 0.05 keeps the noise at most 1/400 of the
kernel's unit variance, i.e. a calibration pose retargets to its label within a few hundredths of a radian."""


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
    mean: NDArray[np.float64] | None = None

    @property
    def noise_variance(self) -> float:
        return float(self.noise_std**2 + NOISE_VARIANCE_FLOOR)

    @property
    def task_covariance(self) -> NDArray[np.float64]:
        return self.task_cholesky @ self.task_cholesky.T

    def to_vector(self) -> NDArray[np.float64]:
        """Unconstrained vector: log lengthscales, log noise std, L's lower triangle with log diagonal,
        then the constant mean if the model has one."""
        lower = self.task_cholesky.copy()
        diagonal = np.diag_indices_from(lower)
        lower[diagonal] = np.log(lower[diagonal])
        rows, cols = np.tril_indices_from(lower)
        mean: Any = [] if self.mean is None else self.mean
        return np.concatenate([np.log(self.lengthscales_rad), [np.log(self.noise_std)], lower[rows, cols], mean])

    @classmethod
    def from_vector(
        cls, vector: NDArray[np.float64], n_inputs: int, n_tasks: int, *, constant_mean: bool = False
    ) -> IcmParameters:
        vector = np.asarray(vector, dtype=np.float64)
        lower = np.zeros((n_tasks, n_tasks))
        rows, cols = np.tril_indices(n_tasks)
        end = n_inputs + 1 + rows.size
        lower[rows, cols] = vector[n_inputs + 1 : end]
        diagonal = np.diag_indices(n_tasks)
        lower[diagonal] = np.exp(lower[diagonal])
        mean = vector[end : end + n_tasks].copy() if constant_mean else None
        return cls(np.exp(vector[:n_inputs]), float(np.exp(vector[n_inputs])), lower, mean)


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


class MarginalLikelihood:
    """log p(Y | theta) (eq. 4) and its gradient for one dataset, with the input differences cached."""

    def __init__(self, inputs: NDArray[np.float64], targets: NDArray[np.float64], *, constant_mean: bool = False) -> None:
        self.inputs = inputs
        self.targets = targets
        self.constant_mean = constant_mean
        self._squared_differences = wrapped_difference(inputs, inputs) ** 2  # (n, n, d)
        self._flat_squared_differences = self._squared_differences.reshape(-1, inputs.shape[1])
        self._diagonal_t = np.diag_indices(targets.shape[1])
        self._tril_t = np.tril_indices(targets.shape[1])
        self._tril_end = inputs.shape[1] + 1 + self._tril_t[0].size
        self._eye_n = np.eye(inputs.shape[0])
        self._eye_t = np.eye(targets.shape[1])

    def parameters(self, vector: NDArray[np.float64]) -> IcmParameters:
        return IcmParameters.from_vector(vector, self.inputs.shape[1], self.targets.shape[1], constant_mean=self.constant_mean)

    def __call__(self, vector: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        n, t = self.targets.shape
        d = self.inputs.shape[1]
        # Unpack theta without building an IcmParameters (this runs thousands of times per fit).
        lengthscales = np.exp(vector[:d])
        noise_std = float(np.exp(vector[d]))
        lower = np.zeros((t, t))
        lower[self._tril_t] = vector[d + 1 : self._tril_end]
        lower[self._diagonal_t] = np.exp(lower[self._diagonal_t])
        inverse_squared = 1.0 / lengthscales**2
        kernel = np.exp(-0.5 * (self._squared_differences @ inverse_squared))
        k_sigma = kernel + (noise_std**2 + NOISE_VARIANCE_FLOOR) * self._eye_n
        # Direct LAPACK calls: this runs thousands of times per fit and numpy's wrappers cost more than the maths.
        cholesky, info = _dpotrf(k_sigma, lower=1, clean=1)
        if info != 0:
            raise np.linalg.LinAlgError("the kernel matrix is not positive definite")
        inv_lower_sigma, _ = _dpotri(cholesky, lower=1)
        inv_sigma = np.tril(inv_lower_sigma) + np.tril(inv_lower_sigma, -1).T
        targets = self.targets - vector[self._tril_end :] if self.constant_mean else self.targets
        a_y = inv_sigma @ targets  # K_sigma^-1 Y
        inv_lower, _ = _dtrtri(lower, lower=1)
        b = inv_lower.T @ inv_lower  # K_t^-1
        w = a_y @ b  # K_sigma^-1 Y K_t^-1
        fit = float(np.sum(w * targets))
        log_det_sigma = 2.0 * float(np.sum(np.log(np.diagonal(cholesky))))
        log_det_task = 2.0 * float(np.sum(np.log(np.diagonal(lower))))
        value = -0.5 * fit - 0.5 * t * log_det_sigma - 0.5 * n * log_det_task - 0.5 * n * t * np.log(2 * np.pi)

        g_sigma = 0.5 * (w @ a_y.T) - 0.5 * t * inv_sigma  # d value / d K_sigma
        g_task = 0.5 * (b @ (targets.T @ a_y) @ b) - 0.5 * n * b  # d value / d K_t
        grad_log_lengthscales = ((g_sigma * kernel).reshape(-1) @ self._flat_squared_differences) * inverse_squared
        grad_log_noise = np.trace(g_sigma) * 2.0 * noise_std**2
        grad_lower = 2.0 * g_task @ lower
        grad_lower[self._diagonal_t] *= lower[self._diagonal_t]
        parts = [grad_log_lengthscales, np.array([grad_log_noise]), grad_lower[self._tril_t]]
        if self.constant_mean:
            parts.append(w.sum(axis=0))
        return value, np.concatenate(parts)


def log_marginal_likelihood(
    vector: NDArray[np.float64], inputs: NDArray[np.float64], targets: NDArray[np.float64], *, constant_mean: bool = False
) -> tuple[float, NDArray[np.float64]]:
    """Exact log marginal likelihood (eq. 4) and its gradient w.r.t. the unconstrained vector."""
    return MarginalLikelihood(inputs, targets, constant_mean=constant_mean)(vector)


def _initial_vector(inputs: NDArray[np.float64], targets: NDArray[np.float64], constant_mean: bool) -> NDArray[np.float64]:
    """A data-scaled start: lengthscales from the input spread, K_t from the target covariance."""
    spread = np.std(inputs, axis=0)
    lengthscales = np.clip(np.where(spread > 1e-3, spread, 1.0), *LENGTHSCALE_BOUNDS_RAD)
    mean = targets.mean(axis=0) if constant_mean else None
    centred = targets - (mean if mean is not None else 0.0)
    covariance = centred.T @ centred / targets.shape[0] + 1e-4 * np.eye(targets.shape[1])
    noise = float(np.clip(0.1 * np.sqrt(np.mean(np.diag(covariance))), *NOISE_STD_BOUNDS))
    return IcmParameters(lengthscales, noise, np.linalg.cholesky(covariance), mean).to_vector()


def _bounds(d: int, t: int, constant_mean: bool, bounded: bool = True) -> list[tuple[float | None, float | None]]:
    """Box bounds of the unconstrained vector; ``bounded=False``: none at all (the paper's fit, where only
    positivity is built into the parameterisation and the noise floor keeps K_sigma invertible)."""
    size = d + 1 + t * (t + 1) // 2 + (t if constant_mean else 0)
    if not bounded:
        return [(None, None)] * size
    log_l = (float(np.log(LENGTHSCALE_BOUNDS_RAD[0])), float(np.log(LENGTHSCALE_BOUNDS_RAD[1])))
    log_s = (float(np.log(NOISE_STD_BOUNDS[0])), float(np.log(NOISE_STD_BOUNDS[1])))
    rows, cols = np.tril_indices(t)
    bounds: list[tuple[float | None, float | None]] = []
    bounds += [log_l] * d + [log_s]
    bounds += [(-12.0, 5.0) if r == c else (None, None) for r, c in zip(rows, cols, strict=True)]
    return bounds + [(None, None)] * (t if constant_mean else 0)


def fit_lbfgs(
    inputs: object, targets: object, *, constant_mean: bool = False, restarts: int = 5, seed: int = 0, bounded: bool = True
) -> tuple[IcmParameters, float]:
    """Maximise the exact log marginal likelihood with L-BFGS-B (analytic gradient), from a data-scaled
    start and up to ``restarts`` seeded perturbations of it; returns the best parameters and their value.

    The likelihood of a dozen poses is multi-modal (lengthscales trade off against each other): with two
    restarts one synthetic operator's index finger ended 2.6 nats below the paper's Adam fit, with five
    every tested operator reached it.
    """
    x, y = _check_data(inputs, targets)
    problem = MarginalLikelihood(x, y, constant_mean=constant_mean)
    bounds = _bounds(x.shape[1], y.shape[1], constant_mean, bounded)
    low = np.array([-np.inf if b[0] is None else b[0] for b in bounds])
    high = np.array([np.inf if b[1] is None else b[1] for b in bounds])
    start = np.clip(_initial_vector(x, y, constant_mean), low, high)
    rng = np.random.default_rng(seed)
    best_value, best_vector = -np.inf, start

    def negative(vector: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        value, gradient = problem(vector)
        return -value, -gradient

    # Screen every start with a short run, then converge the three most promising: most of the cost of a
    # multi-start fit is spent polishing optima that lose anyway. (Screening 60 iterations and polishing two
    # misranked one tested operator by 2.6 nats; 150 and three did not.)
    screened: list[tuple[float, NDArray[np.float64]]] = []
    for attempt in range(restarts + 1):
        initial = start if attempt == 0 else np.clip(start + rng.normal(scale=0.5, size=start.shape), low, high)
        try:
            result = minimize(negative, initial, jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": 150})
        except np.linalg.LinAlgError:
            continue
        if np.isfinite(result.fun):
            screened.append((-float(result.fun), result.x))
    screened.sort(key=lambda item: -item[0])
    for _, candidate in screened[:3]:
        try:
            result = minimize(
                negative,
                candidate,
                jac=True,
                method="L-BFGS-B",
                bounds=bounds,
                options={"maxiter": 1000, "ftol": 1e-11, "gtol": 1e-6},
            )
        except np.linalg.LinAlgError:
            continue
        if np.isfinite(result.fun) and -result.fun > best_value:
            best_value, best_vector = -float(result.fun), result.x
    if not np.isfinite(best_value):
        raise InvalidInputError("GP fit failed: the kernel matrix was never positive definite")
    return problem.parameters(best_vector), best_value


def fit_adam(
    inputs: object,
    targets: object,
    *,
    constant_mean: bool = False,
    learning_rate: float = 0.01,
    epochs: int = 3000,
    seed: int = 0,
    bounded: bool = True,
) -> tuple[IcmParameters, float]:
    """The paper's fitter (Algorithm 3): random initialisation, Adam (lr 0.01, 3000 epochs) on the exact
    marginal likelihood, projected onto the same parameter bounds as :func:`fit_lbfgs` (``bounded=False``:
    no bounds, as the paper fits)."""
    x, y = _check_data(inputs, targets)
    problem = MarginalLikelihood(x, y, constant_mean=constant_mean)
    d, t = x.shape[1], y.shape[1]
    rng = np.random.default_rng(seed)
    parts: list[Any] = [rng.uniform(-1.0, 1.0, d), rng.uniform(-3.0, -1.0, 1), _random_lower(rng, t)]
    if constant_mean:
        parts.append(rng.normal(scale=0.1, size=t))
    bounds = _bounds(d, t, constant_mean, bounded)
    low = np.array([-np.inf if b[0] is None else b[0] for b in bounds])
    high = np.array([np.inf if b[1] is None else b[1] for b in bounds])
    vector: NDArray[np.float64] = np.clip(np.concatenate(parts), low, high)
    first, second = np.zeros_like(vector), np.zeros_like(vector)
    beta_1, beta_2, epsilon = 0.9, 0.999, 1e-8
    scale = 1.0 / (x.shape[0] * t)  # per-datum loss, as GPyTorch's ExactMarginalLogLikelihood
    for epoch in range(1, epochs + 1):
        _, gradient = problem(vector)
        step = -gradient * scale  # minimise the negative
        first = beta_1 * first + (1 - beta_1) * step
        second = beta_2 * second + (1 - beta_2) * step**2
        vector = vector - learning_rate * (first / (1 - beta_1**epoch)) / (np.sqrt(second / (1 - beta_2**epoch)) + epsilon)
        np.clip(vector, low, high, out=vector)  # the same constrained model as fit_lbfgs
    value, _ = problem(vector)
    return problem.parameters(vector), float(value)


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
        self._mean = np.zeros(y.shape[1]) if parameters.mean is None else parameters.mean
        self.alpha = cho_solve(cho_factor(k_sigma, lower=True), y - self._mean)
        self._inverse_lengthscales = 1.0 / parameters.lengthscales_rad

    @classmethod
    def fit(cls, inputs: object, targets: object, *, method: str = "lbfgs", constant_mean: bool = False, seed: int = 0) -> IcmGP:
        """Fit the hyperparameters (``"lbfgs"``: fast default; ``"adam"``: the paper's) and cache the posterior.

        ``constant_mean`` learns a constant mean vector (the direct GP baseline); Res-GP's mean is zero.
        """
        if method == "lbfgs":
            parameters, _ = fit_lbfgs(inputs, targets, constant_mean=constant_mean, seed=seed)
        elif method == "adam":
            parameters, _ = fit_adam(inputs, targets, constant_mean=constant_mean, seed=seed)
        else:
            raise InvalidInputError(f"GP fit method must be 'lbfgs' or 'adam', got {method!r}")
        return cls(inputs, targets, parameters)

    def log_marginal_likelihood(self) -> float:
        constant_mean = self.parameters.mean is not None
        value, _ = log_marginal_likelihood(self.parameters.to_vector(), self.inputs, self.targets, constant_mean=constant_mean)
        return value

    def predict_mean(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """(T,) posterior mean at one (d,) input (per-frame path: one kernel row, one product)."""
        difference = x - self.inputs
        wrapped = np.arctan2(np.sin(difference), np.cos(difference)) * self._inverse_lengthscales
        row = np.exp(-0.5 * np.einsum("nd,nd->n", wrapped, wrapped))
        return row @ self.alpha + self._mean

    def predict_mean_batch(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """(m, T) posterior means at (m, d) inputs."""
        kernel = angle_kernel(np.asarray(x, dtype=np.float64), self.inputs, self.parameters.lengthscales_rad)
        return kernel @ self.alpha + self._mean
