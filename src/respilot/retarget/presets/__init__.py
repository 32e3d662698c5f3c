"""Retargeter presets shipped with respilot (YAML files in this folder)."""

from __future__ import annotations

from collections.abc import Iterable
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import yaml

from respilot.errors import ConfigError, UnknownNameError


def preset_names() -> tuple[str, ...]:
    """Names of the shipped presets (``"hkvm"``, ...)."""
    folder = resources.files(__name__)
    return tuple(sorted(p.name.removesuffix(".yaml") for p in folder.iterdir() if p.name.endswith(".yaml")))


def load_preset_dict(name_or_path: str | Path) -> dict[str, Any]:
    """Parse a preset by shipped name or by file path into a dict."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise ConfigError(f"preset file {path} does not exist")
        text = path.read_text()
        source = str(path)
    else:
        names = preset_names()
        if str(name_or_path) not in names:
            raise UnknownNameError("preset", str(name_or_path), names)
        text = (resources.files(__name__) / f"{name_or_path}.yaml").read_text()
        source = f"preset {name_or_path!r}"
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ConfigError(f"{source} is not valid YAML: {error}") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{source} must be a mapping, got {type(raw).__name__}")
    return raw


def check_keys(raw: Any, allowed: Iterable[str], source: str) -> None:
    """Raise ConfigError naming any key of ``raw`` not in ``allowed``."""
    allowed = set(allowed)
    if not isinstance(raw, dict):
        raise ConfigError(f"{source} must be a mapping, got {type(raw).__name__}")
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise ConfigError(f"{source}: unknown keys {unknown}; allowed: {sorted(allowed)}")


_Config = TypeVar("_Config", bound="PresetConfig")


class PresetConfig:
    """``from_preset`` / ``from_yaml`` for a method's config class, which supplies ``PRESET`` (its shipped
    preset's name) and ``from_dict(raw, *, source)``."""

    PRESET: ClassVar[str]

    @classmethod
    def from_preset(cls: type[_Config], name: str | None = None) -> _Config:
        """A preset shipped with respilot (by default the method's own, with the paper's settings)."""
        name = name or cls.PRESET
        return cls.from_dict(load_preset_dict(name), source=f"preset {name!r}")  # type: ignore[attr-defined]

    @classmethod
    def from_yaml(cls: type[_Config], path: str | Path) -> _Config:
        """A preset file of your own (same keys as the shipped one)."""
        return cls.from_dict(load_preset_dict(path), source=str(path))  # type: ignore[attr-defined]


def preset_body(raw: dict[str, Any], methods: tuple[str, ...], source: str) -> dict[str, Any]:
    """A copy of a parsed preset without its ``method`` (checked against ``methods``) and ``hand`` keys."""
    body = dict(raw)
    method = body.pop("method", methods[0])
    if method not in methods:
        expected = repr(methods[0]) if len(methods) == 1 else f"one of {methods}"
        raise ConfigError(f"{source}: this preset is for method {method!r}, not {expected}")
    body.pop("hand", None)
    return body
