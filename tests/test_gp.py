"""The ICM GP core of Res-GP (kernel, representation, exact marginal likelihood, fitters, posterior) and the
per-finger GP residual built on it (``respilot.residual.gp``: FingerGP, GPResidual, fit_finger_gp), through the
calibration and the factory."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from respilot.calibration.fit import calibrate
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import load_pose_library
from respilot.config import GPConfig, GPFitOptions
from respilot.errors import CalibrationError, ConfigError, InvalidInputError
from respilot.factory import build_retargeter
from respilot.glove import DIGIT_SLICES, N_GLOVE_ANGLES
from respilot.gp import IcmGP, IcmParameters, angle_kernel, angles_from_rows, fit_adam, fit_lbfgs, rows_from_angles
from respilot.gp.icm import LENGTHSCALE_BOUNDS_RAD, NOISE_STD_BOUNDS, NOISE_VARIANCE_FLOOR, log_marginal_likelihood
from respilot.hands.robot import RobotHand
from respilot.residual.gp import FingerGP, GPResidual, fit_finger_gp
from respilot.retarget.learned import LearnedRetargeter
from respilot.retarget.residual import ResidualRetargeter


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


# ------------------------------------------------------------------------------ parameter bounds
def linear_in_two_of_four(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Targets linear in the first two inputs and independent of the last two: the likelihood wants the
    last two lengthscales at infinity and (noise-free data) the noise at zero, both outside the bounds."""
    x = rng.uniform(-0.5, 1.5, size=(14, 4))
    return x, np.c_[0.3 * x[:, 0], 0.2 * x[:, 1]]


@pytest.mark.parametrize("fitter", ["lbfgs", "adam"])
def test_bounded_fits_stay_in_the_bounds_and_unbounded_fits_leave_them(rng: np.random.Generator, fitter: str) -> None:
    x, y = linear_in_two_of_four(rng)
    if fitter == "lbfgs":
        bounded, bounded_value = fit_lbfgs(x, y, bounded=True)
        free, free_value = fit_lbfgs(x, y, bounded=False)
    else:
        bounded, bounded_value = fit_adam(x, y, epochs=300, learning_rate=0.05, bounded=True)
        free, free_value = fit_adam(x, y, epochs=300, learning_rate=0.05, bounded=False)
    low, high = LENGTHSCALE_BOUNDS_RAD
    assert (bounded.lengthscales_rad >= low * (1 - 1e-12)).all() and (bounded.lengthscales_rad <= high * (1 + 1e-12)).all()
    assert NOISE_STD_BOUNDS[0] * (1 - 1e-12) <= bounded.noise_std <= NOISE_STD_BOUNDS[1] * (1 + 1e-12)
    assert bounded.lengthscales_rad[2:] == pytest.approx(high)  # the bound binds on the irrelevant inputs
    assert free.lengthscales_rad[2:].min() > 5 * high  # without it they grow far beyond
    assert free_value > bounded_value + 10.0  # and the likelihood is higher


# ------------------------------------------------------------------- the residual of Res-GP: FingerGP
def finger_gp(finger: str, rng: np.random.Generator, n: int, rows: int, *, mean: bool = False) -> FingerGP:
    """A FingerGP with random data and hyperparameters (no fit needed for the algebra)."""
    t = 2 * rows
    x = rng.uniform(-np.pi, np.pi, size=(n, 4))
    y = rng.normal(scale=0.2, size=(n, t))
    lower = np.tril(rng.normal(scale=0.05, size=(t, t)), -1) + np.diag(rng.uniform(0.1, 0.4, t))
    parameters = IcmParameters(rng.uniform(0.4, 1.5, 4), 0.03, lower, rng.normal(scale=0.3, size=t) if mean else None)
    return FingerGP(finger, x, y, parameters, -12.5, "lbfgs", 0.25)


def glove_angles(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-np.pi, np.pi, size=N_GLOVE_ANGLES)


