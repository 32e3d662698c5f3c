"""``respilot retarget``: a recorded sequence (.npz) retargeted offline, frame by frame."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from respilot.cli.common import add_hand_options, check_calibration_use, load_hand
from respilot.config.load import METHODS
from respilot.errors import InvalidInputError
from respilot.progress import Progress

PROGRESS_MIN_FRAMES = 200


def run(args: argparse.Namespace) -> int:
    from respilot.factory import build_retargeter
    from respilot.io.recording import check_side, load_recording, save_retargeted
    from respilot.retarget.base import Status

    check_calibration_use(args.method, args.calibration)
    recording = load_recording(args.input)
    check_side(recording, args.side, args.input)
    hand = load_hand(args)
    retargeter = build_retargeter(args.method, hand, preset=args.preset, calibration=args.calibration)
    recording = recording.completed(retargeter.human_hand, side=args.side, derive_angles=retargeter.needs_glove_angles)
    n = len(recording)
    q = np.empty((n, hand.n_joints))
    cost = np.empty(n)
    time_ms = np.empty(n)
    status: list[str] = []
    held = 0
    enabled = not args.no_progress and n >= PROGRESS_MIN_FRAMES
    with Progress(n, f"retarget {args.method}", enabled=enabled) as bar:
        for i in range(n):
            try:
                frame = recording.frame(i, side=args.side)
            except InvalidInputError as error:
                if args.on_bad_frame == "error":
                    raise InvalidInputError(
                        f"{args.input}: frame {i}: {error}; pass --on-bad-frame hold to hold the previous command for such frames"
                    ) from None
                q[i] = q[i - 1] if i else hand.clip(np.zeros(hand.n_joints))
                cost[i], time_ms[i] = np.nan, 0.0
                status.append(str(Status.HELD))
                held += 1
                bar.update()
                continue
            result = retargeter.retarget(frame)
            q[i], cost[i], time_ms[i] = result.q, result.cost, result.time_ms
            status.append(str(result.status))
            bar.update()
    save_retargeted(
        args.out,
        q=q,
        joint_names=hand.joint_names,
        status=status,
        cost=cost,
        time_ms=time_ms,
        t_s=recording.t_s,
        method=args.method,
    )
    summary = f"retargeted {n} frames with {args.method}: median {np.median(time_ms):.3f} ms/frame"
    if held:
        summary += f", {held} bad frames held at the previous command"
    print(f"{summary}; wrote {args.out}")
    return 0


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    retarget = commands.add_parser("retarget", help="retarget a recorded sequence (.npz) offline")
    retarget.add_argument(
        "input",
        type=Path,
        help="recording: .npz with keypoints (T,21,3) [m] and/or glove_angles (T,20) [rad] and t (T,) [s], or .npy keypoints",
    )
    retarget.add_argument("--out", type=Path, required=True, help="output .npz (q, joint_names, status, cost, time_ms, t)")
    retarget.add_argument(
        "--method", default="hkvm", choices=tuple(METHODS), help=f"retargeting method: {', '.join(METHODS)} (default: hkvm)"
    )
    retarget.add_argument(
        "--preset", help="settings instead of the method's shipped preset: a preset name (e.g. hkvm_paper) or a YAML file"
    )
    retarget.add_argument("--calibration", type=Path, help="operator calibration file (for joint, nn, gp, resnn, resgp)")
    retarget.add_argument("--side", choices=("right", "left"), default="right", help="which hand the keypoints show")
    retarget.add_argument(
        "--on-bad-frame",
        choices=("error", "hold"),
        default="error",
        help="a frame with NaN/out-of-range data: stop with an error (default) or hold the previous command",
    )
    retarget.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_hand_options(retarget)
    retarget.set_defaults(run=run)
