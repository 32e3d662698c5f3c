"""The neural-network residual of Res-NN (and the direct NN baseline): one MLP per finger, run in numpy.

Per finger f (paper section 5, baselines): a fully connected network 8 -> 256 -> 256 -> 256 -> 256 -> 2|f|
with a ReLU after each hidden layer; its input is V() of the operator's four digit angles flattened
([cos, sin] per angle), its output is read as |f| V rows. Networks are trained with torch
(:mod:`respilot.residual.nn_training`, the ``learning`` extra) and their weights exported here, so the
per-frame forward pass is five small matmuls per finger in numpy and torch stays out of the per-frame path.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.gp.representation import rows_from_angles
from respilot.io.atomic import write_atomic
from respilot.residual.model import ResidualModel, digit_index

__all__ = ["FingerNetwork", "NNResidual", "network_inputs"]


def network_inputs(digit_angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """(..., 4) digit angles -> (..., 8) network inputs: the V rows flattened [cos q1, sin q1, cos q2, ...]."""
    rows = rows_from_angles(digit_angles_rad)
    return rows.reshape(*rows.shape[:-2], -1)


class FingerNetwork:
    """One finger's trained MLP, evaluated in numpy in float32, as it was trained.

    The per-frame cost is streaming the weights (4 fingers x 200k parameters) through the cache, so
    float32 is about twice as fast as float64 here; outputs are returned as float64.

    Attributes:
        weights: per layer, the (in, out) weight matrix.
        biases: per layer, the (out,) bias.
    """

    def __init__(self, weights: list[NDArray[np.floating]], biases: list[NDArray[np.floating]]) -> None:
        if len(weights) != len(biases) or not weights:
            raise InvalidInputError("a finger network needs one bias per weight matrix and at least one layer")
        self.weights = [np.ascontiguousarray(w, dtype=np.float32) for w in weights]
        self.biases = [np.ascontiguousarray(b, dtype=np.float32) for b in biases]

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> FingerNetwork:
        """From a torch ``state_dict`` of a ``Sequential`` of Linear/ReLU layers (Linear layers in order)."""
        weights, biases = [], []
        for key in [k for k in state if k.endswith(".weight")]:
            weights.append(state[key].detach().cpu().numpy().T)
            biases.append(state[key.removesuffix(".weight") + ".bias"].detach().cpu().numpy())
        return cls(weights, biases)

    @property
    def n_outputs(self) -> int:
        return int(self.biases[-1].shape[0])

    def __call__(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """(..., 8) inputs -> (..., 2|f|) outputs."""
        h = np.asarray(x, dtype=np.float32)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = h @ w + b
            if i < last:
                np.maximum(h, 0.0, out=h)
        return h.astype(np.float64)


class NNResidual(ResidualModel):
    """Per-finger MLP outputs as V rows (a residual for Res-NN, the rows themselves for NN).

    Args:
        networks: per robot finger its trained network (fingers in output order).
    """

    kind = "nn"

    def __init__(self, networks: Mapping[str, FingerNetwork]) -> None:
        fingers = tuple(networks)
        super().__init__(fingers, tuple(networks[f].n_outputs for f in fingers))
        self.networks = dict(networks)
        self._digit_index = digit_index(fingers)

    def predict(self, glove_angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        inputs = network_inputs(np.asarray(glove_angles_rad, dtype=np.float64)[self._digit_index])  # (k, 8)
        return np.concatenate([self.networks[f](inputs[i]) for i, f in enumerate(self.fingers)]).reshape(-1, 2)

    def predict_batch(self, glove_angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, n_rows, 2) rows at (N, 20) glove angles."""
        angles = np.asarray(glove_angles_rad, dtype=np.float64)
        inputs = network_inputs(angles[:, self._digit_index])  # (N, k, 8)
        parts = [self.networks[f](inputs[:, i]).reshape(len(angles), -1, 2) for i, f in enumerate(self.fingers)]
        return np.concatenate(parts, axis=1)

    def save(self, path: str | Path) -> None:
        """Write the networks' weights as a .npz (atomically)."""
        arrays: dict[str, NDArray[np.floating]] = {}
        for finger, network in self.networks.items():
            for k, (w, b) in enumerate(zip(network.weights, network.biases, strict=True)):
                arrays[f"{finger}/{k}/weight"] = w
                arrays[f"{finger}/{k}/bias"] = b

        def write(file: object) -> None:
            np.savez(file, fingers=np.array(self.fingers), **arrays)  # type: ignore[arg-type]

        write_atomic(Path(path), write)

    @classmethod
    def load(cls, path: str | Path) -> NNResidual:
        """Read networks written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as archive:
            networks = {}
            for finger in (str(f) for f in archive["fingers"]):
                layers = sorted({int(key.split("/")[1]) for key in archive.files if key.startswith(f"{finger}/")})
                networks[finger] = FingerNetwork(
                    [archive[f"{finger}/{k}/weight"] for k in layers], [archive[f"{finger}/{k}/bias"] for k in layers]
                )
        return cls(networks)
