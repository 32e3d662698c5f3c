"""Cross-check of the numpy ICM GP (``respilot.gp.icm``, and the fused per-finger residual of
``respilot.residual.gp`` built on it) against the same model built in GPyTorch.

Our model: vec(Y) stacked task-major has covariance K_t kron K_sigma, K_sigma = K + sigma^2 I. GPyTorch's
``MultitaskKernel`` gives K_data kron K_task on point-major (interleaved) targets, i.e. the same Gaussian
up to a permutation of its coordinates when K_data = K_sigma: so the white noise is folded into the data
kernel (added on the diagonal when x1 and x2 are the same inputs). ``MultitaskGaussianLikelihood`` would
instead add sigma^2 I to the whole Kronecker product (a different model), so its noise is pinned at a
negligible value, and the log marginal likelihood is also taken from the noiseless prior's ``log_prob``.
Skipped unless the optional ``learning`` extra (torch, gpytorch) is installed.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from respilot.glove import DIGIT_SLICES, N_GLOVE_ANGLES
from respilot.gp import IcmGP, IcmParameters, angle_kernel
from respilot.gp.icm import NOISE_VARIANCE_FLOOR, log_marginal_likelihood
from respilot.residual.gp import FingerGP, GPResidual

torch = pytest.importorskip("torch")
gpytorch = pytest.importorskip("gpytorch")

N_POINTS, N_INPUTS, N_TASKS = 15, 4, 8
LIKELIHOOD_NOISE = 1e-13  # GPyTorch's global likelihood noise: needed by its API, negligible here
RTOL = 1e-6


@pytest.fixture(autouse=True)
def float64_single_thread() -> Iterator[None]:
    dtype, threads = torch.get_default_dtype(), torch.get_num_threads()
    torch.set_default_dtype(torch.float64)
    torch.set_num_threads(1)
    yield
    torch.set_default_dtype(dtype)
    torch.set_num_threads(threads)


class WrappedAngleNoiseKernel(gpytorch.kernels.Kernel):
    """k(x, x') = exp(-sum_i wrap(x_i - x'_i)^2 / (2 l_i^2)), plus ``noise`` on the diagonal when x1 == x2.

    ``raw_lengthscale`` is log l and ``raw_noise`` log(noise variance) (exp transforms), so autograd
    w.r.t. the raw parameters is the gradient w.r.t. those logs.
    """

    has_lengthscale = True

    def __init__(self, ard_num_dims: int) -> None:
        exp_positive = gpytorch.constraints.Positive(transform=torch.exp, inv_transform=torch.log)
        super().__init__(ard_num_dims=ard_num_dims, lengthscale_constraint=exp_positive)
        self.register_parameter("raw_noise", torch.nn.Parameter(torch.zeros(1)))
        self.register_constraint("raw_noise", gpytorch.constraints.Positive(transform=torch.exp, inv_transform=torch.log))

    @property
    def noise(self):
        return self.raw_noise_constraint.transform(self.raw_noise)

    def forward(self, x1, x2, diag: bool = False, **params):
        difference = x1.unsqueeze(-2) - x2.unsqueeze(-3)
        scaled = torch.atan2(torch.sin(difference), torch.cos(difference)) / self.lengthscale.unsqueeze(-2)
        covariance = torch.exp(-0.5 * scaled.pow(2).sum(-1))
        if x1.shape == x2.shape and torch.equal(x1, x2):
            covariance = covariance + self.noise * torch.eye(x1.shape[-2], dtype=covariance.dtype)
        return covariance.diagonal(dim1=-2, dim2=-1) if diag else covariance


class IcmExactGP(gpytorch.models.ExactGP):
    def __init__(self, train_x, train_y, likelihood) -> None:
        super().__init__(train_x, train_y, likelihood)
        self.mean_module = gpytorch.means.MultitaskMean(gpytorch.means.ZeroMean(), num_tasks=N_TASKS)
        self.covar_module = gpytorch.kernels.MultitaskKernel(
            WrappedAngleNoiseKernel(ard_num_dims=N_INPUTS), num_tasks=N_TASKS, rank=N_TASKS
        )

    def forward(self, x):
        return gpytorch.distributions.MultitaskMultivariateNormal(self.mean_module(x), self.covar_module(x))


def problem() -> tuple[np.ndarray, np.ndarray, IcmParameters, np.ndarray]:
    """Seeded data (angles over the whole circle, so the wrap matters), hyperparameters and test inputs."""
    rng = np.random.default_rng(20240607)
    x = rng.uniform(-np.pi, np.pi, size=(N_POINTS, N_INPUTS))
    features = np.c_[np.sin(x), np.cos(x)] @ rng.normal(scale=0.3, size=(2 * N_INPUTS, N_TASKS))
    y = features + rng.normal(scale=0.02, size=(N_POINTS, N_TASKS))
    lower = np.tril(rng.normal(scale=0.1, size=(N_TASKS, N_TASKS)), -1) + np.diag(rng.uniform(0.2, 0.6, N_TASKS))
    params = IcmParameters(np.array([0.6, 0.9, 1.3, 0.8]), 0.05, lower)
    x_new = rng.uniform(-np.pi, np.pi, size=(5, N_INPUTS))
    return x, y, params, x_new


def gpytorch_model(x: np.ndarray, y: np.ndarray, params: IcmParameters) -> tuple[IcmExactGP, object]:
    """Our model in GPyTorch: K_t = L L^T (IndexKernel covar_factor = L, var ~ 1e-31), K_sigma in the kernel."""
    likelihood = gpytorch.likelihoods.MultitaskGaussianLikelihood(
        num_tasks=N_TASKS, has_task_noise=False, noise_constraint=gpytorch.constraints.GreaterThan(1e-15)
    )
    likelihood.noise = LIKELIHOOD_NOISE
    likelihood.raw_noise.requires_grad_(False)
    model = IcmExactGP(torch.from_numpy(x), torch.from_numpy(y), likelihood)  # Y (n, T): point-major
    data = model.covar_module.data_covar_module
    data.lengthscale = torch.from_numpy(params.lengthscales_rad)
    data.raw_noise.data.fill_(np.log(params.noise_variance))
    task = model.covar_module.task_covar_module
    task.covar_factor.data.copy_(torch.from_numpy(params.task_cholesky))
    task.raw_var.data.fill_(-70.0)  # softplus(-70) ~ 4e-31: K_t = L L^T to rounding
    return model, likelihood


def relative(ours: np.ndarray | float, theirs: np.ndarray | float) -> float:
    return float(np.max(np.abs(np.asarray(ours) - np.asarray(theirs))) / np.max(np.abs(theirs)))


def our_gradient_point(model: IcmExactGP) -> IcmParameters:
    """The GPyTorch model's current hyperparameters as our IcmParameters."""
    data, task = model.covar_module.data_covar_module, model.covar_module.task_covar_module
    noise_std = np.sqrt(float(data.noise.item()) - NOISE_VARIANCE_FLOOR)
    task_covariance = task.covar_matrix.to_dense().detach().numpy()
    return IcmParameters(data.lengthscale.detach().numpy().ravel(), noise_std, np.linalg.cholesky(task_covariance))


