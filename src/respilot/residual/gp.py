"""The Gaussian-process residual of Res-GP (and the direct GP baseline): one exact ICM GP per finger.

Per finger f (paper section 3.2): inputs are the operator's four digit angles at the calibration poses,
targets the finger's V rows flattened ([cos q1, sin q1, cos q2, ...]): the residuals
``V(q_r[f]) - V(q_o*[f])`` for Res-GP (zero mean), the labels ``V(q_r[f])`` for the direct GP (a constant
mean). :class:`FingerGP` is one fitted finger with its data (so a file restores it exactly, nothing is
refitted); :class:`GPResidual` evaluates all fingers' posterior means in one fused step. The per-frame
cost is numpy call overhead, not arithmetic (n <= 24 poses), so the fingers are stacked: inputs, inverse
lengthscales and cached alphas zero-padded to common sizes (padded poses have zero alpha, padded inputs
zero inverse lengthscale), and one set of array operations serves all fingers.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.config.learned import GPFitOptions
from respilot.errors import CalibrationError
from respilot.gp.icm import IcmGP, IcmParameters, fit_adam, fit_lbfgs
from respilot.residual.model import ResidualModel, digit_index

__all__ = ["FingerGP", "GPResidual", "fit_finger_gp"]

_TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class FingerGP:
    """One finger's fitted GP: its training data, hyperparameters and how they were found.

    Attributes:
        finger: robot finger (it reads the glove digit of the same name).
        inputs_rad: (m, d) the operator's digit angles at the finger's calibration poses.
        targets: (m, T) flattened V rows (residuals for Res-GP, labels for the direct GP).
        parameters: fitted hyperparameters (``mean`` set for the direct GP's constant mean).
        log_marginal_likelihood: at ``parameters`` [nats].
        fitter: ``lbfgs`` or ``adam``.
        fit_seconds: wall time of the fit [s].
    """

    finger: str
    inputs_rad: NDArray[np.float64]
    targets: NDArray[np.float64]
    parameters: IcmParameters
    log_marginal_likelihood: float
    fitter: str
    fit_seconds: float

    def gp(self) -> IcmGP:
        """The GP with its posterior cached."""
        return IcmGP(self.inputs_rad, self.targets, self.parameters)

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready mapping; floats keep full precision, so :meth:`from_json` restores it exactly."""
        p = self.parameters
        return {
            "inputs_rad": self.inputs_rad.tolist(),
            "targets": self.targets.tolist(),
            "lengthscales_rad": p.lengthscales_rad.tolist(),
            "noise_std": p.noise_std,
            "task_cholesky": p.task_cholesky.tolist(),
            "mean": None if p.mean is None else p.mean.tolist(),
            "log_marginal_likelihood": self.log_marginal_likelihood,
            "fitter": self.fitter,
            "fit_seconds": self.fit_seconds,
        }

    @classmethod
    def from_json(cls, finger: str, raw: Mapping[str, Any]) -> FingerGP:
        """The inverse of :meth:`to_json` (KeyError, TypeError or ValueError on a malformed mapping)."""
        parameters = IcmParameters(
            lengthscales_rad=np.asarray(raw["lengthscales_rad"], dtype=np.float64),
            noise_std=float(raw["noise_std"]),
            task_cholesky=np.asarray(raw["task_cholesky"], dtype=np.float64),
            mean=None if raw["mean"] is None else np.asarray(raw["mean"], dtype=np.float64),
        )
        return cls(
            finger=finger,
            inputs_rad=np.asarray(raw["inputs_rad"], dtype=np.float64),
            targets=np.asarray(raw["targets"], dtype=np.float64),
            parameters=parameters,
            log_marginal_likelihood=float(raw["log_marginal_likelihood"]),
            fitter=str(raw["fitter"]),
            fit_seconds=float(raw["fit_seconds"]),
        )


def fit_finger_gp(
    finger: str, inputs_rad: NDArray[np.float64], targets: NDArray[np.float64], options: GPFitOptions, *, constant_mean: bool
) -> FingerGP:
    """Fit one finger's GP hyperparameters by the configured fitter (``lbfgs`` fast default, ``adam`` the paper's)."""
    start = time.perf_counter()
    if options.fitter == "lbfgs":
        parameters, value = fit_lbfgs(
            inputs_rad,
            targets,
            constant_mean=constant_mean,
            restarts=options.restarts,
            seed=options.seed,
            bounded=options.bounded,
        )
    else:
        parameters, value = fit_adam(
            inputs_rad,
            targets,
            constant_mean=constant_mean,
            learning_rate=options.adam_learning_rate,
            epochs=options.adam_epochs,
            seed=options.seed,
            bounded=options.bounded,
        )
    return FingerGP(
        finger,
        np.asarray(inputs_rad, dtype=np.float64),
        np.asarray(targets),
        parameters,
        value,
        options.fitter,
        time.perf_counter() - start,
    )


class GPResidual(ResidualModel):
    """The posterior means of one GP per finger, as V rows.

    Args:
        models: per robot finger its fitted GP (fingers in output order).
    """

    kind = "gp"

    def __init__(self, models: Mapping[str, FingerGP]) -> None:
        fingers = tuple(models)
        gps = [models[f].gp() for f in fingers]
        outputs = [gp.alpha.shape[1] for gp in gps]
        super().__init__(fingers, tuple(outputs))
        self.models = dict(models)
        k = len(gps)
        n = max(gp.inputs.shape[0] for gp in gps)
        d = max(gp.inputs.shape[1] for gp in gps)
        t = max(outputs)
        self._inputs = np.zeros((k, n, d))
        self._inverse_lengthscales = np.zeros((k, 1, d))
        self._alpha = np.zeros((k, n, t))
        self._mean = np.zeros((k, t))
        self._outputs = outputs
        for i, gp in enumerate(gps):
            m, di = gp.inputs.shape
            self._inputs[i, :m, :di] = gp.inputs
            self._inverse_lengthscales[i, 0, :di] = 1.0 / gp.parameters.lengthscales_rad
            self._alpha[i, :m, : outputs[i]] = gp.alpha
            if gp.parameters.mean is not None:
                self._mean[i, : outputs[i]] = gp.parameters.mean
        self._digit_index = digit_index(fingers)
        if self._digit_index.shape[1] != d:
            raise CalibrationError(f"the GPs read {d} angles per finger, a glove digit has {self._digit_index.shape[1]}")
        self._uniform = all(o == t for o in outputs)

    def means(self, glove_angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """(fingers, T) posterior means at the (20,) glove angles (entries beyond a finger's T are zero)."""
        x = glove_angles_rad[self._digit_index]  # (k, d)
        difference = x[:, None, :] - self._inputs
        # wrap into [-pi, pi): only the square enters the kernel
        difference = np.remainder(difference + np.pi, _TWO_PI) - np.pi
        difference *= self._inverse_lengthscales
        row = np.exp(-0.5 * np.einsum("knd,knd->kn", difference, difference))
        return np.einsum("kn,knt->kt", row, self._alpha) + self._mean

    def predict(self, glove_angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        means = self.means(glove_angles_rad)
        if self._uniform:
            return means.reshape(-1, 2)
        return np.concatenate([means[i, :t] for i, t in enumerate(self._outputs)]).reshape(-1, 2)

    def to_json(self) -> dict[str, Any]:
        """{finger: :meth:`FingerGP.to_json`}."""
        return {finger: model.to_json() for finger, model in self.models.items()}

    @classmethod
    def from_json(cls, raw: Mapping[str, Any]) -> GPResidual:
        return cls({finger: FingerGP.from_json(finger, model) for finger, model in raw.items()})
