"""Tables 1 and 2 of the paper (workspace per operator and mean), as Markdown, CSV, JSON and a chart."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from respilot.evaluation.workspace_eval import LABELS, METHODS
from respilot.io.atomic import write_atomic, write_text_atomic


def table_rows(evaluations: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows ``operator, method, joint_rad4, fingertip_cm3`` for every operator, then ``mean`` rows."""
    methods = [m for m in METHODS if all(m in e["results"] for e in evaluations)]
    rows = [
        {
            "operator": e["operator"],
            "method": m,
            "joint_rad4": e["results"][m]["joint_rad4"],
            "fingertip_cm3": e["results"][m]["fingertip_cm3"],
        }
        for e in evaluations
        for m in methods
    ]
    for m in methods:
        rows.append(
            {
                "operator": "mean",
                "method": m,
                "joint_rad4": float(np.mean([e["results"][m]["joint_rad4"] for e in evaluations])),
                "fingertip_cm3": float(np.mean([e["results"][m]["fingertip_cm3"] for e in evaluations])),
            }
        )
    return rows


def summary(evaluations: list[dict[str, Any]]) -> dict[str, Any]:
    """Res-GP against HKVM and against the best other method, per operator and on the mean."""
    rows = table_rows(evaluations)
    out: dict[str, Any] = {"per_operator": {}}
    for operator in [e["operator"] for e in evaluations] + ["mean"]:
        values = {r["method"]: r for r in rows if r["operator"] == operator}
        if "resgp" not in values:
            continue
        entry = {}
        for metric in ("joint_rad4", "fingertip_cm3"):
            others = {m: v[metric] for m, v in values.items() if m != "resgp"}
            best = max(others, key=others.get) if others else None  # type: ignore[arg-type]
            entry[metric] = {
                "resgp": values["resgp"][metric],
                "resgp_over_hkvm": values["resgp"][metric] / values["hkvm"][metric] if "hkvm" in values else None,
                "best_other": best,
                "resgp_over_best_other": values["resgp"][metric] / others[best] if best else None,
                "resgp_highest": bool(best is None or values["resgp"][metric] > others[best]),
            }
        out["per_operator"][operator] = entry
    out["resgp_highest_everywhere"] = all(
        e[m]["resgp_highest"]
        for name, e in out["per_operator"].items()
        if name != "mean"
        for m in ("joint_rad4", "fingertip_cm3")
    )
    return out


def markdown_tables(evaluations: list[dict[str, Any]]) -> str:
    rows = table_rows(evaluations)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    operators = [e["operator"] for e in evaluations]
    lines = ["## Table 1: reachable workspace per operator (J: joint rad^4, F: fingertip cm^3)", ""]
    header = "| Method | " + " | ".join(f"{o} J | {o} F" for o in operators) + " |"
    lines += [header, "|---|" + "---:|---:|" * len(operators)]
    for m in methods:
        cells = []
        for o in operators:
            row = next(r for r in rows if r["operator"] == o and r["method"] == m)
            cells += [f"{row['joint_rad4']:.4f}", f"{row['fingertip_cm3']:.1f}"]
        lines.append(f"| {LABELS[m]} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Table 2: mean over operators",
        "",
        "| Method | Joint workspace (rad^4) | Fingertip workspace (cm^3) |",
        "|---|---:|---:|",
    ]
    for row in (r for r in rows if r["operator"] == "mean"):
        lines.append(f"| {LABELS[row['method']]} | {row['joint_rad4']:.4f} | {row['fingertip_cm3']:.1f} |")
    info = summary(evaluations)
    mean = info["per_operator"].get("mean")
    if mean:
        lines += ["", "## Res-GP against the others", ""]
        for metric, name in (("joint_rad4", "joint"), ("fingertip_cm3", "fingertip")):
            e = mean[metric]
            parts = []
            if e["resgp_over_hkvm"] is not None:
                parts.append(f"Res-GP / HKVM = {e['resgp_over_hkvm']:.2f} (paper: {1.18 if name == 'joint' else 1.39})")
            if e["best_other"] is not None:
                parts.append(f"Res-GP / best other ({LABELS[e['best_other']]}) = {e['resgp_over_best_other']:.2f}")
            if parts:
                lines.append(f"- {name}: " + ", ".join(parts))
        lines.append(
            f"- Res-GP highest for every operator on both metrics: {'yes' if info['resgp_highest_everywhere'] else 'no'}"
        )
        for operator, entry in info["per_operator"].items():
            if operator == "mean":
                continue
            for metric in ("joint_rad4", "fingertip_cm3"):
                if not entry[metric]["resgp_highest"]:
                    lines.append(f"  - {operator}: {LABELS[entry[metric]['best_other']]} exceeds Res-GP on {metric}")
    return "\n".join(lines) + "\n"


def write_workspace_report(evaluations: list[dict[str, Any]], out_dir: str | Path) -> list[Path]:
    """Write workspace.md, workspace.csv, workspace.json and workspace.png into ``out_dir``."""
    out = Path(out_dir)
    rows = table_rows(evaluations)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=["operator", "method", "joint_rad4", "fingertip_cm3"], lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    paths = [out / "workspace.md", out / "workspace.csv", out / "workspace.json"]
    write_text_atomic(paths[0], markdown_tables(evaluations))
    write_text_atomic(paths[1], buffer.getvalue())
    write_text_atomic(paths[2], json.dumps({"evaluations": evaluations, "summary": summary(evaluations)}, indent=1) + "\n")
    chart = plot_workspace(rows, out / "workspace.png")
    return [*paths, *([chart] if chart else [])]


def plot_workspace(rows: list[dict[str, Any]], path: Path) -> Path | None:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        return None
    mean = [r for r in rows if r["operator"] == "mean"]
    figure = Figure(figsize=(10, 4), dpi=120)
    FigureCanvasAgg(figure)
    for k, (metric, unit) in enumerate(
        (("joint_rad4", "joint workspace [rad^4]"), ("fingertip_cm3", "fingertip workspace [cm^3]"))
    ):
        axes = figure.add_subplot(1, 2, k + 1)
        values = [r[metric] for r in mean]
        colours = ["tab:green" if r["method"] == "resgp" else "tab:grey" for r in mean]
        axes.bar(range(len(mean)), values, color=colours)
        axes.set_xticks(range(len(mean)), [LABELS[r["method"]].replace(" (ours)", "") for r in mean], rotation=40, ha="right")
        axes.set_ylabel(unit)
        axes.set_title(f"mean over {len({r['operator'] for r in rows}) - 1} operators")
    figure.tight_layout()
    write_atomic(path, lambda file: figure.savefig(file, format="png"))
    return path
