"""Lag on fast motions and jitter at rest of the two command filters (exponential and One Euro).

    python benchmarks/filter_lag_jitter.py [--method hkvm|resgp] [--rate 300] [--noise-deg 0.5] [--json build/filter_lag.json]

The five synthetic operators' workspace sweeps (100 Hz) are retargeted (HKVM, or Res-GP calibrated on the
default synthetic operator) and both filters run on the q_c at the control rate, as the controller runs
them; see :mod:`respilot.evaluation.filter_lag` for what is measured and the noise assumed. The same
numbers as ``respilot evaluate filters``. Not part of CI.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from respilot.cli.evaluate_filters import markdown
from respilot.evaluation.filter_lag import SENSOR_NOISE_DEG, command_filters, measure_sequences, sweep_sequences
from respilot.hands.robot import RobotHand
from respilot.pipeline.one_euro import OneEuroSettings


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", choices=("hkvm", "resgp"), default="hkvm")
    parser.add_argument("--rate", type=float, default=300.0, help="control rate [Hz]")
    parser.add_argument("--noise-deg", type=float, default=SENSOR_NOISE_DEG, help="sensor noise added to q_c [deg RMS]")
    parser.add_argument("--min-cutoff", type=float, default=OneEuroSettings().min_cutoff_hz)
    parser.add_argument("--beta", type=float, default=OneEuroSettings().beta)
    parser.add_argument("--json", type=Path, default=Path("build/filter_lag.json"))
    args = parser.parse_args()
    settings = OneEuroSettings(min_cutoff_hz=args.min_cutoff, beta=args.beta)
    hand = RobotHand.load("allegro_right")
    sequences = sweep_sequences(hand, args.method, progress=lambda text: print(text, file=sys.stderr, flush=True))
    results = measure_sequences(command_filters(args.rate, settings), sequences, rate_hz=args.rate, noise_deg=args.noise_deg)
    print(markdown(results))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "method": args.method,
        "control_rate_hz": args.rate,
        "noise_deg": args.noise_deg,
        "one_euro": {"min_cutoff_hz": settings.min_cutoff_hz, "beta": settings.beta, "d_cutoff_hz": settings.d_cutoff_hz},
        "results": results,
    }
    args.json.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"wrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