def test_gpytorch_covariance_is_ours_permuted() -> None:
    x, y, params, _ = problem()
    model, _ = gpytorch_model(x, y, params)
    model.train()
    with torch.no_grad():
        covariance = model(torch.from_numpy(x)).covariance_matrix.numpy()
    k_sigma = model.covar_module.data_covar_module(torch.from_numpy(x)).to_dense().detach().numpy()
    expected_k_sigma = angle_kernel(x, x, params.lengthscales_rad) + params.noise_variance * np.eye(N_POINTS)
    np.testing.assert_allclose(k_sigma, expected_k_sigma, rtol=1e-12, atol=1e-15)
    # point-major GPyTorch index p * T + t  <->  task-major index t * n + p
    order = (np.arange(N_TASKS)[None, :] * N_POINTS + np.arange(N_POINTS)[:, None]).ravel()
    ours = np.kron(params.task_covariance, expected_k_sigma)[np.ix_(order, order)]
    assert relative(ours, covariance) < 1e-12


def test_log_marginal_likelihood_matches_gpytorch() -> None:
    x, y, params, _ = problem()
    ours, _ = log_marginal_likelihood(params.to_vector(), x, y)
    model, likelihood = gpytorch_model(x, y, params)
    model.train()
    train_x, train_y = torch.from_numpy(x), torch.from_numpy(y)
    with torch.no_grad():
        prior = model(train_x)
        from_prior = float(prior.log_prob(train_y))  # no likelihood noise at all
        mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
        from_mll = float(mll(prior, train_y)) * N_POINTS * N_TASKS  # GPyTorch divides by n T
    assert relative(ours, from_prior) < RTOL
    assert relative(ours, from_mll) < RTOL


