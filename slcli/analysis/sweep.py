"""Sweep results: collect every job's summary.json into sweep_summary.csv/.md and sweep plots,
and the line a sweep prints for each finished job.

Each job writes its own summary.json; :func:`collect` reads them back from the sweep directory
(the callback that calls it at the end of a multirun is :mod:`slcli.app.sweep_callback`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from slcli.files import write_text_atomic

LIST_KEYS = ("cable_force_final_N", "lqr_gain")
#: The metrics a sweep's table shows right after the swept values and the status.
HEADLINE_METRICS = (
    "pos_err_rms_m", "pos_err_max_m", "pos_err_final_m", "att_err_rms_deg", "att_err_max_deg",
    "settled", "settling_time_s", "separation_min_m", "separation_violation_max_pct",
    "cable_tension_min_N", "thrust_ratio_max", "qp_failures",
)  # fmt: skip
#: The two a sweep prints for each finished job: (summary key, label, unit).
LINE_METRICS = (
    ("pos_err_rms_m", "pos err RMS", "m"),
    ("separation_violation_max_pct", "max separation violation", "%"),
)


def _parse_override(text: str) -> tuple[str, Any]:
    key, _, value = text.partition("=")
    key = key.lstrip("+~")
    try:
        parsed = yaml.safe_load(value)
    except yaml.YAMLError:
        parsed = value
    return key, parsed if isinstance(parsed, int | float | str | bool) else value


def job_values(overrides: Iterable[str]) -> dict[str, Any]:
    """Key -> value of a job's overrides (without ``hydra.`` keys and the ``sweep`` group)."""
    values = dict(_parse_override(str(item)) for item in overrides)
    return {k: v for k, v in values.items() if not k.startswith("hydra.") and k != "sweep"}


def swept_keys(jobs: Sequence[Mapping[str, Any]]) -> list[str]:
    """The override keys whose values differ between ``jobs`` (or that some jobs lack), in the
    order they first appear; every key when there is one job (nothing to compare)."""
    keys = list(dict.fromkeys(key for job in jobs for key in job))
    if len(jobs) <= 1:
        return keys
    return [key for key in keys if len({repr(job.get(key, _ABSENT)) for job in jobs}) > 1]


_ABSENT = object()


def job_line(index: int, values: Mapping[str, Any], swept: Sequence[str], summary: Any) -> str:
    """One line for a finished job: its number and swept values, its status (and reason) and
    the two :data:`LINE_METRICS`; ``summary`` is its summary.json object (None: it wrote none)."""
    named = " ".join(f"{key}={values[key]}" for key in swept if key in values)
    head = f"job {index}" + (f" {named}" if named else "")
    if not isinstance(summary, dict):
        return f"{head}: error (the job wrote no summary.json)"
    status, reason = summary.get("status", "unknown"), summary.get("status_reason")
    parts = [f"{status} ({reason})" if reason else str(status)]
    for key, label, unit in LINE_METRICS:
        value = summary.get(key)
        if isinstance(value, int | float) and not isinstance(value, bool):
            parts.append(f"{label} {value:.3g} {unit}")
    return f"{head}: " + ", ".join(parts)


def collect(sweep_dir: Path) -> pd.DataFrame:
    """One row per job directory: the swept values, the job number, its status and the
    :data:`HEADLINE_METRICS`, then its other overrides and metrics."""
    rows = []
    jobs = []
    for job_dir in sorted(
        (d for d in sweep_dir.iterdir() if d.is_dir() and d.name.isdigit()),
        key=lambda d: int(d.name),
    ):
        overrides = job_dir / ".hydra" / "overrides.yaml"
        values = (
            job_values(yaml.safe_load(overrides.read_text()) or []) if overrides.exists() else {}
        )
        jobs.append(values)
        row: dict[str, Any] = {"job": int(job_dir.name), **values}
        summary_path = job_dir / "summary.json"
        if summary_path.exists():
            summary = json.loads(summary_path.read_text())
            row.update({k: v for k, v in summary.items() if k not in LIST_KEYS})
        else:
            row.update({"status": "error", "status_reason": "job wrote no summary.json"})
        rows.append(row)
    table = pd.DataFrame(rows)
    for column in table.columns:  # whole-number columns stay whole (pandas makes them float
        given = [row[column] for row in rows if row.get(column) is not None]  # around gaps)
        if given and all(isinstance(v, int) and not isinstance(v, bool) for v in given):
            table[column] = table[column].astype("Int64")
    columns = [str(c) for c in table.columns]
    leading = [*swept_keys(jobs), "job", "status", "status_reason", *HEADLINE_METRICS]
    first = [c for c in dict.fromkeys(leading) if c in columns]
    return table[first + [c for c in columns if c not in first]]


def markdown_table(table: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table (numbers to 4 significant digits; no value: empty)."""

    def cell(value: Any) -> str:
        if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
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
