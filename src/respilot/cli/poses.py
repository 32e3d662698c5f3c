"""``respilot calibration-poses``: design a robot hand's calibration pose library from its URDF and description.

The step before ``respilot calibrate --library FILE`` for a hand other than the built-in Allegro (whose
library ships): :func:`respilot.calibration.design.design_library` solves every pose on the hand and on
the parametric human hand and this command writes the library file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from respilot.cli.common import add_hand_options, load_hand, say


def run(args: argparse.Namespace) -> int:
    from respilot.calibration.design import design_library, write_library

    hand = load_hand(args)
    library_id = args.id or args.out.stem
    say(f"designing the calibration poses of {hand.name} ({hand.n_joints} joints, fingers {', '.join(hand.fingers)}) ...")
    designed = design_library(hand, library_id=library_id, design_file=args.design)
    say(f"design values: {designed.parameters.source}")
    for reason in designed.left_out:
        say(f"left out: {reason}")
    poses = designed.document["poses"]
    counts = ", ".join(f"{f} {sum(f in p['active'] for p in poses)}" for f in hand.fingers)
    write_library(designed, args.out)
    print(f"designed {len(poses)} poses for {hand.name} (labelled poses per finger: {counts})")
    print(f"wrote {args.out} (pose library {library_id!r}; use it with respilot calibrate --library {args.out})")
    return 0


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    command = commands.add_parser(
        "calibration-poses", help="design a hand's calibration pose library (for respilot calibrate --library FILE)"
    )
    command.add_argument("--out", type=Path, required=True, help="pose library file to write (YAML)")
    command.add_argument("--id", help="the library's id, stored in calibration files (default: the file name without .yaml)")
    command.add_argument(
        "--design",
        type=Path,
        help="hand-tuned design values (YAML; default: a built-in hand's own design file, else everything derived from the hand)",
    )
    add_hand_options(command)
    command.set_defaults(run=run)