def test_posterior_mean_matches_gpytorch() -> None:
    x, y, params, x_new = problem()
    ours = IcmGP(x, y, params)
    model, likelihood = gpytorch_model(x, y, params)
    model.eval()
    likelihood.eval()
    with torch.no_grad():
        theirs = model(torch.from_numpy(x_new)).mean.numpy()  # (m, T)
    batch = ours.predict_mean_batch(x_new)
    single = np.stack([ours.predict_mean(point) for point in x_new])
    assert theirs.shape == (len(x_new), N_TASKS)
    assert relative(batch, theirs) < RTOL
    assert relative(single, theirs) < RTOL
    np.testing.assert_allclose(batch, theirs, rtol=RTOL, atol=0)


def test_analytic_gradient_matches_autograd_along_a_gpytorch_adam_run() -> None:
    x, y, params, _ = problem()
    model, likelihood = gpytorch_model(x, y, params)
    model.train()
    likelihood.train()
    train_x, train_y = torch.from_numpy(x), torch.from_numpy(y)
    mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
    data, task = model.covar_module.data_covar_module, model.covar_module.task_covar_module
    optimizer = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=0.01)
    scale = N_POINTS * N_TASKS
    for step in range(8):
        optimizer.zero_grad()
        loss = -mll(model(train_x), train_y)
        loss.backward()
        point = our_gradient_point(model)
        value, gradient = log_marginal_likelihood(point.to_vector(), x, y)
        assert relative(value, -loss.item() * scale) < RTOL
        # autograd: d(-loss)/d log l and d(-loss)/d log(noise variance), times n T
        autograd_log_l = -data.raw_lengthscale.grad.numpy().ravel() * scale
        autograd_log_v = -float(data.raw_noise.grad.item()) * scale
        # ours is w.r.t. log sigma, with variance v = sigma^2 + floor: d/dlog sigma = d/dlog v * 2 sigma^2 / v
        autograd_log_sigma = autograd_log_v * 2 * point.noise_std**2 / point.noise_variance
        assert relative(gradient[:N_INPUTS], autograd_log_l) < RTOL, step
        assert relative(gradient[N_INPUTS], autograd_log_sigma) < RTOL, step
        if step == 0:  # covar_factor is still exactly our L: the task block is comparable too
            autograd_lower = -task.covar_factor.grad.numpy() * scale
            diagonal = np.diag_indices(N_TASKS)
            autograd_lower[diagonal] *= params.task_cholesky[diagonal]
            rows, cols = np.tril_indices(N_TASKS)
            assert relative(gradient[N_INPUTS + 1 :], autograd_lower[rows, cols]) < RTOL
        optimizer.step()
    # the run moved the hyperparameters and increased the likelihood
    assert not np.allclose(data.lengthscale.detach().numpy().ravel(), params.lengthscales_rad)
    final, _ = log_marginal_likelihood(our_gradient_point(model).to_vector(), x, y)
    start, _ = log_marginal_likelihood(params.to_vector(), x, y)
    assert final > start


def test_the_fused_finger_residual_matches_gpytorch() -> None:
    # The per-frame path of Res-GP (GPResidual: all fingers' means in one padded evaluation, read as V rows)
    # against GPyTorch's posterior mean of the same model, here as the thumb's residual (4 joints, T = 8).
    x, y, params, x_new = problem()
    residual = GPResidual({"thumb": FingerGP("thumb", x, y, params, 0.0, "lbfgs", 0.0)})
    model, likelihood = gpytorch_model(x, y, params)
    model.eval()
    likelihood.eval()
    with torch.no_grad():
        theirs = model(torch.from_numpy(x_new)).mean.numpy()  # (m, T)
    for point, expected in zip(x_new, theirs, strict=True):
        glove = np.zeros(N_GLOVE_ANGLES)
        glove[DIGIT_SLICES["thumb"]] = point
        rows = residual.predict(glove)
        assert rows.shape == (N_TASKS // 2, 2)
        assert relative(rows.reshape(-1), expected) < RTOL
