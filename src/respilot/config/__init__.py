"""Declarative settings: one strict schema per method, shipped presets, and the loader every reader uses.

In the data path this is the configuration of each stage, not a stage: the factory
(:mod:`respilot.factory`) builds retargeters from these structs; presets are YAML files in ``presets/``.
"""

from respilot.config.baselines import IKConfig, IKNewtonOptions, JointConfig, JointFingerMap
from respilot.config.learned import (
    AnchorOptions,
    BaseConfig,
    GPConfig,
    GPFitOptions,
    NNConfig,
    NNTraining,
    ResGPConfig,
    ResidualMethodConfig,
    ResNNConfig,
)
from respilot.config.load import (
    METHODS,
    AnyMethodConfig,
    config_to_dict,
    convert_config,
    load_config,
    load_preset_dict,
    method_of,
    preset_names,
    validated,
)
from respilot.config.schema import ColdStart, Config, HumanHandSize, MethodConfig, NewtonOptions, SlsqpOptions
from respilot.config.vector_matching import DEXPILOT_VECTORS, DexPilotConfig, HKVMConfig, VectorMatchingConfig

__all__ = [
    "DEXPILOT_VECTORS",
    "METHODS",
    "AnchorOptions",
    "AnyMethodConfig",
    "BaseConfig",
    "ColdStart",
    "Config",
    "DexPilotConfig",
    "GPConfig",
    "GPFitOptions",
    "HKVMConfig",
    "HumanHandSize",
    "IKConfig",
    "IKNewtonOptions",
    "JointConfig",
    "JointFingerMap",
    "MethodConfig",
    "NNConfig",
    "NNTraining",
    "NewtonOptions",
    "ResGPConfig",
    "ResNNConfig",
    "ResidualMethodConfig",
    "SlsqpOptions",
    "VectorMatchingConfig",
    "config_to_dict",
    "convert_config",
    "load_config",
    "load_preset_dict",
    "method_of",
    "preset_names",
    "validated",
]
