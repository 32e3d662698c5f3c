"""``respilot bench``: per-frame timings and quality of the retargeters, the pipeline and the control loop."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from respilot.cli.common import add_hand_options, load_hand


def run(args: argparse.Namespace) -> int:
    from respilot.bench.plot import plot_pipeline_timing
    from respilot.bench.runner import format_report, run_benchmarks, write_report

    hand = load_hand(args)
    report = run_benchmarks(
        names=args.only,
        n_frames=args.frames,
        seed=args.seed,
        hand=hand,
        progress=lambda name: print(f"running {name} ...", file=sys.stderr, flush=True),
    )
    print(format_report(report))
    if args.json:
        write_report(report, args.json)
        print(f"wrote {args.json}", file=sys.stderr)
        plot = plot_pipeline_timing(report, args.json.with_name(args.json.stem + "_pipeline.png"))
        if plot is not None:
            print(f"wrote {plot}", file=sys.stderr)
    return 0


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    from respilot.bench.runner import BENCHMARKS

    bench = commands.add_parser("bench", help="time the retargeters, the pipeline and the control loop (medians and p99)")
    bench.add_argument("--json", type=Path, help="write the results as JSON to this path")
    bench.add_argument("--frames", type=int, default=2000, help="trajectory length (default: 2000)")
    bench.add_argument("--seed", type=int, default=0, help="trajectory seed (default: 0)")
    bench.add_argument(
        "--only", nargs="+", choices=tuple(BENCHMARKS), metavar="NAME", help=f"run only these: {', '.join(BENCHMARKS)}"
    )
    add_hand_options(bench)
    bench.set_defaults(run=run)
