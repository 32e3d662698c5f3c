"""Reading settings: shipped presets by name, preset files, dicts (a calibration file's), with strict checks.

One entry point for every place that reads settings (:func:`load_config`): the command line, the
factory, the calibration file, the evaluation. Every problem is a :class:`~respilot.errors.ConfigError`
naming the source and the key path (``preset 'hkvm': Expected `int` >= 1 - at newton.max_evals``).
A residual method's ``base`` may name a preset instead of spelling it out (``base: hkvm_paper``).
"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar, Union

import msgspec
import yaml

from respilot.config.baselines import IKConfig, JointConfig
from respilot.config.learned import GPConfig, NNConfig, ResGPConfig, ResNNConfig
from respilot.config.schema import Config
from respilot.config.vector_matching import DexPilotConfig, HKVMConfig
from respilot.errors import ConfigError, UnknownNameError

__all__ = [
    "METHODS",
    "AnyMethodConfig",
    "config_to_dict",
    "convert_config",
    "load_config",
    "load_preset_dict",
    "method_of",
    "preset_names",
    "validated",
]

AnyMethodConfig = Union[HKVMConfig, DexPilotConfig, IKConfig, JointConfig, NNConfig, GPConfig, ResNNConfig, ResGPConfig]  # noqa: UP007
"""Any method's settings; the ``method`` key picks the type."""

METHODS: dict[str, type[Config]] = {
    str(cls.__struct_config__.tag): cls
    for cls in (JointConfig, IKConfig, HKVMConfig, DexPilotConfig, NNConfig, GPConfig, ResNNConfig, ResGPConfig)
}
"""Method name -> its settings type, in the paper's table order."""

_PRESETS = "respilot.config.presets"
_Struct = TypeVar("_Struct", bound=Config)


def preset_names() -> tuple[str, ...]:
    """Names of the shipped presets (``hkvm``, ``hkvm_paper``, ``resgp``, ...)."""
    folder = resources.files(_PRESETS)
    return tuple(sorted(p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")))


def load_preset_dict(name_or_path: str | Path) -> tuple[dict[str, Any], str]:
    """A preset's raw mapping and a description of its source, by shipped name or by file path."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml", ".json") or path.exists():
        if not path.is_file():
            raise ConfigError(f"preset file {path} does not exist")
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as error:
            raise ConfigError(f"preset file {path} cannot be read: {error}") from None
        source = str(path)
    else:
        names = preset_names()
        if str(name_or_path) not in names:
            raise UnknownNameError("preset", str(name_or_path), names)
        text = (resources.files(_PRESETS) / f"{name_or_path}.yaml").read_text()
        source = f"preset {name_or_path!r}"
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ConfigError(f"{source} is not valid YAML: {error}") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{source} must be a mapping, got {type(raw).__name__}")
    return raw, source


def _resolve_base(raw: dict[str, Any], source: str, seen: tuple[str, ...] = ()) -> dict[str, Any]:
    """The mapping with a ``base: NAME`` replaced by that preset's mapping."""
    base = raw.get("base")
    if not isinstance(base, str):
        return raw
    if base in seen:
        raise ConfigError(f"{source}: base presets refer to each other in a loop ({' -> '.join((*seen, base))})")
    resolved, base_source = load_preset_dict(base)
    return {**raw, "base": _resolve_base(resolved, base_source, (*seen, base))}


def _message(error: msgspec.ValidationError) -> str:
    text = str(error)
    text = re.sub(r"- at `\$\.?([^`]*)`", lambda m: f"- at {m.group(1) or 'the top level'}", text)
    if re.search(r"Invalid value '([^']*)' - at (base\.)*method$", text):
        text += f" (known methods: {', '.join(METHODS)})"
    return text


def convert_config(raw: object, *, source: str = "<settings>", expect: type[_Struct] | None = None) -> Any:
    """Settings from a parsed mapping (a preset, a calibration file's), checked strictly.

    Args:
        raw: the mapping (its ``method`` key picks the type unless ``expect`` is given).
        source: what to call it in errors.
        expect: the settings type wanted (a mapping for another method is an error).

    Raises:
        ConfigError: not a mapping, an unknown method, unknown keys, wrong types or values out of range,
            each with the key path.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"{source} must be a mapping, got {type(raw).__name__}")
    raw = _resolve_base(raw, source)
    if "method" not in raw:
        raise ConfigError(f"{source}: the settings lack a 'method' key (one of {', '.join(METHODS)})")
    try:
        config = msgspec.convert(raw, AnyMethodConfig)
    except msgspec.ValidationError as error:
        raise ConfigError(f"{source}: {_message(error)}") from None
    if expect is not None and not isinstance(config, expect):
        wanted = expect.__struct_config__.tag
        raise ConfigError(f"{source}: these settings are for method {raw['method']!r}, not {wanted!r}")
    return config


def load_config(preset: str | Path | dict[str, Any], *, expect: type[_Struct] | None = None) -> Any:
    """A method's settings from a shipped preset name, a preset file (YAML or JSON) or a mapping."""
    if isinstance(preset, dict):
        return convert_config(preset, expect=expect)
    raw, source = load_preset_dict(preset)
    return convert_config(raw, source=source, expect=expect)


def method_of(config: Config) -> str:
    """The ``method`` name of a method's settings (``hkvm``, ``resgp``, ...)."""
    tag = type(config).__struct_config__.tag
    if not isinstance(tag, str):
        raise ConfigError(f"{type(config).__name__} is not a method's settings")
    return tag


def config_to_dict(config: Config) -> dict[str, Any]:
    """The plain mapping of a settings struct (``convert_config(config_to_dict(c)) == c``); JSON/YAML ready."""
    out: dict[str, Any] = msgspec.to_builtins(config)
    return out


def validated(config: _Struct) -> _Struct:
    """``config`` if its values pass the schema's checks (a struct made in code is not checked by its
    constructor); raises ConfigError naming the field otherwise."""
    try:
        msgspec.convert(msgspec.to_builtins(config), type(config))
    except msgspec.ValidationError as error:
        name = type(config).__struct_config__.tag or type(config).__name__
        raise ConfigError(f"{name} settings: {_message(error)}") from None
    return config
