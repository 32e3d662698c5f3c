"""``respilot demo``: the main job. Calibrate an operator, compare the eight retargeters, time them, write a report."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from respilot.cli.common import add_hand_options, load_hand, say
from respilot.cli.evaluate import evaluate_profiles
from respilot.config.load import METHODS
from respilot.io.atomic import write_text_atomic


def run(args: argparse.Namespace) -> int:
    from respilot.bench.plot import plot_pipeline_timing
    from respilot.bench.runner import BENCHMARKS, format_report, run_benchmarks, write_report
    from respilot.calibration.file import save_calibration
    from respilot.calibration.poses import load_pose_library
    from respilot.evaluation.operators import paper_operators
    from respilot.evaluation.qualitative import render_qualitative
    from respilot.evaluation.report import markdown_tables

    start = time.perf_counter()
    hand = load_hand(args)
    out: Path = args.out
    profile = paper_operators()[2]  # the middle-sized operator of the five
    size = f"{100 * profile.operator.hand_length_m:.1f} cm long, {100 * profile.width_m:.1f} cm wide"
    say(f"[demo] operator {profile.name}: hand {size}")
    library = load_pose_library(hand=hand)
    say("[demo] calibration, then the workspace comparison of the retargeters on the operator's sweep")
    kept: dict[str, Any] = {}
    evaluations = evaluate_profiles(args, hand, [profile], out, keep=kept)
    calibration = kept["calibration"]
    save_calibration(calibration, out / "calibration.json")
    say("[demo] qualitative figure")
    render_qualitative(out / "qualitative.png", profile=profile, hand=hand, retargeters=kept["retargeters"])
    say("[demo] timing benchmark")
    simulated = hand.name == "allegro_right" and _simulation_available()
    # the transport benchmark needs a second process and the network stack: `respilot bench --only transport`
    names = [name for name in BENCHMARKS if name != "transport" and (simulated or name != "sim")]
    report = run_benchmarks(names=names, n_frames=args.frames, hand=hand, progress=lambda name: say(f"[demo]   {name}"))
    write_report(report, out / "bench.json")
    plot_pipeline_timing(report, out / "bench_pipeline.png")
    fit_s = sum(m.fit_seconds for m in calibration.residual.models.values())
    text = [
        "# respilot demo report",
        "",
        f"Operator {profile.name} (synthetic): hand length {100 * profile.operator.hand_length_m:.1f} cm, "
        f"width {100 * profile.width_m:.1f} cm; calibrated on the {len(library)} poses of {library.id} "
        f"(`calibration.json`, Res-GP fit {fit_s:.2f} s).",
        "",
        *(
            ["Calibration warnings (as `respilot calibrate` prints them):", "", *[f"- {w}" for w in calibration.warnings], ""]
            if calibration.warnings
            else []
        ),
        markdown_tables(evaluations),
        "![workspace](workspace.png)",
        "",
        "![qualitative comparison](qualitative.png)",
        "",
        "## Timing (`bench.json`)",
        "",
        "```",
        format_report(report),
        "```",
        "",
        "![pipeline timing](bench_pipeline.png)",
        "",
        *(_task_section(hand, out) if simulated else ["(No simulated task: it needs the Allegro hand and respilot[sim].)", ""]),
        f"Generated in {time.perf_counter() - start:.0f} s by `respilot demo`.",
    ]
    write_text_atomic(out / "README.md", "\n".join(text) + "\n")
    print(f"demo report: {out / 'README.md'} ({time.perf_counter() - start:.0f} s)")
    return 0


DEMO_TASK = "rot_v"
"""The task the demo plays in simulation (``respilot evaluate tasks`` plays all six)."""


def _simulation_available() -> bool:
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True


def _task_section(hand: Any, out: Path) -> list[str]:
    """One task played by its scripted operator through Res-GP in the simulated hand: video, strip, score."""
    from respilot.sim.render import rendering_available
    from respilot.sim.run import run_task, task_calibration, task_pipeline
    from respilot.sim.tasks import get_task
    from respilot.sim.video import VideoRecorder

    task = get_task(DEMO_TASK)
    say(f"[demo] simulated task: {task.title} through Res-GP")
    observers = []
    if rendering_available():
        observers = [
            VideoRecorder(out / f"task_{task.name}.mp4", fps=30, view="task"),
            VideoRecorder(out / f"task_{task.name}.png", view="task"),
        ]
    run = run_task(task, task_pipeline("resgp", hand, task_calibration(hand)), method="resgp", observers=observers)
    for observer in observers:
        observer.close()
    time_text = "" if run.score.time_s is None else f", done at {run.score.time_s:.1f} s"
    lines = [
        f"## A simulated task: {task.title}",
        "",
        f"The task's scripted operator through Res-GP with its constraints, the 300 Hz filter and PD torque control in "
        f"MuJoCo: score {run.score.score:g}{time_text} ({run.score.reason}); {run.realtime_factor:.1f}x real time. "
        "`respilot evaluate tasks` plays all six tasks with every method.",
        "",
    ]
    if observers:
        lines += [f"![{task.title}](task_{task.name}.png)", "", f"Video: [task_{task.name}.mp4](task_{task.name}.mp4)", ""]
    return lines


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    demo = commands.add_parser(
        "demo", help="the main job: calibrate an operator, compare the retargeters, time them, write a report"
    )
    demo.add_argument("--out", type=Path, default=Path("build/demo"), help="report folder")
    demo.add_argument("--quick", action="store_true", help="train the neural baselines for 1,000 instead of 5,000 epochs")
    demo.add_argument("--frames", type=int, default=2000, help="benchmark trajectory length")
    demo.add_argument("--methods", nargs="+", choices=tuple(METHODS), help="compare only these methods (default: all eight)")
    add_hand_options(demo)
    demo.set_defaults(run=run)
