"""The paper's timing figure from a benchmark report: median time per stage of each pipeline case."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from respilot.bench.pipeline_cases import PIPELINE_CASES
from respilot.io.atomic import write_atomic

__all__ = ["plot_pipeline_timing"]


def plot_pipeline_timing(report: dict[str, Any], path: str | Path) -> Path | None:
    """The paper's timing figure: median time per stage for each pipeline case, as a stacked bar PNG.

    Returns the path, or None when the report has no pipeline results or matplotlib is missing.
    """
    cases = [name for name in PIPELINE_CASES if name in report["results"]]
    if not cases:
        return None
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        return None
    labels = {"base": "HKVM", "residual": "residual GPs", "constraint": "constraint projection", "toggles": "toggles"}
    figure = Figure(figsize=(7, 4), dpi=120)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot(1, 1, 1)
    bottom = np.zeros(len(cases))
    for stage in ("base", "residual", "constraint", "toggles"):
        values = np.array([report["results"][c]["stage_median_ms"][stage] for c in cases])
        axes.bar(range(len(cases)), values, bottom=bottom, label=labels[stage])
        bottom += values
    for i, case in enumerate(cases):
        result = report["results"][case]
        axes.text(
            i,
            bottom[i],
            f"median {result['median_ms']:.2f} ms\np99 {result['p99_ms']:.2f} ms",
            ha="center",
            va="bottom",
            fontsize=8,
        )
    axes.set_xticks(range(len(cases)), ["R_c = {}", "R_c = {index}", "R_c = {index, middle}"][: len(cases)])
    axes.set_ylabel("median time per frame [ms]")
    axes.set_ylim(0, max(bottom) * 1.35)
    axes.set_title("Res-GP pipeline per frame (Algorithm 2), by stage")
    axes.legend(loc="upper left", fontsize=8)
    figure.tight_layout()
    target = Path(path)
    write_atomic(target, lambda file: figure.savefig(file, format="png"))
    return target
