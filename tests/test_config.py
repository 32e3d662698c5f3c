"""The settings schema: one strict struct per method, the shipped presets, errors that name the key path."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest

from respilot.config import (
    METHODS,
    DexPilotConfig,
    HKVMConfig,
    ResGPConfig,
    config_to_dict,
    convert_config,
    load_config,
    method_of,
    preset_names,
    validated,
)
from respilot.errors import ConfigError, UnknownNameError
from respilot.factory import build_retargeter
from respilot.hands.robot import RobotHand
from respilot.retarget.hkvm import HKVMRetargeter

PRESETS = preset_names()


def test_every_method_has_a_preset_named_after_it() -> None:
    assert set(METHODS) <= set(PRESETS)
    assert tuple(METHODS) == ("joint", "ik", "hkvm", "dexpilot", "nn", "gp", "resnn", "resgp")
    for name in METHODS:
        assert method_of(load_config(name)) == name


@pytest.mark.parametrize("name", PRESETS)
def test_presets_round_trip_through_their_plain_form(name: str) -> None:
    config = load_config(name)
    assert convert_config(config_to_dict(config), source=name) == config


def test_the_fast_defaults_are_the_structs_defaults() -> None:
    assert msgspec.structs.replace(load_config("hkvm"), hand=None) == HKVMConfig()
    assert msgspec.structs.replace(load_config("dexpilot"), hand=None) == DexPilotConfig()
    resgp = load_config("resgp")
    assert msgspec.structs.replace(resgp, base=msgspec.structs.replace(resgp.base, hand=None)) == ResGPConfig()


def test_the_paper_presets_are_the_papers_settings_as_written() -> None:
    hkvm = load_config("hkvm_paper")
    assert (hkvm.beta, hkvm.gamma, hkvm.solver, hkvm.time_budget_ms) == (1.6, 0.0025, "slsqp", 100.0)
    assert (hkvm.slsqp.ftol_rel, hkvm.slsqp.xtol_rel, hkvm.slsqp.max_evals) == (0.0, 0.0, 0)  # only the budget stops it
    assert hkvm.cold_start.seeds == ("rest",) and hkvm.cold_start.solvers == ("slsqp",)  # warm start at zero
    resgp = load_config("resgp_paper")
    assert resgp.base == hkvm and resgp.labels == "cold" and resgp.anchors is None
    assert (resgp.gp.fitter, resgp.gp.adam_learning_rate, resgp.gp.adam_epochs, resgp.gp.bounded) == ("adam", 0.01, 3000, False)
    assert load_config("resgp_dexpilot").base == load_config("dexpilot")


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({"method": "hkvm", "cold_start": {"solvers": ["newton"], "seeds": ["rest"]}, "gama": 1}, "unknown field `gama`"),
        ({"method": "hkvm", "newton": {"max_evals": 0}}, "Expected `int` >= 1 - at newton.max_evals"),
        ({"method": "hkvm", "newton": {"max_evals": 3.5}}, "Expected `int`, got `float` - at newton.max_evals"),
        ({"method": "dexpilot", "projection": "false"}, "Expected `bool`, got `str` - at projection"),
        ({"method": "dexpilot", "projection": 0}, "Expected `bool`, got `int` - at projection"),
        ({"method": "hkvm", "solver": "lbfgs"}, "Invalid enum value 'lbfgs' - at solver"),
        ({"method": "hkvm", "beta": -1.0}, "Expected `float` > 0.0 - at beta"),
        ({"method": "hkvm", "vectors": [["wrist", "wrist"]]}, "has the same origin and target"),
        ({"method": "hkvm", "hand": 3}, "Expected `str | null`, got `int` - at hand"),
        ({"method": "resgp", "base": {"method": "hkvm", "slsqp": {"ftol_rel": "tight"}}}, "at base.slsqp.ftol_rel"),
        ({"method": "resgp", "base": {"method": "joint"}}, "at base.method"),
        ({"method": "dexpilot", "project_on_m": 0.06}, "project_off_m (0.05) must be >= project_on_m (0.06)"),
        ({"method": "hkvm_fast"}, "Invalid value 'hkvm_fast' - at method (known methods: joint, ik, hkvm"),
        ({"beta": 1.0}, "lack a 'method' key"),
        ({"method": "joint", "fingers": {}}, "at least one finger"),
    ],
)
def test_wrong_settings_are_rejected_with_the_key_path(raw: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError) as error:
        convert_config(raw, source="my.yaml")
    assert str(error.value).startswith("my.yaml: ") and message in str(error.value)


def test_preset_files_and_names(tmp_path: Path) -> None:
    path = tmp_path / "mine.yaml"
    path.write_text("method: resgp\nbase: hkvm_paper\nlabels: cold\n")
    config = load_config(path)
    assert isinstance(config, ResGPConfig) and config.base == load_config("hkvm_paper")
    path.write_text("method: resgp\nbase: no_such_preset\n")
    with pytest.raises(UnknownNameError, match="unknown preset 'no_such_preset'; known: dexpilot"):
        load_config(path)
    path.write_text("- just\n- a list\n")
    with pytest.raises(ConfigError, match="must be a mapping, got list"):
        load_config(path)
    path.write_text("method: [unclosed\n")
    with pytest.raises(ConfigError, match="is not valid YAML"):
        load_config(path)
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="these settings are for method 'hkvm', not 'resgp'"):
        load_config("hkvm", expect=ResGPConfig)


def test_a_struct_built_in_code_is_checked_when_it_is_used(allegro: RobotHand) -> None:
    bad = HKVMConfig(gamma=-1.0)  # the constructor does not check; the retargeter does
    with pytest.raises(ConfigError, match="Expected `float` >= 0.0 - at gamma"):
        HKVMRetargeter(allegro, bad)
    with pytest.raises(ConfigError, match="hkvm settings"):
        validated(bad)
    assert validated(HKVMConfig()) == HKVMConfig()


def test_a_preset_for_another_hand_is_refused(allegro: RobotHand) -> None:
    config = msgspec.structs.replace(load_config("hkvm"), hand="leap_right")
    with pytest.raises(ConfigError, match="the hkvm settings are for hand 'leap_right', not 'allegro_right'"):
        build_retargeter(config, allegro)
    with pytest.raises(ConfigError, match="preset hkvm_paper is for method 'hkvm', not 'dexpilot'"):
        build_retargeter("dexpilot", allegro, preset="hkvm_paper")
    retargeter = build_retargeter("hkvm", allegro, preset="hkvm_paper")
    assert retargeter.config == load_config("hkvm_paper")