@pytest.mark.parametrize("uniform", [True, False])
def test_gp_residual_predicts_each_fingers_posterior_mean_as_rows(rng: np.random.Generator, uniform: bool) -> None:
    # fingers of different pose counts (padded), one with a constant mean, and (uniform=False) one with 3 joints
    models = {
        "thumb": finger_gp("thumb", rng, 12, 4),
        "index": finger_gp("index", rng, 7, 4, mean=True),
        "ring": finger_gp("ring", rng, 9, 4 if uniform else 3),
    }
    residual = GPResidual(models)
    assert residual.kind == "gp" and residual.fingers == ("thumb", "index", "ring")
    assert residual.rows_per_finger == (4, 4, 4 if uniform else 3)
    for _ in range(5):
        angles = glove_angles(rng)
        expected = {f: m.gp().predict_mean(angles[DIGIT_SLICES[f]]).reshape(-1, 2) for f, m in models.items()}
        rows = residual.predict(angles)
        assert rows.shape == (residual.n_rows, 2)
        np.testing.assert_allclose(rows, np.concatenate(list(expected.values())), rtol=0, atol=1e-12)
        parts = residual.finger_rows(rows)
        assert list(parts) == list(models)
        for finger, part in parts.items():
            np.testing.assert_allclose(part, expected[finger], rtol=0, atol=1e-12)
        # the kernel is wrapped: a digit turned by a full turn is the same input
        np.testing.assert_allclose(residual.predict(angles + 2 * np.pi), rows, rtol=0, atol=1e-12)
    # the other digits (middle, pinky) are not read
    angles = glove_angles(rng)
    moved = angles.copy()
    moved[DIGIT_SLICES["middle"]] += 0.7
    moved[DIGIT_SLICES["pinky"]] -= 0.4
    np.testing.assert_array_equal(residual.predict(moved), residual.predict(angles))


def test_finger_gp_json_round_trip_is_exact(rng: np.random.Generator) -> None:
    models = {"thumb": finger_gp("thumb", rng, 10, 4), "index": finger_gp("index", rng, 8, 4, mean=True)}
    residual = GPResidual(models)
    text = json.dumps(residual.to_json())  # what the calibration file stores
    restored = GPResidual.from_json(json.loads(text))
    assert restored.fingers == residual.fingers
    for finger, original in models.items():
        again = restored.models[finger]
        assert again.finger == finger and again.fitter == original.fitter
        assert again.log_marginal_likelihood == original.log_marginal_likelihood and again.fit_seconds == original.fit_seconds
        for name in ("inputs_rad", "targets"):
            np.testing.assert_array_equal(getattr(again, name), getattr(original, name))
        for name in ("lengthscales_rad", "task_cholesky"):
            np.testing.assert_array_equal(getattr(again.parameters, name), getattr(original.parameters, name))
        assert again.parameters.noise_std == original.parameters.noise_std
        if original.parameters.mean is None:
            assert again.parameters.mean is None
        else:
            np.testing.assert_array_equal(again.parameters.mean, original.parameters.mean)
        np.testing.assert_array_equal(again.gp().alpha, original.gp().alpha)
    for _ in range(5):
        angles = glove_angles(rng)
        np.testing.assert_array_equal(restored.predict(angles), residual.predict(angles))
    assert json.dumps(restored.to_json()) == text
    malformed = json.loads(text)
    del malformed["index"]["noise_std"]
    with pytest.raises(KeyError, match="noise_std"):
        GPResidual.from_json(malformed)


def test_gp_residual_rejects_what_it_cannot_read(rng: np.random.Generator) -> None:
    good = finger_gp("thumb", rng, 6, 4)
    odd = FingerGP("index", good.inputs_rad, good.targets[:, :7], dataclasses.replace(good.parameters), 0.0, "lbfgs", 0.0)
    with pytest.raises(InvalidInputError, match=r"a gp model's outputs must be pairs of V-row entries, got \{'index': 7\}"):
        GPResidual({"thumb": good, "index": odd})
    with pytest.raises(InvalidInputError, match=r"robot fingers \['palm'\] have no glove digit"):
        GPResidual({"palm": dataclasses.replace(good, finger="palm")})
    three = dataclasses.replace(
        good, inputs_rad=good.inputs_rad[:, :3], parameters=dataclasses.replace(good.parameters, lengthscales_rad=np.ones(3))
    )
    with pytest.raises(CalibrationError, match="read 3 angles per finger, a glove digit has 4"):
        GPResidual({"thumb": three})


@pytest.mark.parametrize("constant_mean", [False, True])
def test_fit_finger_gp_runs_the_configured_fitter(rng: np.random.Generator, constant_mean: bool) -> None:
    x, y = dataset(rng, n=10)
    lbfgs = fit_finger_gp("index", x, y, GPFitOptions(restarts=2, seed=4), constant_mean=constant_mean)
    expected, value = fit_lbfgs(x, y, constant_mean=constant_mean, restarts=2, seed=4)
    np.testing.assert_array_equal(lbfgs.parameters.to_vector(), expected.to_vector())
    assert lbfgs.log_marginal_likelihood == value and lbfgs.fitter == "lbfgs" and lbfgs.finger == "index"
    assert lbfgs.log_marginal_likelihood == pytest.approx(lbfgs.gp().log_marginal_likelihood(), rel=1e-9)
    np.testing.assert_array_equal(lbfgs.inputs_rad, x)
    np.testing.assert_array_equal(lbfgs.targets, y)
    assert (lbfgs.parameters.mean is not None) == constant_mean
    if constant_mean:
        assert lbfgs.parameters.mean.shape == (y.shape[1],)
    options = GPFitOptions(fitter="adam", adam_epochs=120, adam_learning_rate=0.02, bounded=False, seed=3)
    adam = fit_finger_gp("index", x, y, options, constant_mean=constant_mean)
    expected, value = fit_adam(x, y, constant_mean=constant_mean, learning_rate=0.02, epochs=120, seed=3, bounded=False)
    np.testing.assert_array_equal(adam.parameters.to_vector(), expected.to_vector())
    assert adam.log_marginal_likelihood == value and adam.fitter == "adam"
    # 120 Adam epochs from a random start do not reach the L-BFGS optimum: the fitters really differ
    assert adam.log_marginal_likelihood < lbfgs.log_marginal_likelihood


