"""The paper's end-to-end test in simulation (section 5.1): every task script through every method, scored.

Each task's script is played by the operator it was written for through Res-GP with the constraints the
script uses (``resgp``), through Res-GP without them (``resgp_no_constraints``: the same script, no pedal
presses), and, unchanged, through HKVM, DexPilot and Joint (``hkvm``, ``dexpilot``, ``joint``, with the
script's pedal presses). Opt-in, ``resgp_intent`` (:data:`OPT_IN_TASK_METHODS`): Res-GP with pinch intent, the
script without its pedal presses (the scripted hand's own pinches engage the constraints). Runs are on the
simulated clock, so the same scripts give the same scores.
Writes ``tasks.json`` (``{"results": {METHOD: {TASK: {"score": .., "time_s": ..}}}}``), ``tasks.md``,
``tasks.png`` (a bar chart like the paper's task figure), one video (MP4) or PNG strip per task and
method under ``videos/`` and the run records under ``records/``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from respilot.io.atomic import write_text_atomic

__all__ = ["OPT_IN_TASK_METHODS", "TASK_METHODS", "TaskOutcome", "evaluate_tasks", "run_one"]

TASK_METHODS: tuple[str, ...] = ("resgp", "resgp_no_constraints", "hkvm", "dexpilot", "joint")
"""The paper's comparison (the default)."""
OPT_IN_TASK_METHODS: tuple[str, ...] = ("resgp_intent", "resgp_grasp")
"""Methods beyond the paper that ``--methods`` also takes: Res-GP with pinch intent in place of the pedals (one
finger at a time, or two)."""
TASK_LABELS = {"rot_h": "Rot H", "rot_v": "Rot V", "p_to_q": "P-to-Q", "wrench": "Wrench", "card": "Card", "pivot": "Pivot"}
"""The paper's short task names."""
METHOD_LABELS = {
    "resgp": "Res-GP + constraints",
    "resgp_no_constraints": "Res-GP, no constraints",
    "hkvm": "HKVM",
    "dexpilot": "DexPilot",
    "joint": "Joint",
    "resgp_intent": "Res-GP + pinch intent",
    "resgp_grasp": "Res-GP + grasp intent",
}


@dataclass(frozen=True)
class TaskOutcome:
    task: str
    method: str
    score: float
    time_s: float | None
    reason: str
    realtime_factor: float
    video: str


def run_one(task_name: str, method: str, out: str, video: str) -> TaskOutcome:
    """One task with one method (in a worker process or this one); ``video`` is 'mp4', 'png' or ''."""
    from respilot.hands.robot import RobotHand
    from respilot.sim.record import save_sim_record
    from respilot.sim.run import run_task, task_calibration, task_pipeline
    from respilot.sim.tasks import get_task

    hand = RobotHand.load()
    task = get_task(task_name)
    base = "resgp" if method == "resgp_no_constraints" else method
    pipeline = task_pipeline(base, hand, task_calibration(hand))  # the calibration is fitted once per process
    observers: list[Any] = []
    path = ""
    if video:
        from respilot.sim.video import VideoRecorder

        path = str(Path(out) / "videos" / f"{task_name}_{method}.{video}")
        observers.append(VideoRecorder(path, fps=20, view="task", width=400, height=300))
    # the script's pedal presses, but not without constraints nor with pinch intent (run_task's default there)
    use_pedal = False if method == "resgp_no_constraints" else None
    run = run_task(task, pipeline, method=method, use_pedal=use_pedal, observers=observers)
    for observer in observers:
        observer.close()
    save_sim_record(run, Path(out) / "records" / f"{task_name}_{method}.npz", keypoint_names=hand.keypoint_names)
    return TaskOutcome(task_name, method, run.score.score, run.score.time_s, run.score.reason, run.realtime_factor, path)


def evaluate_tasks(
    out: str | Path,
    *,
    tasks: Sequence[str] | None = None,
    methods: Sequence[str] = TASK_METHODS,
    video: str = "mp4",
    jobs: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, dict[str, TaskOutcome]]:
    """Run and report every task with every method; returns outcomes by method, then task."""
    from respilot.sim.tasks import TASK_NAMES, get_task

    out = Path(out)
    task_names = tuple(tasks) if tasks else TASK_NAMES
    for name in task_names:
        get_task(name)  # unknown names fail before anything runs
    say = progress or (lambda text: None)
    pairs = [(task, method) for method in methods for task in task_names]
    jobs = max(
        1,
        min(jobs if jobs is not None else (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1), len(pairs)),
    )
    outcomes: dict[str, dict[str, TaskOutcome]] = {method: {} for method in methods}

    def take(outcome: TaskOutcome) -> None:
        outcomes[outcome.method][outcome.task] = outcome
        time_text = "-" if outcome.time_s is None else f"{outcome.time_s:.1f} s"
        say(f"{outcome.task:7s} {outcome.method:21s} score {outcome.score:g} ({time_text}): {outcome.reason}")

    if jobs == 1:
        for task, method in pairs:
            take(run_one(task, method, str(out), video))
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(run_one, task, method, str(out), video) for task, method in pairs]
            for future in futures:
                take(future.result())
    write_task_report(outcomes, out, task_names)
    return outcomes


