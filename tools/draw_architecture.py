"""Draw docs/architecture.png: respilot's packages in layers (imports point down) and the data path.

python tools/draw_architecture.py [--out docs/architecture.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

CORE = "#dbe9f6"
ABOVE = "#fde9d0"
DATA = "#e3f2df"
EDGE = "#4a5a6a"

# (label, detail, x, y, width, colour); y grows upward, one layer per row
LAYERS = [
    ("cli/", "one module per command: retarget, calibrate, teleop (--sim), evaluate, demo, bench", 0.5, 9.0, 9.0, ABOVE),
    ("evaluation/", "workspace + tasks, tables, figures", 0.5, 7.9, 2.9, ABOVE),
    ("sim/", "MuJoCo hand, PD, task scenes,\nscripts, rendering (-> sink)", 3.5, 7.9, 3.0, ABOVE),
    ("bench/", "retargeting, pipeline,\nloop and sim benchmarks", 6.6, 7.9, 2.9, ABOVE),
    ("factory.py", "settings (+ a calibration) -> a retargeter or a pipeline: the one factory", 0.5, 6.8, 9.0, ABOVE),
    ("calibration/", "pose library, base labels, datasets, GP fit, the calibration file", 0.5, 5.7, 9.0, ABOVE),
    ("pipeline/", "Algorithm 2, retargeting worker, control loop, controller + filter, sinks", 0.5, 4.6, 9.0, CORE),
    ("retarget/", "contract, vector_matching/ (HKVM, DexPilot), IK, Joint, residual + anchors, learned", 0.5, 3.5, 9.0, CORE),
    ("residual/", "ResidualModel: GP, NN (+ torch training)", 0.5, 2.4, 3.6, CORE),
    ("io/", "toggles, pedals, recordings", 4.2, 2.4, 2.5, CORE),
    ("constraints/", "eq. 5 projection", 6.8, 2.4, 2.7, CORE),
    ("hands/", "RobotHand on Pinocchio, the human hand model and its inverse, human poses", 0.5, 1.3, 9.0, CORE),
    (
        "config/  gp/  optim/  frames  glove",
        "settings schema + presets, ICM GP, solvers, HandFrame, glove layout",
        0.5,
        0.2,
        9.0,
        CORE,
    ),
]

PATH = [
    ("source", "glove, camera,\nreplay"),
    ("HandFrame", "angles and/or\nkeypoints (palm)"),
    ("base", "HKVM, DexPilot,\nIK, Joint"),
    ("+ residual", "GP or NN rows\n(anchored basin)"),
    ("constraints", "R_c from pedals,\nd = 1 cm"),
    ("worker", "own thread,\nnewest frame wins"),
    ("controller", "300 Hz filter,\nstale hold, limits"),
    ("sink", "robot, simulated\nhand, recording"),
]


def box(axes, x, y, w, h, colour, title, detail) -> None:  # type: ignore[no-untyped-def]
    axes.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.02,rounding_size=0.08", fc=colour, ec=EDGE, lw=1.0))
    axes.text(x + 0.12, y + h - 0.28, title, fontsize=10, weight="bold", va="center", family="monospace")
    axes.text(x + 0.12, y + 0.25, detail, fontsize=7.5, va="center", color="#333333")


def draw(out: Path) -> None:
    figure = Figure(figsize=(11, 10.2), dpi=110)
    FigureCanvasAgg(figure)
    top = figure.add_axes((0.02, 0.80, 0.96, 0.16))
    top.set_xlim(0, len(PATH) * 1.25)
    top.set_ylim(-0.1, 1.6)
    top.axis("off")
    top.set_title("The data path (one frame)", fontsize=12, loc="left")
    for i, (name, detail) in enumerate(PATH):
        x = i * 1.25 + 0.05
        top.add_patch(FancyBboxPatch((x, 0.2), 1.0, 1.0, boxstyle="round,pad=0.02,rounding_size=0.08", fc=DATA, ec=EDGE))
        top.text(x + 0.5, 0.95, name, ha="center", fontsize=9.5, weight="bold")
        top.text(x + 0.5, 0.5, detail, ha="center", va="center", fontsize=7.2)
        if i:
            top.add_patch(FancyArrowPatch((x - 0.22, 0.7), (x - 0.02, 0.7), arrowstyle="-|>", mutation_scale=12, color=EDGE))
    for after, label in ((3, "q_d"), (4, "q_c"), (6, "command")):
        top.text((after + 1) * 1.25 - 0.06, 0.02, label, ha="center", fontsize=8.5, color=EDGE, style="italic")

    axes = figure.add_axes((0.02, 0.02, 0.96, 0.74))
    axes.set_xlim(0, 10)
    axes.set_ylim(0, 10.4)
    axes.axis("off")
    axes.set_title(
        "Packages: each imports only those below it (the core never imports calibration, evaluation or the CLI)",
        fontsize=11,
        loc="left",
    )
    for title, detail, x, y, w, colour in LAYERS:
        box(axes, x, y, w, 0.95, colour, title, detail)
    axes.add_patch(FancyArrowPatch((9.8, 9.9), (9.8, 0.3), arrowstyle="-|>", mutation_scale=16, color=EDGE, lw=1.5))
    axes.text(9.72, 4.8, "imports", rotation=90, ha="right", va="center", fontsize=9, color=EDGE)
    axes.text(
        0.5,
        10.15,
        "orange: above the core (may read calibration files, train networks)   blue: the core "
        "(errors and progress, used by all, not drawn)",
        fontsize=8.5,
        color="#333333",
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, format="png")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "architecture.png")
    draw(parser.parse_args().out)
