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
ROW_Y = [round(0.2 + 1.1 * (10 - row), 2) for row in range(11)]  # one layer per row, top to bottom

# (label, detail, x, row, width, colour)
_LAYERS = [
    ("cli/", "one module per command: calibrate (--source), teleop (--sim, --source), track, replay, ...", 0.5, 0, 9.0, ABOVE),
    ("evaluation/", "workspace + tasks,\ntables, figures", 0.5, 1, 2.9, ABOVE),
    ("bench/", "retargeting, pipeline, loop,\nsim and transport benchmarks", 3.5, 1, 3.0, ABOVE),
    ("view/", "the live view in the\nbrowser (viser)", 6.6, 1, 2.9, ABOVE),
    ("sim/", "MuJoCo hand, PD, task scenes,\nscripts, rendering (-> sink)", 0.5, 2, 4.4, ABOVE),
    ("live/", "glove sources: Manus\nROS 2, JSON lines", 5.0, 2, 2.2, ABOVE),
    ("track/", "MediaPipe in its\nown env + process", 7.3, 2, 2.2, ABOVE),
    ("factory.py", "settings (+ a calibration) -> a retargeter or a pipeline: the one factory", 0.5, 3, 9.0, ABOVE),
    ("calibration/", "pose library, base labels, datasets, GP fit, guided calibration, the calibration file", 0.5, 4, 9.0, ABOVE),
    ("transport/", "Zenoh keys, messages, sources and sinks, ROS 2 CDR + graph", 0.5, 5, 5.9, ABOVE),
    ("recording/", "MCAP (ROS 2), HDF5", 6.5, 5, 3.0, ABOVE),
    ("pipeline/", "Algorithm 2, retargeting worker, control loop, controller + filter, sinks", 0.5, 6, 9.0, CORE),
    ("retarget/", "contract, vector_matching/ (HKVM, DexPilot), IK, Joint, residual + anchors, learned", 0.5, 7, 9.0, CORE),
    ("residual/", "ResidualModel: GP, NN (+ torch training)", 0.5, 8, 3.6, CORE),
    ("io/", "toggles, pedals, recordings,\nlive frame buffer", 4.2, 8, 2.5, CORE),
    ("constraints/", "eq. 5 projection", 6.8, 8, 2.7, CORE),
    ("hands/", "RobotHand on Pinocchio, the human hand model and its inverse, human poses", 0.5, 9, 9.0, CORE),
    ("config/  gp/  optim/  frames  glove", "settings schema + presets, ICM GP, solvers, HandFrame, glove", 0.5, 10, 9.0, CORE),
]
LAYERS = [(title, detail, x, ROW_Y[row], w, colour) for title, detail, x, row, w, colour in _LAYERS]

PATH = [
    ("source", "glove, camera,\nreplay (Zenoh)"),
    ("HandFrame", "angles and/or\nkeypoints (palm)"),
    ("base", "HKVM, DexPilot,\nIK, Joint"),
    ("+ residual", "GP or NN rows\n(anchored basin)"),
    ("constraints", "R_c from pedals,\nd = 1 cm"),
    ("worker", "own thread,\nnewest frame wins"),
    ("controller", "300 Hz filter,\nstale hold, limits"),
    ("sink", "Zenoh / ROS 2,\nsim hand, MCAP"),
]


def box(axes, x, y, w, h, colour, title, detail) -> None:  # type: ignore[no-untyped-def]
    axes.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.02,rounding_size=0.08", fc=colour, ec=EDGE, lw=1.0))
    axes.text(x + 0.12, y + h - 0.28, title, fontsize=10, weight="bold", va="center", family="monospace")
    axes.text(x + 0.12, y + 0.25, detail, fontsize=7.5, va="center", color="#333333")


def draw(out: Path) -> None:
    figure = Figure(figsize=(11, 12.2), dpi=110)
    FigureCanvasAgg(figure)
    top = figure.add_axes((0.02, 0.835, 0.96, 0.135))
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

    axes = figure.add_axes((0.02, 0.02, 0.96, 0.79))
    axes.set_xlim(0, 10)
    axes.set_ylim(0, 12.6)
    axes.axis("off")
    axes.set_title(
        "Packages: each imports only those below it (the core never imports calibration, evaluation or the CLI)",
        fontsize=11,
        loc="left",
    )
    for title, detail, x, y, w, colour in LAYERS:
        box(axes, x, y, w, 0.95, colour, title, detail)
    axes.add_patch(FancyArrowPatch((9.8, 12.0), (9.8, 0.3), arrowstyle="-|>", mutation_scale=16, color=EDGE, lw=1.5))
    axes.text(9.72, 5.4, "imports", rotation=90, ha="right", va="center", fontsize=9, color=EDGE)
    axes.text(
        0.5,
        12.35,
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
