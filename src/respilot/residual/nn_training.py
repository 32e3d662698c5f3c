"""Training the NN residuals with torch (the ``learning`` extra): the paper's schedule, all fingers at once.

As in the paper: full batch on each finger's calibration poses, AdamW lr 1e-3 stepped to 1e-4 after epoch
2000, 5000 epochs, loss = minus the mean cosine similarity between the prediction rows (the network
output, or the base rows plus the output for Res-NN) and the label rows V(q_r[f]). Torch is imported
only here and only when training; the trained weights become numpy :class:`~respilot.residual.nn.FingerNetwork`s.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.config.learned import NNTraining
from respilot.errors import ConfigError, InvalidInputError
from respilot.residual.nn import FingerNetwork, NNResidual, network_inputs

__all__ = ["TORCH_MISSING", "FingerTraining", "finger_seed", "train_finger_network", "train_finger_networks", "train_residual"]

TORCH_MISSING = "the NN baselines need torch: pip install 'respilot[learning]'"


def _torch() -> ModuleType:
    """The torch module, or a ConfigError saying how to install it."""
    try:
        import torch
    except ImportError:
        raise ConfigError(TORCH_MISSING) from None
    return torch


def finger_seed(seed: int, finger: str) -> int:
    """The torch seed of one finger's network: fixed by the config seed and the finger's name."""
    return int(np.random.SeedSequence([seed, zlib.crc32(finger.encode())]).generate_state(1)[0])


@dataclass(frozen=True)
class FingerTraining:
    """How one finger's network was trained.

    Attributes:
        final_loss: the loss of the final weights on the training set (-1 is perfect).
        seconds: wall time of the training [s] (of all fingers trained together with this one).
        epochs: training steps taken.
        n_poses: training set size.
        seed: the torch seed used.
    """

    final_loss: float
    seconds: float
    epochs: int
    n_poses: int
    seed: int


def _build_network(torch: ModuleType, n_in: int, n_out: int, config: NNTraining) -> Any:
    nn = torch.nn
    layers: list[Any] = []
    width = n_in
    for _ in range(config.layers):
        layers += [nn.Linear(width, config.hidden), nn.ReLU()]
        width = config.hidden
    layers.append(nn.Linear(width, n_out))
    return nn.Sequential(*layers)


def train_finger_network(
    inputs_rad: NDArray[np.float64],
    targets_rows: NDArray[np.float64],
    base_rows: NDArray[np.float64] | None,
    config: NNTraining,
    *,
    seed: int | None = None,
) -> tuple[dict[str, Any], float, float]:
    """Train one finger's network.

    Args:
        inputs_rad: (m, 4) the operator's digit angles at the calibration poses.
        targets_rows: (m, 2|f|) the label rows V(q_r[f]) flattened (``FingerDataset.label_targets``).
        base_rows: None for NN; for Res-NN (m, 2|f|) the HKVM base rows V(q_o*[f]) flattened, which the
            network's output is added to (``label_targets - residual_targets``).
        config: network and training settings.
        seed: the torch seed (default ``config.seed``).

    Returns:
        ``(state, final_loss, seconds)``: the network's ``state_dict`` (float32 tensors), the loss of the
        final weights on the training set and the training wall time [s].
    """
    return train_finger_networks([(inputs_rad, targets_rows, base_rows, config.seed if seed is None else seed)], config)[0]


def train_finger_networks(
    jobs: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None, int]],
    config: NNTraining,
) -> list[tuple[dict[str, Any], float, float]]:
    """Train several fingers' networks at once, each exactly as :func:`train_finger_network` would.

    ``jobs``: per finger ``(inputs_rad, targets_rows, base_rows, seed)``. Each network is initialised
    from its own seed as alone; networks of the same shape are then stacked and trained in one batched
    graph (block-diagonal: a finger's loss depends only on its own weights, the loss is the sum of the
    fingers' mean losses, and AdamW is elementwise, so every finger takes the same steps it would take
    alone, up to float rounding). That is one optimiser step per epoch for all fingers instead of one
    per finger: about 3x faster for the Allegro's four. The returned seconds are the group's wall time.
    """
    torch = _torch()
    checked = []
    for inputs_rad, targets_rows, base_rows, seed in jobs:
        x_np = np.asarray(inputs_rad, dtype=np.float64)
        y_np = np.asarray(targets_rows, dtype=np.float64)
        if x_np.ndim != 2 or y_np.ndim != 2 or x_np.shape[0] != y_np.shape[0] or y_np.shape[1] % 2 or x_np.shape[0] == 0:
            raise InvalidInputError(f"expected (m, d) inputs and (m, 2|f|) targets with m > 0, got {x_np.shape} and {y_np.shape}")
        if base_rows is not None and np.shape(base_rows) != y_np.shape:
            raise InvalidInputError(f"base rows must have the targets' shape {y_np.shape}, got {np.shape(base_rows)}")
        checked.append((network_inputs(x_np), y_np, None if base_rows is None else np.asarray(base_rows, dtype=np.float64), seed))
    groups: dict[tuple[int, int, bool], list[int]] = {}
    for k, (x, y, base, _) in enumerate(checked):
        groups.setdefault((x.shape[1], y.shape[1], base is not None), []).append(k)
    results: list[tuple[dict[str, Any], float, float]] = [({}, 0.0, 0.0)] * len(checked)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    # Near a perfect fit the gradients and Adam's moments underflow into denormals, which the CPU handles
    # an order of magnitude slower: flushing them to zero halves the 5000-epoch training time.
    flushing = torch.set_flush_denormal(True)
    try:
        for members in groups.values():
            start = time.perf_counter()
            trained = _train_group(torch, [checked[k] for k in members], config)
            seconds = time.perf_counter() - start
            for k, (state, loss) in zip(members, trained, strict=True):
                results[k] = (state, loss, seconds)
    finally:
        torch.set_num_threads(threads)
        if flushing:  # torch cannot report the previous mode; off is its (and the CPU's) default
            torch.set_flush_denormal(False)
    return results


def _train_group(torch: ModuleType, members: list[Any], config: NNTraining) -> list[tuple[dict[str, Any], float]]:
    """Train networks of one shape in one batched graph; returns per member (state_dict, final loss)."""
    g = len(members)
    m_max = max(x.shape[0] for x, *_ in members)
    n_in, n_out = members[0][0].shape[1], members[0][1].shape[1]
    x = np.zeros((g, m_max, n_in))
    labels = np.tile(np.array([1.0, 0.0]), (g, m_max, n_out // 2, 1))  # padding rows: masked out below
    base = np.zeros_like(labels)
    mask = np.zeros((g, m_max))
    initial = []
    with torch.random.fork_rng(devices=[]):  # the caller's torch RNG state is left as it was
        for k, (xk, yk, bk, seed) in enumerate(members):
            m = xk.shape[0]
            x[k, :m], labels[k, :m], mask[k, :m] = xk, yk.reshape(m, -1, 2), 1.0
            if bk is not None:
                base[k, :m] = bk.reshape(m, -1, 2)
            torch.manual_seed(seed)
            initial.append(_build_network(torch, n_in, n_out, config))
    linear = [i for i, layer in enumerate(initial[0]) if isinstance(layer, torch.nn.Linear)]
    # Per layer a (g, in, out) weight and a (g, 1, out) bias, stacked from the separately seeded networks.
    weights = [torch.stack([net[i].weight.detach().T for net in initial]).contiguous().requires_grad_() for i in linear]
    biases = [torch.stack([net[i].bias.detach()[None] for net in initial]).contiguous().requires_grad_() for i in linear]
    xt = torch.tensor(x, dtype=torch.float32)
    lt = torch.tensor(labels, dtype=torch.float32)
    bt = torch.tensor(base, dtype=torch.float32)
    mt = torch.tensor(mask, dtype=torch.float32)
    counts = mt.sum(dim=1)
    residual = members[0][2] is not None
    # fused: the same AdamW update in one kernel, ~3x faster per step than the default here (torch >= 2.4)
    optimiser = torch.optim.AdamW([*weights, *biases], lr=config.lr, weight_decay=config.weight_decay, fused=True)

    def losses() -> Any:
        h = xt
        for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
            h = torch.baddbmm(b, h, w)
            if i < len(weights) - 1:
                h = torch.relu(h)
        rows = h.reshape(g, m_max, -1, 2)
        if residual:
            rows = rows + bt
        similarity = torch.nn.functional.cosine_similarity(rows, lt, dim=-1).mean(dim=-1)  # (g, m) per pose
        return -(similarity * mt).sum(dim=1) / counts  # per network: its own mean over its own poses

    for epoch in range(config.epochs):
        if epoch == config.drop_epoch:
            for group in optimiser.param_groups:
                group["lr"] = config.lr_after
        optimiser.zero_grad(set_to_none=True)
        losses().sum().backward()
        optimiser.step()
    with torch.no_grad():
        final = losses()
    out = []
    for k in range(g):
        state = {}
        for layer, w, b in zip(linear, weights, biases, strict=True):
            state[f"{layer}.weight"] = w[k].detach().T.clone()
            state[f"{layer}.bias"] = b[k, 0].detach().clone()
        out.append((state, float(final[k])))
    return out


def train_residual(
    datasets: dict[str, tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]], config: NNTraining
) -> tuple[NNResidual, dict[str, FingerTraining]]:
    """Train one network per finger and return them as a residual model, with how each was trained.

    Args:
        datasets: per finger ``(inputs_rad (m, 4), label_rows (m, 2|f|), base_rows (m, 2|f|) or None)``;
            base rows make it a residual (Res-NN), None a direct map (NN).
        config: network and training settings.
    """
    jobs = [(x, y, base, finger_seed(config.seed, finger)) for finger, (x, y, base) in datasets.items()]
    trained = train_finger_networks(jobs, config)  # all fingers in one batched graph
    networks, training = {}, {}
    for (finger, (x, _, _)), (state, loss, seconds), job in zip(datasets.items(), trained, jobs, strict=True):
        networks[finger] = FingerNetwork.from_state(state)
        training[finger] = FingerTraining(loss, seconds, config.epochs, int(np.shape(x)[0]), job[3])
    return NNResidual(networks), training
