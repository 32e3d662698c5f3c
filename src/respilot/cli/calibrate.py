"""``respilot calibrate`` (an operator matches the 24 poses; Res-GP is fitted: synthetic, from a recording, or live and
guided with ``--source``) and ``respilot calibration-sheet``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from respilot.cli.calibrate_guided import add_guided_options
from respilot.cli.common import add_hand_options, load_hand
from respilot.cli.glove_sim import LIVE_SOURCES, add_glove_options
from respilot.cli.view_options import add_view_options
from respilot.errors import InvalidInputError


def _settings(args: argparse.Namespace) -> Any:
    import msgspec

    from respilot.config import ResGPConfig, load_config

    settings = load_config(args.preset, expect=ResGPConfig)
    gp = settings.gp
    if args.fitter is not None:
        gp = msgspec.structs.replace(gp, fitter=args.fitter)
    if args.seed is not None:
        gp = msgspec.structs.replace(gp, seed=args.seed)
    return msgspec.structs.replace(settings, gp=gp)


def run(args: argparse.Namespace) -> int:
    if args.source is not None:
        from respilot.cli.calibrate_guided import run_guided

        return run_guided(args)
    from respilot.calibration.file import save_calibration
    from respilot.calibration.fit import calibrate
    from respilot.calibration.operator import SyntheticOperator
    from respilot.calibration.poses import load_pose_library
    from respilot.retarget.vector_matching.vectors import MissingVectorKeypointError

    hand = load_hand(args)
    library = load_pose_library(args.library, hand=hand)
    say = (lambda text: None) if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    settings = _settings(args)
    if args.synthetic:
        operator = SyntheticOperator(
            name=args.operator_name or f"synthetic-{args.operator_seed}",
            hand_length_m=args.hand_length,
            hand_breadth_m=args.hand_breadth,
            seed=args.operator_seed,
            matching_error_deg=args.matching_error_deg,
        )
        say(f"synthetic operator {operator.name}: hand {operator.hand_length_m:.3f} x {operator.hand_breadth_m:.3f} m")
        for i, pose in enumerate(library.poses, start=1):
            say(f"  pose {i:2d}/{len(library)} {pose.id:<18} active: {', '.join(pose.active_fingers)}")
        samples = operator.calibrate(library)
        who: dict[str, Any] = {
            "name": operator.name,
            "synthetic": True,
            "seed": operator.seed,
            "hand_length_m": operator.hand_length_m,
            "hand_breadth_m": operator.hand_breadth_m,
            "matching_error_deg": operator.matching_error_deg,
        }
    else:
        samples = recorded_samples(args.recording, library, args.side)
        who = {"name": args.operator_name or Path(args.recording).stem, "synthetic": False, "recording": str(args.recording)}
        say(f"recorded calibration {args.recording}: {len(samples)} poses")
    say(f"fitting one GP per finger ({settings.gp.fitter}) ...")
    try:
        calibration = calibrate(samples, hand, library, operator=who, settings=settings, progress=lambda t: say("  " + t))
    except MissingVectorKeypointError as error:
        raise MissingVectorKeypointError(error.kind, error.name, error.known, f"preset {str(args.preset)!r}: {error}") from None
    save_calibration(calibration, args.out)
    for warning in calibration.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    seconds = sum(m.fit_seconds for m in calibration.residual.models.values())
    lml = ", ".join(f"{f} {m.log_marginal_likelihood:.1f}" for f, m in calibration.residual.models.items())
    print(f"calibrated {who['name']} on {len(samples)} poses; Res-GP fit {seconds:.2f} s; log marginal likelihood {lml}")
    print(f"wrote {args.out}")
    return 0


RECORDING_FORMAT = (
    "an .npz with pose_ids (P,) (the library's pose ids as strings, one per recorded pose, in any order) and "
    "glove_angles (P, 20) [rad] and/or keypoints (P, 21, 3) [m, any frame]"
)


def recorded_samples(path: Path, library: Any, side: str = "right") -> Any:
    """Samples from a recorded calibration (see :data:`RECORDING_FORMAT`); keypoint-only recordings (a camera)
    get their glove angles from the inverse human model."""
    from respilot.calibration.recording import make_samples
    from respilot.frames import canonicalize_keypoints
    from respilot.hands.human_inverse import glove_angles_from_keypoints
    from respilot.io.recording import Recording, check_not_image_landmarks, check_side

    if not path.exists():
        raise InvalidInputError(f"calibration recording {path} does not exist")
    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise InvalidInputError(f"calibration recording {path} cannot be read ({error}); it must be {RECORDING_FORMAT}") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise InvalidInputError(f"calibration recording {path} is a bare array; it must be {RECORDING_FORMAT}")
    with archive:
        if "pose_ids" not in archive.files or not {"glove_angles", "keypoints"} & set(archive.files):
            raise InvalidInputError(f"calibration recording {path} has {archive.files}; it must be {RECORDING_FORMAT}")
        pose_ids = [str(p) for p in archive["pose_ids"]]
        keypoints = None
        if "keypoints" in archive.files:
            raw = np.asarray(archive["keypoints"], dtype=np.float64)
            if raw.ndim == 3 and raw.shape[1:] == (21, 3):
                check_not_image_landmarks(raw, path)
                check_side(Recording(np.arange(len(raw)) / 100.0, raw, None), side, path)
            try:
                keypoints = canonicalize_keypoints(raw, side=side)
            except InvalidInputError as error:
                raise InvalidInputError(f"calibration recording {path}: keypoints: {error}") from None
        if "glove_angles" in archive.files:
            angles = np.asarray(archive["glove_angles"], dtype=np.float64)
        else:
            assert keypoints is not None
            angles = glove_angles_from_keypoints(keypoints, canonical=True)
    return make_samples(library, pose_ids, angles, keypoints)


def run_sheet(args: argparse.Namespace) -> int:
    from respilot.calibration.poses import load_pose_library
    from respilot.calibration.sheet import render_contact_sheet

    hand = load_hand(args)
    path = render_contact_sheet(args.out, library=load_pose_library(args.library, hand=hand), hand=hand, style=args.style)
    print(f"wrote {path}")
    return 0


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    calibrate = commands.add_parser("calibrate", help="calibrate an operator on the 24 poses and fit Res-GP")
    source = calibrate.add_mutually_exclusive_group(required=True)
    source.add_argument("--synthetic", action="store_true", help="a synthetic operator matches the poses")
    source.add_argument(
        "--recording",
        type=Path,
        help="recorded calibration .npz: pose_ids (the library's ids) and glove_angles [rad] and/or keypoints [m] (a camera)",
    )
    source.add_argument(
        "--source",
        choices=LIVE_SOURCES,
        help="live and guided: prompt the operator through the poses while a glove or tracker streams (zenoh: respilot "
        "frames, e.g. from respilot track; manus-ros2 / manus-jsonl: a Manus glove, see --manus-topic, --glove-stream)",
    )
    calibrate.add_argument("--out", type=Path, required=True, help="calibration file to write (JSON)")
    calibrate.add_argument(
        "--library", default=None, help="calibration pose library (default: the hand's own, allegro_right_v2 for allegro_right)"
    )
    calibrate.add_argument(
        "--preset",
        default="resgp",
        help="Res-GP settings: resgp (default), resgp_paper (the paper's as written), resgp_dexpilot (on DexPilot), a YAML file",
    )
    calibrate.add_argument(
        "--fitter", choices=("lbfgs", "adam"), help="override the preset's GP fitter: lbfgs (fast) or adam (the paper's)"
    )
    calibrate.add_argument("--seed", type=int, help="override the preset's fitter seed (restarts / Adam initialisation)")
    calibrate.add_argument("--operator-name", help="name stored in the calibration file")
    calibrate.add_argument("--operator-seed", type=int, default=0, help="synthetic operator: personal range and errors")
    calibrate.add_argument("--hand-length", type=float, default=0.19, help="synthetic operator: hand length [m]")
    calibrate.add_argument("--hand-breadth", type=float, default=0.085, help="synthetic operator: hand breadth [m]")
    calibrate.add_argument("--matching-error-deg", type=float, default=3.0, help="synthetic operator: per-pose error [deg]")
    calibrate.add_argument("--side", choices=("right", "left"), default="right", help="which hand recorded keypoints show")
    calibrate.add_argument("--quiet", action="store_true", help="no progress output")
    add_hand_options(calibrate)
    add_guided_options(calibrate)
    add_glove_options(calibrate)
    add_view_options(calibrate)
    calibrate.set_defaults(run=run)

    sheet = commands.add_parser("calibration-sheet", help="render the calibration poses (robot beside human) as a PNG")
    sheet.add_argument(
        "--out",
        type=Path,
        default=Path("calibration_poses.png"),
        help="PNG to write (default: calibration_poses.png in this folder)",
    )
    sheet.add_argument("--library", default=None, help="calibration pose library (default: the hand's own)")
    sheet.add_argument(
        "--style",
        choices=("auto", "render", "sticks"),
        default="auto",
        help="the robot as shaded 3D renders of the simulated hand (render; needs MuJoCo offscreen rendering, "
        "MUJOCO_GL=egl headless) or stick figures (sticks); auto (default): render where possible",
    )
    add_hand_options(sheet)
    sheet.set_defaults(run=run_sheet)
