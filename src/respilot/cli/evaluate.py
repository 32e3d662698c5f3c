"""``respilot evaluate workspace`` (Tables 1 and 2), ``evaluate qualitative`` (the comparison figure) and ``evaluate tasks``
(the six end-to-end tasks in simulation)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from respilot.cli.common import add_hand_options, load_hand, say
from respilot.config.load import METHODS
from respilot.errors import ConfigError

QUICK_EPOCHS = 1000
"""NN training epochs with --quick (the paper's: 5000)."""


def evaluate_profiles(
    args: argparse.Namespace, hand: Any, profiles: list[Any], out: Path, keep: dict[str, Any] | None = None
) -> list[Any]:
    """The workspace comparison of ``profiles`` (synthetic operators), reported into ``out``."""
    from respilot.evaluation.workspace_eval import HandSource, evaluate_operator, evaluate_operators

    methods = tuple(args.methods) if getattr(args, "methods", None) else tuple(METHODS)
    epochs = QUICK_EPOCHS if args.quick else None
    jobs = getattr(args, "jobs", None) or 1
    if keep is not None or jobs == 1:  # in this process (the demo keeps the retargeters it built)
        evaluations = [
            evaluate_operator(profile, hand, methods=methods, nn_epochs=epochs, progress=say, keep=keep) for profile in profiles
        ]
    else:
        source = HandSource(name=args.hand, urdf=_str_or_none(args.urdf), hand_yaml=_str_or_none(args.hand_yaml))
        evaluations = evaluate_operators(profiles, source, methods=methods, nn_epochs=epochs, jobs=jobs, progress=say)
    report(evaluations, out)
    return evaluations


def report(evaluations: list[Any], out: Path) -> None:
    """Write Tables 1-2 (md, csv, json, png) to ``out`` and print them."""
    from respilot.evaluation.report import markdown_tables, write_workspace_report

    paths = write_workspace_report(evaluations, out)
    print(markdown_tables(evaluations))
    for path in paths:
        print(f"wrote {path}", file=sys.stderr)


def _str_or_none(value: object) -> str | None:
    return None if value is None else str(value)


def _default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def run_workspace(args: argparse.Namespace) -> int:
    from respilot.evaluation.operators import paper_operators

    hand = load_hand(args)
    if args.recording or args.calibration:
        return _evaluate_recordings(args, hand)
    profiles = list(paper_operators(seed=args.seed)[: args.operators])
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {args.jobs}")
    args.jobs = args.jobs or _default_jobs()
    evaluate_profiles(args, hand, profiles, args.out)
    return 0


def _evaluate_recordings(args: argparse.Namespace, hand: Any) -> int:
    from respilot.evaluation.workspace_eval import evaluate_recording

    recordings, calibrations, names = args.recording or [], args.calibration or [], args.name or []
    if len(recordings) != len(calibrations):
        raise ConfigError(
            f"give one --calibration per --recording (got {len(recordings)} recordings, {len(calibrations)} calibrations)"
        )
    if names and len(names) != len(recordings):
        raise ConfigError(f"give one --name per --recording or none (got {len(names)} names, {len(recordings)} recordings)")
    methods = tuple(args.methods) if args.methods else tuple(METHODS)
    evaluations = []
    for k, (recording, calibration) in enumerate(zip(recordings, calibrations, strict=True)):
        evaluation = evaluate_recording(
            recording,
            calibration,
            hand,
            name=names[k] if names else None,
            side=args.side,
            methods=methods,
            nn_epochs=QUICK_EPOCHS if args.quick else None,
            progress=say,
        )
        if evaluation["skipped_frames"]:
            say(f"  {recording}: {evaluation['skipped_frames']} unusable frames left out")
        evaluations.append(evaluation)
    report(evaluations, args.out)
    return 0


def run_qualitative(args: argparse.Namespace) -> int:
    from respilot.evaluation.qualitative import render_qualitative

    hand = load_hand(args)
    methods = tuple(args.methods) if args.methods else tuple(METHODS)
    path = render_qualitative(
        args.out, hand=hand, methods=methods, nn_epochs=QUICK_EPOCHS if args.quick else None, style=args.style
    )
    print(f"wrote {path}")
    return 0


def run_tasks(args: argparse.Namespace) -> int:
    from respilot.evaluation.tasks import evaluate_tasks

    video = "" if args.video == "none" else args.video
    evaluate_tasks(args.out, tasks=args.tasks, methods=tuple(args.methods), video=video, jobs=args.jobs, progress=say)
    print(f"wrote {args.out / 'tasks.md'}, {args.out / 'tasks.json'}, {args.out / 'tasks.png'}")
    return 0


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    evaluate = commands.add_parser("evaluate", help="the paper's evaluation")
    evaluations = evaluate.add_subparsers(dest="evaluation", required=True)
    workspace = evaluations.add_parser("workspace", help="Tables 1 and 2: workspaces of all eight retargeters per operator")
    workspace.add_argument(
        "--operators",
        type=int,
        choices=range(1, 6),
        default=5,
        metavar="{1..5}",
        help="how many of the five synthetic operators (default 5)",
    )
    workspace.add_argument("--out", type=Path, default=Path("build/evaluation"), help="output folder")
    workspace.add_argument("--methods", nargs="+", choices=tuple(METHODS), help="a subset of the eight (default: all)")
    workspace.add_argument("--quick", action="store_true", help="train the neural baselines for 1,000 instead of 5,000 epochs")
    workspace.add_argument("--seed", type=int, default=0, help="operator seed")
    workspace.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="operators evaluated at once, one process each (default: the CPUs available, at most one per operator)",
    )
    workspace.add_argument(
        "--recording",
        type=Path,
        action="append",
        help="a real operator's workspace recording (.npz as for retarget); repeat per operator, with --calibration",
    )
    workspace.add_argument(
        "--calibration", type=Path, action="append", help="that operator's calibration file (one per --recording)"
    )
    workspace.add_argument("--name", action="append", help="that operator's name in the tables (default: from the calibration)")
    workspace.add_argument("--side", choices=("right", "left"), default="right", help="the recorded hand (default right)")
    add_hand_options(workspace)
    workspace.set_defaults(run=run_workspace)
    qualitative = evaluations.add_parser(
        "qualitative", help="the qualitative figure: each retargeter's robot hand for a few human poses (PNG)"
    )
    qualitative.add_argument(
        "--out",
        type=Path,
        default=Path("build/evaluation/qualitative.png"),
        help="PNG to write (default build/evaluation/qualitative.png)",
    )
    qualitative.add_argument("--methods", nargs="+", choices=tuple(METHODS), help="a subset of the eight (default: all)")
    qualitative.add_argument("--quick", action="store_true", help="train the neural baselines for 1,000 instead of 5,000 epochs")
    qualitative.add_argument(
        "--style",
        choices=("auto", "render", "sticks"),
        default="auto",
        help="the robots as shaded 3D renders (render; needs MuJoCo offscreen rendering) or stick figures (sticks); "
        "auto (default): render where possible",
    )
    add_hand_options(qualitative)
    qualitative.set_defaults(run=run_qualitative)
    from respilot.evaluation.tasks import OPT_IN_TASK_METHODS, TASK_METHODS

    task_names = ("rot_h", "rot_v", "p_to_q", "wrench", "card", "pivot")
    tasks = evaluations.add_parser(
        "tasks",
        help="the six end-to-end tasks in simulation (MuJoCo): every task script through each method, scored",
        description="Plays each task's scripted operator through Res-GP with and without its constraints and, "
        "unchanged, through HKVM, DexPilot and Joint, in the simulated hand (--methods resgp_intent: Res-GP with pinch "
        "intent in place of the script's pedal presses; resgp_grasp: the same, two fingers at once); "
        "writes tasks.md, tasks.json, tasks.png, "
        "a video (or PNG strip) per task and method, and the run records. Needs respilot[sim].",
    )
    tasks.add_argument("--out", type=Path, default=Path("build/tasks"), help="output folder (default build/tasks)")
    tasks.add_argument(
        "--methods",
        nargs="+",
        choices=(*TASK_METHODS, *OPT_IN_TASK_METHODS),
        default=list(TASK_METHODS),
        help="methods (default: the paper's five; also resgp_intent: Res-GP with pinch intent in place of the pedals, "
        "resgp_grasp: the same with two fingers at once)",
    )
    tasks.add_argument("--tasks", nargs="+", choices=task_names, help="a subset of the six tasks (default: all)")
    tasks.add_argument(
        "--video", choices=("mp4", "png", "none"), default="mp4", help="per run: an MP4 (default), a PNG strip, or nothing"
    )
    tasks.add_argument("--jobs", type=int, default=None, help="runs at once, one process each (default: the CPUs available)")
    tasks.set_defaults(run=run_tasks)
    from respilot.cli import evaluate_filters

    evaluate_filters.register(evaluations)
    from respilot.cli.evaluate_fidelity import register_fidelity

    register_fidelity(evaluations)
    from respilot.cli import evaluate_continuity

    evaluate_continuity.register(evaluations)
