"""What every ``respilot`` command shares: loading the robot hand, the hand options, progress lines."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from respilot.errors import InvalidInputError

__all__ = ["add_hand_options", "check_calibration_use", "load_hand", "say"]


def load_hand(args: argparse.Namespace) -> Any:
    """The built-in hand ``--hand`` or the one given by ``--urdf`` and ``--hand-yaml``."""
    from respilot.hands.robot import RobotHand

    if args.urdf or args.hand_yaml:
        if not (args.urdf and args.hand_yaml):
            raise InvalidInputError("--urdf and --hand-yaml go together")
        return RobotHand.from_files(args.urdf, args.hand_yaml)
    return RobotHand.load(args.hand)


def add_hand_options(command: argparse.ArgumentParser) -> None:
    command.add_argument("--hand", default="allegro_right", help="built-in robot hand (default: allegro_right)")
    command.add_argument("--urdf", type=Path, help="URDF of another hand (with --hand-yaml)")
    command.add_argument("--hand-yaml", type=Path, help="hand description YAML of another hand (with --urdf)")


def say(text: str) -> None:
    """A progress line on stderr."""
    print(text, file=sys.stderr, flush=True)


CALIBRATED_METHODS = ("joint", "nn", "gp", "resnn", "resgp", "resgp_intent", "resgp_grasp")


def check_calibration_use(method: str, calibration: object) -> None:
    """Refuse a calibration file for a method that would ignore it (a silent no-op misleads)."""
    from respilot.errors import ConfigError

    if calibration is not None and method not in CALIBRATED_METHODS:
        raise ConfigError(
            f"method {method!r} does not use an operator calibration; drop --calibration, or choose one that does: "
            f"{', '.join(CALIBRATED_METHODS)}"
        )