def tasks_json(outcomes: dict[str, dict[str, TaskOutcome]]) -> dict[str, Any]:
    return {
        "results": {
            method: {task: {"score": o.score, "time_s": o.time_s} for task, o in by_task.items()}
            for method, by_task in outcomes.items()
        }
    }


def write_task_report(outcomes: dict[str, dict[str, TaskOutcome]], out: Path, task_names: Sequence[str]) -> None:
    """``tasks.json``, ``tasks.md`` and ``tasks.png`` in ``out``."""
    from respilot.sim.tasks import get_task

    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "tasks.json", json.dumps(tasks_json(outcomes), indent=2) + "\n")
    header = "| method | " + " | ".join(TASK_LABELS.get(t, t) for t in task_names) + " | total |"
    lines = [
        "# End-to-end tasks in simulation",
        "",
        "Score per task (1 success, 0.5 final state with a task constraint violated, 0 fail) and completion time "
        "(simulated seconds from the script's start). Every method plays the same scripts; `resgp_no_constraints` "
        "plays them without the pedal presses, `resgp_intent` and `resgp_grasp` without them too (pinch intent engages "
        "the constraints).",
        "",
        header,
        "|" + "---|" * (len(task_names) + 2),
    ]
    for method, by_task in outcomes.items():
        cells = []
        for task in task_names:
            outcome = by_task.get(task)
            if outcome is None:
                cells.append("")
                continue
            cells.append(f"{outcome.score:g}" + ("" if outcome.time_s is None else f" ({outcome.time_s:.1f} s)"))
        total = sum(o.score for o in by_task.values())
        lines.append(f"| {METHOD_LABELS.get(method, method)} | " + " | ".join(cells) + f" | {total:g} |")
    lines += ["", "The tasks: " + "; ".join(get_task(t).title for t in task_names) + ".", ""]
    lines += ["## What each detector saw", ""]
    for method, by_task in outcomes.items():
        for task in task_names:
            if task in by_task:
                outcome = by_task[task]
                video = f" ([video]({Path(outcome.video).relative_to(out)}))" if outcome.video else ""
                lines.append(f"- {task}, {method}: {outcome.score:g}: {outcome.reason}{video}")
    speeds = [o.realtime_factor for by_task in outcomes.values() for o in by_task.values()]
    if speeds:
        speeds.sort()
        lines += ["", f"Simulation speed: median {speeds[len(speeds) // 2]:.1f} simulated seconds per wall second."]
    lines += ["", "![task scores](tasks.png)", ""]
    write_text_atomic(out / "tasks.md", "\n".join(lines) + "\n")
    plot_task_scores(outcomes, out / "tasks.png", task_names)


def plot_task_scores(outcomes: dict[str, dict[str, TaskOutcome]], path: Path, task_names: Sequence[str]) -> None:
    """Grouped bars: one group per task, one bar per method (the paper's task figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from respilot.io.atomic import write_atomic

    methods = list(outcomes)
    x = np.arange(len(task_names))
    width = 0.8 / max(len(methods), 1)
    colours = ["#2a7f62", "#8fd0b5", "#c0504d", "#e39b45", "#6c7a89", "#4f6fb0", "#9b6fb8"]
    fig, ax = plt.subplots(figsize=(9, 3.6), dpi=130)
    for i, method in enumerate(methods):
        scores = [outcomes[method][t].score if t in outcomes[method] else 0.0 for t in task_names]
        centres = x + (i - (len(methods) - 1) / 2) * width
        ax.bar(centres, scores, width, label=METHOD_LABELS.get(method, method), color=colours[i % len(colours)])
        for centre, score in zip(centres, scores, strict=True):  # the value on each bar (a 0 is otherwise invisible)
            ax.text(centre, score + 0.02, f"{score:g}", ha="center", va="bottom", fontsize=6.5, color="#333333")
    ax.set_xticks(x, [TASK_LABELS.get(t, t) for t in task_names])
    ax.set_ylim(0, 1.1)
    ax.set_yticks([0, 0.5, 1])
    ax.set_ylabel("score")
    ax.set_title("Simulated end-to-end tasks (same scripted operator for every method)")
    ax.legend(fontsize=7, ncol=len(methods), loc="upper center", bbox_to_anchor=(0.5, -0.12), frameon=False)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    write_atomic(path, lambda file: fig.savefig(file, format="png"))
    plt.close(fig)
