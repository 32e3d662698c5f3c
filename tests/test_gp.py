"""The ICM GP core of Res-GP: kernel, representation, exact marginal likelihood, fitters, posterior."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from respilot.errors import InvalidInputError
from respilot.gp import IcmGP, IcmParameters, angle_kernel, angles_from_rows, fit_adam, fit_lbfgs, rows_from_angles
from respilot.gp.icm import NOISE_VARIANCE_FLOOR, log_marginal_likelihood


def dataset(rng: np.random.Generator, n: int = 12, d: int = 4) -> tuple[np.ndarray, np.ndarray]:
    x = rng.uniform(-0.5, 1.5, size=(n, d))
    y = np.c_[np.sin(x @ rng.normal(size=(d, 4))), 0.3 * np.cos(x @ rng.normal(size=(d, 4)))] * 0.2
    return x, y + rng.normal(scale=0.01, size=y.shape)


def test_representation_round_trip(rng: np.random.Generator) -> None:
    angles = rng.uniform(-np.pi + 1e-9, np.pi, size=(50, 4))
    np.testing.assert_allclose(angles_from_rows(rows_from_angles(angles)), angles, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(rows_from_angles(angles), axis=-1), 1.0)


def test_kernel_is_equation_two(rng: np.random.Generator) -> None:
    x1, x2 = rng.uniform(-np.pi, np.pi, size=(5, 3)), rng.uniform(-np.pi, np.pi, size=(4, 3))
    lengthscales = np.array([0.3, 0.7, 1.5])
    v1, v2 = rows_from_angles(x1), rows_from_angles(x2)
    expected = np.empty((5, 4))
    for i in range(5):
        for j in range(4):
            cosine = np.clip(np.sum(v1[i] * v2[j], axis=-1), -1, 1)
            expected[i, j] = np.exp(-np.sum(np.arccos(cosine) ** 2 / (2 * lengthscales**2)))
    np.testing.assert_allclose(angle_kernel(x1, x2, lengthscales), expected, atol=1e-10)
    # wrapped: angles 2 pi apart are the same input
    np.testing.assert_allclose(angle_kernel(x1, x1 + 2 * np.pi, lengthscales).diagonal(), 1.0)


def test_marginal_likelihood_equals_the_dense_gaussian(rng: np.random.Generator) -> None:
    x, y = dataset(rng)
    n, t = y.shape
    lower = np.tril(rng.normal(scale=0.1, size=(t, t)), -1) + np.diag(rng.uniform(0.05, 0.3, t))
    params = IcmParameters(np.array([0.4, 0.8, 1.2, 0.6]), 0.05, lower)
    value, _ = log_marginal_likelihood(params.to_vector(), x, y)
    k_sigma = angle_kernel(x, x, params.lengthscales_rad) + params.noise_variance * np.eye(n)
    dense = np.kron(params.task_covariance, k_sigma)  # targets stacked task-major: vec(Y) by columns
    expected = multivariate_normal(mean=np.zeros(n * t), cov=dense).logpdf(y.T.reshape(-1))
    assert value == pytest.approx(expected, rel=1e-10)


def test_gradient_matches_central_differences(rng: np.random.Generator) -> None:
    x, y = dataset(rng, n=8)
    vector = IcmParameters(
        np.array([0.5, 0.9, 1.1, 0.7]), 0.08, np.diag(np.full(8, 0.2)) + np.tril(rng.normal(scale=0.05, size=(8, 8)), -1)
    ).to_vector()
    _, gradient = log_marginal_likelihood(vector, x, y)
    numeric = np.zeros_like(vector)
    for i in range(vector.size):
        step = np.zeros_like(vector)
        step[i] = 1e-6
        numeric[i] = (log_marginal_likelihood(vector + step, x, y)[0] - log_marginal_likelihood(vector - step, x, y)[0]) / 2e-6
    np.testing.assert_allclose(gradient, numeric, rtol=1e-5, atol=1e-5)


def test_fast_fit_reaches_the_paper_fitter(rng: np.random.Generator) -> None:
    x, y = dataset(rng, n=14)
    _, fast = fit_lbfgs(x, y)
    _, paper = fit_adam(x, y, epochs=3000)
    assert fast >= paper - 0.5


def test_posterior_mean_is_the_appendix_formula_and_interpolates(rng: np.random.Generator) -> None:
    x, y = dataset(rng, n=10)
    gp = IcmGP.fit(x, y)
    point = rng.uniform(-0.5, 1.5, size=4)
    k_sigma = angle_kernel(x, x, gp.parameters.lengthscales_rad) + gp.parameters.noise_variance * np.eye(10)
    expected = angle_kernel(point[None], x, gp.parameters.lengthscales_rad)[0] @ np.linalg.solve(k_sigma, y)
    np.testing.assert_allclose(gp.predict_mean(point), expected, atol=1e-12)
    np.testing.assert_allclose(gp.predict_mean_batch(x[:3]), np.stack([gp.predict_mean(p) for p in x[:3]]), atol=1e-12)
    # small noise: the mean passes close to the training targets
    assert np.abs(gp.predict_mean_batch(x) - y).max() < 0.05
    # far from all data the zero-mean prior takes over
    assert np.abs(gp.predict_mean(x[0] + np.pi)).max() < np.abs(y).max()


def test_bad_data_and_duplicates(rng: np.random.Generator) -> None:
    x, y = dataset(rng, n=6)
    with pytest.raises(InvalidInputError, match="at least 3 labelled poses, got 2"):
        fit_lbfgs(x[:2], y[:2])
    bad = y.copy()
    bad[4, 1] = np.nan
    with pytest.raises(InvalidInputError, match="targets of pose 4 are not finite"):
        fit_lbfgs(x, bad)
    # exact duplicates: the noise floor keeps the kernel matrix positive definite
    duplicated_x, duplicated_y = np.vstack([x, x[:3]]), np.vstack([y, y[:3]])
    gp = IcmGP.fit(duplicated_x, duplicated_y)
    assert gp.parameters.noise_variance >= NOISE_VARIANCE_FLOOR
    assert np.isfinite(gp.predict_mean(x[0])).all() and np.isfinite(gp.log_marginal_likelihood())


def test_task_covariance_is_positive_definite(rng: np.random.Generator) -> None:
    for _ in range(5):
        vector = rng.normal(size=4 + 1 + 36)
        covariance = IcmParameters.from_vector(vector, 4, 8).task_covariance
        assert np.linalg.eigvalsh(covariance).min() > 0


def test_fit_is_deterministic(rng: np.random.Generator) -> None:
    x, y = dataset(rng)
    first, second = IcmGP.fit(x, y), IcmGP.fit(x, y)
    np.testing.assert_array_equal(first.alpha, second.alpha)
