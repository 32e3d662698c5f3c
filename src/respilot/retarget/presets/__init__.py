"""Retargeter presets shipped with respilot (YAML files in this folder)."""

from __future__ import annotations

from collections.abc import Iterable
from importlib import resources
from pathlib import Path
from typing import Any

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
