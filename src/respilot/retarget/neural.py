"""The NN and Res-NN baselines of the paper (section 5, baselines): one MLP per robot finger.

    NN:      q_d[f] = a( N_f(V(q_h[f])) )
    Res-NN:  q_d[f] = a( V(q_o*[f]) + N_f(V(q_h[f])) ),   both clipped to the joint limits

N_f is a fully connected network 8 -> 256 -> 256 -> 256 -> 256 -> 2|f| with a ReLU after each hidden layer;
its input is V() of the operator's four digit angles flattened ([cos, sin] per angle, so 8 numbers), its
output is read as |f| V rows, and a() is the per-row atan2. q_o* is HKVM's output (warm-started at run
time). Training, as in the paper: full batch on the finger's calibration poses, AdamW lr 1e-3 stepped to
1e-4 after epoch 2000, 5000 epochs, loss = minus the mean cosine similarity between the prediction rows
(the network output, or V(base) + output for Res-NN) and the label rows V(q_r[f]). The Res-NN base rows
of the training set are the cold-start HKVM outputs the Res-GP dataset uses
(:func:`respilot.calibration.dataset.build_datasets`).

The networks are trained once, when the retargeter is built (torch is needed then: the ``learning``
extra), and their weights exported to numpy: the per-frame forward pass is five small matmuls per
finger in numpy, so torch stays out of the per-frame path.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, fields, replace
from types import ModuleType
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.dataset import FingerDataset, build_datasets
from respilot.calibration.model import Calibration
from respilot.errors import ConfigError, InvalidInputError
from respilot.frames import HandFrame
from respilot.glove import DIGIT_SLICES
from respilot.gp.representation import angles_from_rows, rows_from_angles
from respilot.hands.robot import RobotHand
from respilot.retarget.base import Retargeter, RetargetResult, Status, glove_angles_of
from respilot.retarget.hkvm import HKVMConfig, HKVMRetargeter
from respilot.retarget.presets import PresetConfig, check_keys, preset_body

__all__ = [
    "FingerNetwork",
    "FingerTraining",
    "NNConfig",
    "NNRetargeter",
    "ResNNRetargeter",
    "finger_seed",
    "train_finger_network",
    "train_finger_networks",
]

TORCH_MISSING = "the NN baselines need torch: pip install 'respilot[learning]'"
METHODS = ("nn", "resnn")


def _torch() -> ModuleType:
    """The torch module, or a ConfigError saying how to install it."""
    try:
        import torch
    except ImportError:
        raise ConfigError(TORCH_MISSING) from None
    return torch


@dataclass(frozen=True)
class NNConfig(PresetConfig):
    """Network and training settings of the NN / Res-NN baselines (shipped preset ``nn``: the paper's).

    Attributes:
        epochs: full-batch training steps (the paper: 5000). Lower it for a quick demo.
        lr: AdamW learning rate up to ``drop_epoch``.
        lr_after: learning rate from epoch ``drop_epoch`` on (epochs counted from 0).
        drop_epoch: the epoch at which the rate steps to ``lr_after`` (the paper: 2000).
        hidden: width of each hidden layer.
        layers: number of hidden layers (each followed by a ReLU).
        weight_decay: AdamW's decoupled weight decay (the paper does not say; torch's default 0.01).
        seed: seeds each finger's initialisation (see :func:`finger_seed`).
    """

    PRESET: ClassVar[str] = "nn"

    epochs: int = 5000
    lr: float = 1e-3
    lr_after: float = 1e-4
    drop_epoch: int = 2000
    hidden: int = 256
    layers: int = 4
    weight_decay: float = 0.01
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("epochs", "hidden", "layers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"NN {name} must be a positive integer, got {value!r}")
        if isinstance(self.drop_epoch, bool) or not isinstance(self.drop_epoch, int) or self.drop_epoch < 0:
            raise ConfigError(f"NN drop_epoch must be an integer >= 0, got {self.drop_epoch!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"NN seed must be an integer >= 0, got {self.seed!r}")
        for name in ("lr", "lr_after"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"NN {name} must be positive, got {value!r}")
        if not (np.isfinite(self.weight_decay) and self.weight_decay >= 0):
            raise ConfigError(f"NN weight_decay must be >= 0, got {self.weight_decay!r}")

    @classmethod
    def from_dict(cls, raw: dict[str, Any], *, source: str = "<dict>") -> NNConfig:
        raw = preset_body(raw, METHODS, source)
        check_keys(raw, {f.name for f in fields(cls)}, source)
        kwargs: dict[str, Any] = {}
        try:
            for key in ("epochs", "drop_epoch", "hidden", "layers", "seed"):
                if key in raw:
                    value = raw[key]
                    if isinstance(value, bool) or not isinstance(value, int):
                        raise ConfigError(f"{source}: {key} must be an integer, got {value!r}")
                    kwargs[key] = value
            for key in ("lr", "lr_after", "weight_decay"):
                if key in raw:
                    kwargs[key] = float(raw[key])
        except (TypeError, ValueError) as error:
            if isinstance(error, ConfigError):
                raise
            raise ConfigError(f"{source}: malformed NN preset: {error}") from None
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        """The preset form of this config (``from_dict(to_dict())`` gives it back)."""
        return {"method": "nn", **{f.name: getattr(self, f.name) for f in fields(self)}}

    def with_(self, **changes: Any) -> NNConfig:
        """A copy with some fields changed (``config.with_(epochs=300)`` for a quick demo)."""
        return replace(self, **changes)


def finger_seed(seed: int, finger: str) -> int:
    """The torch seed of one finger's network: fixed by the config seed and the finger's name."""
    return int(np.random.SeedSequence([seed, zlib.crc32(finger.encode())]).generate_state(1)[0])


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
    def from_state(cls, state: dict[str, Any]) -> FingerNetwork:
        """From a torch ``state_dict`` of the :func:`train_finger_network` network (Linear layers in order)."""
        weights, biases = [], []
        keys = [k for k in state if k.endswith(".weight")]
        for key in keys:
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


def _build_network(torch: ModuleType, n_in: int, n_out: int, config: NNConfig) -> Any:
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
    config: NNConfig,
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
    config: NNConfig,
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


def _train_group(torch: ModuleType, members: list[Any], config: NNConfig) -> list[tuple[dict[str, Any], float]]:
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


class _NeuralRetargeter(Retargeter):
    """What NN and Res-NN share: the per-finger networks, trained at construction."""

    needs_glove_angles = True
    residual: ClassVar[bool]

    def __init__(self, hand: RobotHand, calibration: Calibration, config: NNConfig | None = None) -> None:
        super().__init__(hand)
        calibration.check_hand(hand)
        self.calibration = calibration
        self.config = config if config is not None else NNConfig.from_preset("nn")
        self.hkvm_config = HKVMConfig.from_dict(calibration.hkvm, source="calibration hkvm")
        self.datasets: dict[str, FingerDataset] = build_datasets(calibration.samples, HKVMRetargeter(hand, self.hkvm_config))
        self.networks: dict[str, FingerNetwork] = {}
        self.training: dict[str, FingerTraining] = {}
        """Per finger: final training loss, training time, ... (see :class:`FingerTraining`)."""
        jobs = [
            (
                data.inputs_rad,
                data.label_targets,
                data.label_targets - data.residual_targets if self.residual else None,
                finger_seed(self.config.seed, finger),
            )
            for finger, data in self.datasets.items()
        ]
        trained = train_finger_networks(jobs, self.config)  # all fingers in one batched graph
        for (finger, data), (state, loss, seconds), job in zip(self.datasets.items(), trained, jobs, strict=True):
            self.networks[finger] = FingerNetwork.from_state(state)
            self.training[finger] = FingerTraining(loss, seconds, self.config.epochs, len(data.pose_ids), job[3])
        self.fingers = tuple(self.networks)
        self.joint_slices = tuple(hand.finger_slice(f) for f in self.fingers)
        self.digit_slices = tuple(DIGIT_SLICES[f] for f in self.fingers)
        self._rest = hand.clip(np.zeros(hand.n_joints))
        self._q_previous = self._rest.copy()

    def network_rows(self, glove_angles_rad: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        """Per finger, the network output at the (..., 20) glove angles as (..., |f|, 2) rows."""
        angles = np.asarray(glove_angles_rad, dtype=np.float64)
        out = []
        for finger, digit in zip(self.fingers, self.digit_slices, strict=True):
            y = self.networks[finger](network_inputs(angles[..., digit]))
            out.append(y.reshape(*y.shape[:-1], -1, 2))
        return out

    def _finish(self, q: NDArray[np.float64], status: Status, message: str) -> tuple[NDArray[np.float64], Status, str]:
        if not np.isfinite(q).all():
            q, status, message = self._q_previous, Status.HELD, f"{self.name} network returned a non-finite configuration"
        q = self.hand.clip(q)
        self._q_previous = q
        return q, status, message


class NNRetargeter(_NeuralRetargeter):
    """The NN baseline: per finger, an MLP from the digit's V rows straight to the finger's V rows."""

    name = "nn"
    residual = False

    def reset(self) -> None:
        self._q_previous = self._rest.copy()

    def configuration(self, glove_angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """q_d (not clipped) at (..., 20) glove angles; joints outside every finger stay at rest."""
        angles = np.asarray(glove_angles_rad, dtype=np.float64)
        q = np.broadcast_to(self._rest, (*angles.shape[:-1], self.hand.n_joints)).copy()
        for joints, rows in zip(self.joint_slices, self.network_rows(angles), strict=True):
            q[..., joints] = angles_from_rows(rows)
        return q

    def retarget(self, frame: HandFrame) -> RetargetResult:
        start = time.perf_counter()
        q, status, message = self._finish(self.configuration(glove_angles_of(frame)), Status.CONVERGED, "")
        return RetargetResult(q, status, float("nan"), 0, (time.perf_counter() - start) * 1e3, message)


class ResNNRetargeter(_NeuralRetargeter):
    """The Res-NN baseline: HKVM (warm-started) plus a per-finger MLP residual on its V rows."""

    name = "resnn"
    residual = True

    def __init__(self, hand: RobotHand, calibration: Calibration, config: NNConfig | None = None) -> None:
        super().__init__(hand, calibration, config)
        self.hkvm = HKVMRetargeter(hand, self.hkvm_config)
        self._q_previous = self.hkvm.previous_q

    def reset(self) -> None:
        self.hkvm.reset()
        self._q_previous = self.hkvm.previous_q

    def residual_configuration(self, q_base: NDArray[np.float64], glove_angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """q_d (not clipped) from base configurations (..., n) and glove angles (..., 20)."""
        q = np.array(q_base, dtype=np.float64)
        for joints, rows in zip(self.joint_slices, self.network_rows(glove_angles_rad), strict=True):
            q[..., joints] = angles_from_rows(rows_from_angles(q[..., joints]) + rows)
        return q

    def retarget(self, frame: HandFrame) -> RetargetResult:
        start = time.perf_counter()
        angles = glove_angles_of(frame)
        base = self.hkvm.retarget(frame)
        q, status, message = self._finish(self.residual_configuration(base.q, angles), base.status, base.message)
        return RetargetResult(q, status, base.cost, base.n_evals, (time.perf_counter() - start) * 1e3, message)
