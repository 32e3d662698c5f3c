"""``respilot evaluate filters``: lag on fast motions and jitter at rest of the two command filters.

The five synthetic operators' workspace sweeps are retargeted (HKVM, or Res-GP calibrated on the default
synthetic operator) and the paper's exponential filter and the One Euro filter run on the q_c at the
control rate, as the controller runs them (see :mod:`respilot.evaluation.filter_lag`). Writes
``filters.md`` and ``filters.json`` to ``--out`` and prints the table.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from respilot.cli.common import add_hand_options, load_hand, say
from respilot.errors import ConfigError

HEADER = (
    "| filter | lag median [ms] | lag p90 [ms] | fast stretches | jitter at rest [deg RMS/frame] | residual at rest [deg RMS] |\n"
    "|---|---|---|---|---|---|"
)


def markdown(results: dict[str, dict[str, Any]]) -> str:
    rows = [
        f"| {name} | {r['lag_median_ms']:.1f} | {r['lag_p90_ms']:.1f} | {r['fast_segments']} | "
        f"{r['jitter_rest_deg']:.4f} | {r['residual_rest_deg']:.3f} |"
        for name, r in results.items()
    ]
    return "\n".join([HEADER, *rows])


def run(args: argparse.Namespace) -> int:
    from respilot.evaluation.filter_lag import command_filters, measure_sequences, sweep_sequences
    from respilot.pipeline.one_euro import OneEuroSettings

    if not (math.isfinite(args.noise_deg) and args.noise_deg >= 0):
        raise ConfigError(f"--noise-deg must be a non-negative noise level in degrees, got {args.noise_deg}")
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise ConfigError(f"--rate must be a positive control rate in Hz, got {args.rate}")
    defaults = OneEuroSettings()
    settings = OneEuroSettings(
        min_cutoff_hz=defaults.min_cutoff_hz if args.one_euro_min_cutoff is None else args.one_euro_min_cutoff,
        beta=defaults.beta if args.one_euro_beta is None else args.one_euro_beta,
    )
    settings.check_rate(args.rate)
    hand = load_hand(args)
    sequences = sweep_sequences(hand, args.method, operators=args.operators, progress=say)
    results = measure_sequences(command_filters(args.rate, settings), sequences, rate_hz=args.rate, noise_deg=args.noise_deg)
    table = markdown(results)
    args.out.mkdir(parents=True, exist_ok=True)
    payload = {
        "method": args.method,
        "operators": args.operators,
        "control_rate_hz": args.rate,
        "noise_deg": args.noise_deg,
        "one_euro": {"min_cutoff_hz": settings.min_cutoff_hz, "beta": settings.beta, "d_cutoff_hz": settings.d_cutoff_hz},
        "results": results,
    }
    (args.out / "filters.json").write_text(json.dumps(payload, indent=2) + "\n")
    (args.out / "filters.md").write_text(table + "\n")
    print(table)
    print(f"wrote {args.out / 'filters.md'} and {args.out / 'filters.json'}", file=sys.stderr)
    return 0


def register(evaluations: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    """Adds ``filters`` to the subcommands of ``respilot evaluate``."""
    filters = evaluations.add_parser(
        "filters",
        help="lag on fast motions and jitter at rest of the exponential and the One Euro command filters",
        description="Retargets the five synthetic operators' workspace sweeps and runs both command filters on the q_c at "
        "the control rate: lag where a joint moves faster than 1 rad/s, jitter and residual error on still holds with "
        "sensor noise added. Writes filters.md and filters.json.",
    )
    filters.add_argument("--out", type=Path, default=Path("build/filters"), help="output folder (default build/filters)")
    filters.add_argument("--method", choices=("hkvm", "resgp"), default="hkvm", help="retargeting of the sweeps (default hkvm)")
    filters.add_argument(
        "--operators", type=int, choices=range(1, 6), default=5, metavar="{1..5}", help="how many synthetic operators (default 5)"
    )
    filters.add_argument("--rate", type=float, default=300.0, help="control rate [Hz] (default 300)")
    filters.add_argument(
        "--noise-deg", type=float, default=0.5, help="white sensor noise added to q_c [deg RMS per joint and frame] (default 0.5)"
    )
    filters.add_argument("--one-euro-min-cutoff", type=float, metavar="HZ", help="the One Euro filter's cutoff at rest [Hz]")
    filters.add_argument("--one-euro-beta", type=float, metavar="HZ_PER_RAD_S", help="its cutoff's rise with speed")
    add_hand_options(filters)
    filters.set_defaults(run=run)
