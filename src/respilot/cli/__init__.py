"""The ``respilot`` command.

    respilot bench [--json PATH] [--frames N] [--seed S] [--only NAME ...]
    respilot retarget IN.npz --out OUT.npz [--method hkvm] [--preset NAME|FILE] [--calibration FILE]
    respilot calibrate (--synthetic | --recording REC.npz) --out CALIBRATION.json [--preset resgp]
    respilot calibrate --source zenoh|manus-ros2|manus-jsonl --operator NAME --out CALIBRATION.json [--pose-images DIR]
    respilot calibration-operator [--connect ENDPOINT] [--speed N] [--unsteady-pose ID] [--redo-pose ID]
    respilot calibration-sheet [--out calibration_poses.png] [--style auto|render|sticks]
    respilot calibration-poses --out LIB.yaml [--urdf PATH --hand-yaml PATH]
    respilot teleop --recording SESSION.npz [--calibration FILE] --out COMMANDS.npz [--toggle 1.5:index ...]
    respilot teleop --sim TASK [--recording SESSION.npz] --out RUN.npz [--video RUN.mp4] [--viewer]
    respilot evaluate workspace [--operators 5] [--out DIR] [--quick]
    respilot evaluate qualitative [--out PNG] [--style auto|render|sticks]
    respilot evaluate tasks [--out DIR] [--methods ...] [--tasks ...] [--video mp4|png|none]
    respilot evaluate filters [--out DIR] [--method hkvm|resgp]
    respilot evaluate fidelity [--out DIR] [--methods ...] [--recording REC --calibration FILE] [--keypoint-noise-mm MM]
    respilot evaluate continuity [--presets hkvm_plain hkvm] [--operators N]
    respilot export RUN.mcap [--out RUN.h5]
    respilot replay SESSION.npz [--robot NAME] [--connect ENDPOINT]    (then: teleop --source zenoh --duration S)
    respilot track (--camera N | --video FILE) [--mirrored] [--side auto|right|left] [--out REC.npz] [--no-publish]
    respilot glove-sim [--format ros2|jsonl|respilot] [--rate 120] [--duration S] [--side right|left] [--topic manus_glove_0]
    respilot demo [--out build/demo] [--quick]
    respilot hands | respilot presets

Errors from bad input are printed as one line naming what was wrong, with exit status 2. Each command
lives in its own module here; this one assembles the parser.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from respilot import __version__
from respilot.cli import (
    bench,
    calibrate,
    calibrate_guided,
    demo,
    evaluate,
    export,
    glove_sim,
    poses,
    replay,
    retarget,
    teleop,
    track,
)
from respilot.errors import RespilotError

__all__ = ["build_parser", "main"]


def _run_hands(args: argparse.Namespace) -> int:
    from respilot.hands.robot import RobotHand, builtin_hands

    for name in builtin_hands():
        hand = RobotHand.load(name)
        fingers = ", ".join(f"{finger}={len(range(*s.indices(hand.n_joints)))}" for finger, s in hand.fingers.items())
        print(f"{name}: {hand.n_joints} joints ({fingers}); keypoints: {', '.join(hand.keypoint_names)}")
    return 0


def _run_presets(args: argparse.Namespace) -> int:
    from respilot.config import load_preset_dict, method_of, preset_names
    from respilot.config.load import load_config

    for name in preset_names():
        raw, _ = load_preset_dict(name)
        print(f"{name}: method {method_of(load_config(name))}, hand {raw.get('hand') or 'any'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="respilot", description="Retarget a human hand to a robot hand (ResPilot).")
    parser.add_argument("--version", action="version", version=f"respilot {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    modules = (bench, retarget, calibrate, calibrate_guided, poses, teleop, replay, track, glove_sim, evaluate, export, demo)
    for module in modules:
        module.register(commands)
    commands.add_parser("hands", help="list the built-in robot hands").set_defaults(run=_run_hands)
    commands.add_parser("presets", help="list the shipped presets (--preset NAME)").set_defaults(run=_run_presets)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args))
    except RespilotError as error:
        print(f"respilot {args.command}: error: {error}", file=sys.stderr)
        return 2
