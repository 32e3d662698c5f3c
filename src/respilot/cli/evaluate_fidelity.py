"""``respilot evaluate fidelity``: how faithfully each method reproduces the operator's pinches, and how smoothly.

Hooked into ``respilot evaluate`` by :func:`register_fidelity` (given the ``evaluate`` subparsers).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from respilot.cli.common import add_hand_options, load_hand, say
from respilot.config.load import METHODS
from respilot.config.pipeline_methods import INTENT_METHODS
from respilot.errors import ConfigError


def run_fidelity(args: argparse.Namespace) -> int:
    from respilot.evaluation.fidelity import (
        MAX_RATE_HZ,
        MIN_RATE_HZ,
        SAFE_SUFFIX,
        FidelitySequence,
        evaluate_fidelity,
        operator_sequence,
        recording_sequence,
        summary_line,
        with_frame_rate,
        with_tracking_noise,
    )
    from respilot.evaluation.fidelity_report import label, write_fidelity_report
    from respilot.evaluation.operators import paper_operators
    from respilot.factory import CALIBRATED, retargeting_method

    start = time.perf_counter()
    hand = load_hand(args)
    methods = tuple(args.methods)
    recordings, calibrations, names = args.recording or [], args.calibration or [], args.name or []
    if calibrations and len(calibrations) != len(recordings):
        raise ConfigError(
            f"give one --calibration per --recording or none (got {len(recordings)} recordings, {len(calibrations)} calibrations)"
        )
    if names and len(names) != len(recordings):
        raise ConfigError(f"give one --name per --recording or none (got {len(names)} names, {len(recordings)} recordings)")
    learned = [m for m in methods if retargeting_method(m.removesuffix(SAFE_SUFFIX)) in CALIBRATED and m != "joint"]
    if recordings and learned and not calibrations:
        raise ConfigError(f"methods {', '.join(learned)} need each recording's calibration (--calibration, one per --recording)")
    if args.passes < 1:
        raise ConfigError(f"--passes must be at least 1, got {args.passes}")
    if not args.keypoint_noise_mm >= 0.0 or args.keypoint_noise_mm > 50.0:
        raise ConfigError(f"--keypoint-noise-mm must be between 0 and 50 mm, got {args.keypoint_noise_mm}")
    if args.frame_rate_hz is not None and not MIN_RATE_HZ <= args.frame_rate_hz <= MAX_RATE_HZ:
        raise ConfigError(f"--frame-rate-hz must be between {MIN_RATE_HZ:g} and {MAX_RATE_HZ:g} Hz, got {args.frame_rate_hz}")
    sequences: list[FidelitySequence] = []
    for profile in paper_operators(seed=args.seed)[: args.operators]:
        say(f"{profile.name}: {'calibrating and ' if learned else ''}generating the sweep")
        sequence = operator_sequence(profile, hand, passes=args.passes, calibrate=bool(learned))
        if args.frame_rate_hz is not None:
            sequence = with_frame_rate(sequence, args.frame_rate_hz)
        if args.keypoint_noise_mm > 0.0:
            sequence = with_tracking_noise(sequence, 1e-3 * args.keypoint_noise_mm, seed=args.seed + len(sequences))
        sequences.append(sequence)
    for k, recording in enumerate(recordings):
        sequences.append(
            recording_sequence(
                recording,
                hand,
                calibration=calibrations[k] if calibrations else None,
                side=args.side,
                name=names[k] if names else None,
            )
        )
    if not sequences:
        raise ConfigError("nothing to evaluate: --operators 0 and no --recording")
    evaluation = evaluate_fidelity(sequences, hand, methods=methods, progress=say)
    wall_s = time.perf_counter() - start
    paths = write_fidelity_report(evaluation, args.out, wall_s=wall_s)
    for method, metrics in evaluation["results"].items():
        print(f"{label(method):<9} {summary_line(metrics)}")
    for path in paths:
        print(f"wrote {path}", file=sys.stderr)
    return 0


def register_fidelity(evaluations: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Add ``fidelity`` to the ``respilot evaluate`` subcommands."""
    fidelity = evaluations.add_parser(
        "fidelity",
        help="pinch fidelity and smoothness of each method on the synthetic operators' sweeps (and recordings)",
        description="Runs each method's pipeline frame by frame (nothing toggled) on the synthetic operators' workspace "
        "sweeps, which pinch each finger near and far from the palm, and on any recording given; measures how often "
        "the robot's fingertips touch when the operator's do, overclosing, false constraint engagement, joint steps, "
        "jerk and self-collision. Writes fidelity.md, fidelity.json and fidelity.png.",
    )
    fidelity.add_argument(
        "--methods",
        nargs="+",
        choices=(*METHODS, *INTENT_METHODS, *(f"{method}_safe" for method in (*METHODS, *INTENT_METHODS))),
        default=["hkvm", "dexpilot", "resgp", "resgp_intent"],
        help="default: hkvm dexpilot resgp resgp_intent (Res-GP with pinch intent and self-collision avoidance); "
        "resgp_grasp: resgp_intent with two fingers engaged at once (tripod grasps); "
        "METHOD_safe: that method with the projection's self-collision stage (1 mm clearance between the links of "
        "different fingers and the palm)",
    )
    fidelity.add_argument(
        "--operators",
        type=int,
        choices=range(0, 6),
        default=5,
        metavar="{0..5}",
        help="how many of the five synthetic operators (default 5; 0: recordings only)",
    )
    fidelity.add_argument("--passes", type=int, default=3, help="passes of each operator's sweep (default 3)")
    fidelity.add_argument("--seed", type=int, default=0, help="operator seed (and tracking-noise seed)")
    fidelity.add_argument(
        "--keypoint-noise-mm",
        type=float,
        default=0.0,
        metavar="MM",
        help="the synthetic operators as a camera would report them: keypoints only, with Gaussian noise of this "
        "standard deviation on each coordinate, glove angles derived from them; the metrics read the clean hand "
        "(default 0: the sweeps as they are)",
    )
    fidelity.add_argument(
        "--frame-rate-hz",
        type=float,
        metavar="HZ",
        help="the synthetic operators sampled at this rate (10-1000 Hz; 30: a camera, 120: a glove; default: the "
        "sweeps' 100 Hz); a flip stays a step over 0.5 rad in one frame",
    )
    fidelity.add_argument("--out", type=Path, default=Path("build/fidelity"), help="output folder (default build/fidelity)")
    fidelity.add_argument(
        "--recording", type=Path, action="append", help="an operator recording (.npz or .npy, as for retarget); repeatable"
    )
    fidelity.add_argument(
        "--calibration", type=Path, action="append", help="that operator's calibration (one per --recording; for resgp)"
    )
    fidelity.add_argument("--name", action="append", help="that recording's name in the tables (default: its file name)")
    fidelity.add_argument("--side", choices=("right", "left"), default="right", help="the recorded hand (default right)")
    add_hand_options(fidelity)
    fidelity.set_defaults(run=run_fidelity)