# ------------------------------------------------------------------- through a calibration and the factory
@pytest.fixture(scope="module")
def hand() -> RobotHand:
    return RobotHand.load("allegro_right")


@pytest.fixture(scope="module")
def calibration(hand: RobotHand) -> Calibration:
    library = load_pose_library(hand=hand)
    return calibrate(SyntheticOperator(seed=1).calibrate(library), hand, library, operator={"name": "gp-test"})


def test_the_calibration_fits_zero_mean_residuals_and_constant_mean_labels(hand: RobotHand, calibration: Calibration) -> None:
    assert calibration.direct is not None
    assert calibration.residual.fingers == calibration.direct.fingers == tuple(hand.fingers)
    for finger in calibration.residual.fingers:
        residual, direct = calibration.residual.models[finger], calibration.direct.models[finger]
        assert residual.parameters.mean is None and direct.parameters.mean is not None
        np.testing.assert_array_equal(residual.inputs_rad, direct.inputs_rad)
        # the residual targets are the labels minus the base rows
        m = len(residual.inputs_rad)
        labels = angles_from_rows(direct.targets.reshape(m, -1, 2))
        base = angles_from_rows((direct.targets - residual.targets).reshape(m, -1, 2))
        assert np.abs(labels - base).max() > 0.05  # the base does not reach every label
        np.testing.assert_allclose(np.linalg.norm((direct.targets - residual.targets).reshape(m, -1, 2), axis=-1), 1.0)


def test_the_direct_gp_baseline_through_the_factory_reproduces_the_calibration_labels(
    hand: RobotHand, calibration: Calibration
) -> None:
    retargeter = build_retargeter("gp", hand, calibration=calibration)
    assert isinstance(retargeter, LearnedRetargeter) and retargeter.name == "gp"
    assert retargeter.model is calibration.direct and retargeter.config == GPConfig()
    worst = 0.0
    for k, sample in enumerate(calibration.samples):
        q = retargeter.retarget(sample.frame(timestamp_s=0.01 * k)).q
        rows = calibration.direct.predict(sample.glove_angles_rad)
        np.testing.assert_array_equal(q, hand.clip(angles_from_rows(rows)))  # all four fingers are modelled
        for finger in sample.active_fingers:
            joints = hand.fingers[finger]
            worst = max(worst, float(np.abs(q[joints] - sample.robot_q_rad[joints]).max()))
    assert worst < 0.05, worst
    with pytest.raises(ConfigError, match="no GP baseline"):
        build_retargeter("gp", hand, calibration=dataclasses.replace(calibration, direct=None))
    with pytest.raises(ConfigError, match="preset nn is for method 'nn', not 'gp'"):
        build_retargeter("gp", hand, preset="nn", calibration=calibration)


def test_the_gp_residual_on_the_calibrated_base_gives_the_labels(hand: RobotHand, calibration: Calibration) -> None:
    retargeter = build_retargeter("resgp", hand, calibration=calibration)
    assert isinstance(retargeter, ResidualRetargeter) and retargeter.residual is calibration.residual
    worst = 0.0
    for sample, q_base in zip(calibration.samples, calibration.base_q_rad, strict=True):
        q = retargeter.compose(q_base, sample.glove_angles_rad)
        rows = calibration.residual.predict(sample.glove_angles_rad)
        expected = np.arctan2(np.sin(q_base) + rows[:, 1], np.cos(q_base) + rows[:, 0])  # Algorithm 2, line 5
        np.testing.assert_allclose(q, expected, rtol=0, atol=1e-15)
        for finger in sample.active_fingers:
            joints = hand.fingers[finger]
            worst = max(worst, float(np.abs(q[joints] - sample.robot_q_rad[joints]).max()))
    assert worst < 0.05, worst
