"""``respilot evaluate continuity``: flips, cost excess, recovery triggers and solve time of vector-matching
presets (default ``hkvm_plain`` and ``hkvm``) on the synthetic operators' sweeps."""

from __future__ import annotations

import argparse
import json

from respilot.cli.common import add_hand_options, load_hand, say
from respilot.errors import ConfigError


def run(args: argparse.Namespace) -> int:
    from respilot.evaluation.continuity import evaluate_continuity
    from respilot.evaluation.fidelity import operator_sequence
    from respilot.evaluation.operators import paper_operators

    if args.operators < 1 or args.passes < 1:
        raise ConfigError(f"--operators and --passes must be at least 1, got {args.operators} and {args.passes}")
    hand = load_hand(args)
    sequences = [
        operator_sequence(profile, hand, passes=args.passes, calibrate=False)
        for profile in paper_operators(seed=args.seed)[: args.operators]
    ]
    results = evaluate_continuity(sequences, hand, args.presets, excess=not args.no_excess, progress=say)
    print(json.dumps({"results": results}, indent=2))
    return 0


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    parser = commands.add_parser(
        "continuity",
        help="flips, cost excess and recovery of vector-matching presets on the synthetic operators' sweeps",
        description="Runs each preset's retargeter frame by frame on the synthetic operators' workspace sweeps and prints "
        "JSON: flips (a joint step above 0.5 rad), the largest step, CPU time per frame, the recovery's fresh solves and "
        "triggers, and the eq.-1 cost excess over the unregularised optimum.",
    )
    parser.add_argument("--presets", nargs="+", default=["hkvm_plain", "hkvm"], help="default: hkvm_plain hkvm")
    parser.add_argument("--operators", type=int, default=5, help="how many of the five synthetic operators (default 5)")
    parser.add_argument("--passes", type=int, default=3, help="sweep passes per operator (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic operators (default 0)")
    parser.add_argument("--no-excess", action="store_true", help="skip the cost-excess reference solves (faster)")
    add_hand_options(parser)
    parser.set_defaults(run=run)
