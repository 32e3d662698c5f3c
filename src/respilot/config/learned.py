"""Settings of the learned methods: the residual methods (Res-GP, Res-NN) and the direct baselines (GP, NN).

A residual method is a base retargeter plus a per-finger residual learnt from the calibration poses; its
settings name the base (any vector-matching or IK config, inline or by preset name in YAML), how the
calibration poses are labelled and how the residual is fitted. The calibration file embeds the Res-GP
settings it was made with, so the file alone restores the retargeter.
"""

from __future__ import annotations

from typing import Literal, Union

from respilot.config.baselines import IKConfig
from respilot.config.schema import Config, MethodConfig, NonNegativeFloat, NonNegativeInt, PositiveFloat, PositiveInt
from respilot.config.vector_matching import DexPilotConfig, HKVMConfig

__all__ = [
    "AnchorOptions",
    "BaseConfig",
    "GPConfig",
    "GPFitOptions",
    "NNConfig",
    "NNTraining",
    "ResGPConfig",
    "ResNNConfig",
    "ResidualMethodConfig",
]

BaseConfig = Union[HKVMConfig, DexPilotConfig, IKConfig]  # noqa: UP007 (msgspec needs a runtime union here)
"""The base retargeters a residual can be added to."""


class GPFitOptions(Config, frozen=True, kw_only=True):
    """How each finger's GP hyperparameters are fitted (paper eq. 4, Algorithm 3).

    Attributes:
        fitter: ``lbfgs`` (exact marginal likelihood, analytic gradient, multi-start; about a second per
            operator) or ``adam`` (the paper's: random start, Adam, fixed epochs).
        restarts: L-BFGS-B restarts besides the data-scaled start.
        adam_learning_rate, adam_epochs: the paper's Adam settings (0.01, 3000).
        bounded: keep lengthscales in [0.2, 20] rad and the noise std in [1e-4, 0.05] (respilot's fits);
            false fits without those bounds, as the paper does.
        seed: seeds the restarts / Adam's random initialisation.
    """

    fitter: Literal["lbfgs", "adam"] = "lbfgs"
    restarts: NonNegativeInt = 5
    adam_learning_rate: PositiveFloat = 0.01
    adam_epochs: PositiveInt = 3000
    bounded: bool = True
    seed: NonNegativeInt = 0


class AnchorOptions(Config, frozen=True, kw_only=True):
    """Keeping the base in the basin the calibration labelled (see :mod:`respilot.retarget.anchors`).

    Every ``every_frames`` frames, and whenever the calibration pose nearest to the operator's hand changes,
    the base is also solved from that pose's calibrated base configuration; the anchored solution is taken
    when its cost is at most ``(1 + tie_rel)`` times the warm-started one.

    Attributes:
        every_frames: frames between periodic checks.
        tie_rel: relative cost margin within which the calibrated basin is preferred.
    """

    every_frames: PositiveInt = 10
    tie_rel: NonNegativeFloat = 0.02


class ResidualMethodConfig(MethodConfig, frozen=True, kw_only=True):
    """What Res-GP and Res-NN share.

    Attributes:
        base: the base retargeter's settings.
        labels: how each calibration pose's base configuration is found: ``reached`` (the lowest-cost of
            a cold start and of the base run along minimum-jerk paths into the pose from an open hand and
            from a fist: what the operator's motion reaches) or ``cold`` (one cold start per pose, as the
            paper describes).
        anchors: keep the base in the calibrated basin near a calibration pose (None: off, as in the paper).
    """

    base: BaseConfig = HKVMConfig()
    labels: Literal["reached", "cold"] = "reached"
    anchors: AnchorOptions | None = AnchorOptions()


class ResGPConfig(ResidualMethodConfig, tag="resgp", frozen=True, kw_only=True):
    """Res-GP, the method: base + a per-finger residual ICM GP (presets ``resgp``, ``resgp_paper``, ``resgp_dexpilot``).

    Attributes:
        gp: how the GPs are fitted (the direct GP baseline of the same calibration uses the same settings).
    """

    gp: GPFitOptions = GPFitOptions()


class GPConfig(MethodConfig, tag="gp", frozen=True, kw_only=True):
    """The direct GP baseline: per finger, a constant-mean GP from digit angles to the robot finger's V rows.

    It is fitted with the calibration (``respilot calibrate``) and read from the calibration file.
    """


class NNTraining(Config, frozen=True, kw_only=True):
    """Network and training settings of the NN baselines (the paper's: 4 x 256 ReLU, AdamW, 5000 epochs).

    Attributes:
        epochs: full-batch AdamW steps.
        lr, lr_after, drop_epoch: the learning rate, stepped to ``lr_after`` from epoch ``drop_epoch`` on.
        hidden, layers: neurons per hidden layer, hidden layers.
        weight_decay: AdamW's decoupled weight decay (not given in the paper; torch's default).
        seed: each finger's torch seed derives from this and the finger's name.
    """

    epochs: PositiveInt = 5000
    lr: PositiveFloat = 1e-3
    lr_after: PositiveFloat = 1e-4
    drop_epoch: NonNegativeInt = 2000
    hidden: PositiveInt = 256
    layers: PositiveInt = 4
    weight_decay: NonNegativeFloat = 0.01
    seed: NonNegativeInt = 0


class NNConfig(MethodConfig, tag="nn", frozen=True, kw_only=True):
    """The direct NN baseline: per finger, an MLP from the digit's V rows to the robot finger's V rows."""

    network: NNTraining = NNTraining()


class ResNNConfig(ResidualMethodConfig, tag="resnn", frozen=True, kw_only=True):
    """Res-NN: the base plus a per-finger MLP residual on its V rows."""

    network: NNTraining = NNTraining()
