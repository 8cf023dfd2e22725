"""Sweep results: collect every job's summary.json into sweep_summary.csv/.md and sweep plots.

Each job writes its own summary.json; :func:`collect` reads them back from the sweep directory
(the callback that calls it at the end of a multirun is :mod:`slcli.app.sweep_callback`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from slcli.files import write_text_atomic

LIST_KEYS = ("cable_force_final_N", "lqr_gain")


def _parse_override(text: str) -> tuple[str, Any]:
    key, _, value = text.partition("=")
    key = key.lstrip("+~")
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError:
        parsed = value
    return key, parsed if isinstance(parsed, int | float | str | bool) else value


def collect(sweep_dir: Path) -> pd.DataFrame:
    """One row per job directory: job number, its overrides, then its summary metrics."""
    rows = []
    for job_dir in sorted(
        (d for d in sweep_dir.iterdir() if d.is_dir() and d.name.isdigit()),
        key=lambda d: int(d.name),
    ):
        row: dict[str, Any] = {"job": int(job_dir.name)}
        overrides = job_dir / ".hydra" / "overrides.yaml"
        if overrides.exists():
            for item in yaml.safe_load(overrides.read_text()) or []:
                key, value = _parse_override(str(item))
                if not key.startswith("hydra.") and key != "sweep":
                    row[key] = value
        summary_path = job_dir / "summary.json"
        if summary_path.exists():
            summary = json.loads(summary_path.read_text())
            row.update({k: v for k, v in summary.items() if k not in LIST_KEYS})
        else:
            row.update({"status": "error", "status_reason": "job wrote no summary.json"})
        rows.append(row)
    table = pd.DataFrame(rows)
    for column in table.columns:  # whole-number columns stay whole (pandas makes them float
        values = [row[column] for row in rows if row.get(column) is not None]  # around gaps)
        if values and all(isinstance(v, int) and not isinstance(v, bool) for v in values):
            table[column] = table[column].astype("Int64")
    columns = [str(c) for c in table.columns]
    first = [c for c in columns if c == "job" or "." in c]
    first += [c for c in ("status", "status_reason") if c in columns]
    return table[first + [c for c in columns if c not in first]]


def markdown_table(table: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table (numbers to 4 significant digits)."""

    def cell(value: Any) -> str:
        if value is pd.NA:
            return ""
        return f"{value:.4g}" if isinstance(value, float) else str(value).replace("|", "\\|")

    header = "| " + " | ".join(map(str, table.columns)) + " |"
    rule = "|" + "|".join("---" for _ in table.columns) + "|"
    body = ["| " + " | ".join(cell(v) for v in row) + " |" for row in table.itertuples(index=False)]
    return "\n".join([header, rule, *body]) + "\n"


def write_sweep_outputs(sweep_dir: Path, plots: list[dict[str, Any]]) -> pd.DataFrame:
    table = collect(sweep_dir)
    write_text_atomic(sweep_dir / "sweep_summary.csv", table.to_csv(index=False))
    write_text_atomic(sweep_dir / "sweep_summary.md", markdown_table(table))
    if plots and not table.empty:
        from slcli.analysis.sweep_plots import (  # lazy: matplotlib
            panel_table,
            plot_sweep_heatmap,
            plot_sweep_line,
            plot_sweep_panels,
        )

        for spec in plots:
            x, metric = spec["x"], spec["metric"]
            if x not in table or metric not in table:
                continue
            out = sweep_dir / f"{spec.get('name', metric)}.png"
            title = spec.get("title", "")
            if spec.get("panels") and spec["panels"] in table:
                interval = (spec["low"], spec["high"]) if "low" in spec and "high" in spec else None
                options = {
                    "panels": spec["panels"],
                    "group": spec.get("group"),
                    "interval": interval,
                }
                plot_sweep_panels(table, x, metric, out, title=title, **options)
                text = panel_table(table, x, metric, **options)
                write_text_atomic(out.with_suffix(".md"), f"# {title or metric}\n\n{text}")
            elif spec.get("y") and spec["y"] in table:
                plot_sweep_heatmap(table, x, spec["y"], metric, out, title=title)
            else:
                plot_sweep_line(table, x, metric, out, title=title, group=spec.get("group"))
    return table
