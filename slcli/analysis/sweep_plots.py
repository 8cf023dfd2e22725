"""Sweep plots: a metric against one swept value (lines, one per group) or two (a heat map);
failed jobs are marked. Same conventions as :mod:`slcli.outputs.figures.run`."""

from __future__ import annotations

import itertools
import textwrap
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from slcli.outputs.figures.common import (  # noqa: E402
    BAD_COLOR,
    distinct_colors,
    new_figure,
    quantity_label,
    save_figure,
)

FloatArray = NDArray[np.float64]


#: Characters of a 12-pt title per inch of figure width (DejaVu Sans, with a margin).
CHARS_PER_INCH = 9.5


def _status_series(df: pd.DataFrame, status_col: str | None) -> pd.Series:
    """Status strings per row ("ok" when there is no status column; "missing" for NaN)."""
    if status_col is None or status_col not in df.columns:
        return pd.Series("ok", index=df.index, dtype=object)
    return df[status_col].fillna("missing").astype(str)


def _axis_positions(values: pd.Series) -> tuple[FloatArray, list[Any] | None]:
    """Numeric x positions, plus the category labels when ``values`` is not numeric."""
    if pd.api.types.is_numeric_dtype(values):
        return values.to_numpy(dtype=float), None
    labels = values.astype(str)
    cats: list[Any] = sorted(set(labels))
    lookup = {c: float(k) for k, c in enumerate(cats)}
    return np.asarray(labels.map(lookup), dtype=float), cats


def _sorted_unique(values: pd.Series) -> list[Any]:
    """Distinct non-null values, sorted naturally (numbers numerically), else by text."""
    uniq = values.dropna().unique().tolist()
    try:
        return sorted(uniq)
    except TypeError:
        return sorted(uniq, key=str)


def _fmt_tick(value: Any) -> str:
    if isinstance(value, float | np.floating):
        return f"{value:g}"
    return str(value)


def plot_sweep_line(
    df: pd.DataFrame,
    x: str,
    metric: str,
    out_path: Path,
    *,
    title: str = "",
    group: str | None = None,
) -> Path:
    """Metric vs one swept parameter, one line per ``group`` value (report-style sweep plot).

    Points whose ``status`` is not ``"ok"`` get a red cross and their status text (they are not
    joined into the line); rows with a NaN metric (failed jobs) appear as red triangles on the
    bottom edge, labelled with their status. Non-numeric ``x`` is treated as categories.
    """
    fig = new_figure(5.0, 8.0)
    ax = fig.subplots()
    status = _status_series(df, "status")
    xs, cats = _axis_positions(df[x]) if len(df) else (np.zeros(0), None)
    ys = pd.to_numeric(df[metric], errors="coerce").to_numpy(dtype=float) if len(df) else xs
    groups: list[tuple[Any, NDArray[np.bool_]]] = [(None, np.ones(len(df), dtype=bool))]
    if group is not None and group in df.columns and len(df):
        groups = [
            (g, (df[group] == g).to_numpy(dtype=bool, na_value=False))
            for g in _sorted_unique(df[group])
        ]
    ok = (status == "ok").to_numpy(dtype=bool, na_value=False)  # a nullable column: NA is not ok
    finite = np.isfinite(ys)
    group_colors = distinct_colors(len(groups))
    for k, (g, sel) in enumerate(groups):
        line = sel & ok & finite
        if not line.any():
            continue
        order = np.argsort(xs[line], kind="stable")
        label = metric if g is None else f"{group} = {g}"
        ax.plot(
            xs[line][order], ys[line][order], "o-", color=group_colors[k], ms=4, lw=1.3, label=label
        )
    bad = ~ok & finite
    if bad.any():
        ax.plot(
            xs[bad],
            ys[bad],
            "X",
            color=BAD_COLOR,
            ms=9,
            mec="k",
            mew=0.5,
            label="status ≠ ok",
            zorder=5,
        )
        for xv, yv, s in zip(xs[bad], ys[bad], status[bad], strict=True):
            ax.annotate(
                s, (xv, yv), xytext=(4, 4), textcoords="offset points", fontsize=7, color=BAD_COLOR
            )
    nan_rows = ~finite
    if nan_rows.any():
        ax.plot(
            xs[nan_rows],
            np.full(int(nan_rows.sum()), 0.02),
            "v",
            color=BAD_COLOR,
            ms=7,
            transform=ax.get_xaxis_transform(),
            label="no value (NaN)",
            clip_on=False,
        )
        for xv, st in zip(xs[nan_rows], status[nan_rows], strict=True):
            ax.annotate(
                st if st != "ok" else "NaN",
                (xv, 0.02),
                xycoords=ax.get_xaxis_transform(),
                xytext=(4, 4),
                textcoords="offset points",
                fontsize=7,
                color=BAD_COLOR,
            )
    if not finite.any():
        ax.text(0.5, 0.5, "no finite values", transform=ax.transAxes, ha="center", va="center")
    if cats is not None:
        ax.set_xticks(range(len(cats)), cats, rotation=30, ha="right")
    ax.set_xlabel(x if cats is not None else quantity_label(x))
    ax.set_ylabel(quantity_label(metric))
    ax.grid(True, alpha=0.35)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")
    ax.set_title(title or f"{metric} vs {x}")
    return save_figure(fig, Path(out_path), 110)


def plot_sweep_heatmap(
    df: pd.DataFrame,
    x: str,
    y: str,
    metric: str,
    out_path: Path,
    *,
    title: str = "",
    status_col: str = "status",
) -> Path:
    """Heat map of ``metric`` over ``x`` x ``y`` (mean over repeated cells), values annotated.

    Cells where any job's status is not ``"ok"`` are hatched and marked with "✗ <status>";
    cells with no finite value are grey.
    """
    data = df.copy()
    data["_metric"] = pd.to_numeric(data[metric], errors="coerce") if len(data) else []
    data["_status"] = _status_series(data, status_col)
    data["_bad"] = data["_status"] != "ok"
    xs = _sorted_unique(data[x]) if len(data) else []
    ys = _sorted_unique(data[y]) if len(data) else []
    cells = data.groupby([y, x], sort=True)
    values = cells["_metric"].mean().unstack(x).reindex(index=ys, columns=xs) if xs else None
    grid = np.full((len(ys), len(xs)), np.nan) if values is None else values.to_numpy(float)
    bad_status: dict[tuple[Any, Any], str] = {}
    present: set[tuple[Any, Any]] = set()
    for (yv, xv), rows in cells:
        present.add((yv, xv))
        if rows["_bad"].any():
            bad_status[(yv, xv)] = str(rows.loc[rows["_bad"], "_status"].iloc[0])

    fig = new_figure(max(3.5, 0.55 * len(ys) + 2.0), max(5.0, 0.9 * len(xs) + 2.5))
    ax = fig.subplots()
    ax.set_facecolor("0.85")
    finite = grid[np.isfinite(grid)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if vmax <= vmin:
        vmin, vmax = vmin - 0.5, vmax + 0.5
    norm = Normalize(vmin=vmin, vmax=vmax)
    cmap = matplotlib.colormaps["viridis"]
    shown = grid if grid.size else np.full((1, 1), np.nan)  # empty table: one grey cell
    image = ax.imshow(
        np.ma.masked_invalid(shown),
        origin="lower",
        aspect="auto",
        cmap=cmap,
        norm=norm,
        extent=(-0.5, shown.shape[1] - 0.5, -0.5, shown.shape[0] - 0.5),
    )
    fig.colorbar(image, ax=ax, label=quantity_label(metric))
    fontsize = float(np.clip(60.0 / max(len(xs), len(ys), 1), 6.0, 9.0))
    for r, yv in enumerate(ys):
        for c, xv in enumerate(xs):
            val = grid[r, c]
            text = f"{val:.3g}" if np.isfinite(val) else ("NaN" if (yv, xv) in present else "")
            color = "k"
            if np.isfinite(val):
                lum = np.dot(cmap(norm(val))[:3], (0.299, 0.587, 0.114))
                color = "k" if lum > 0.5 else "w"
            status = bad_status.get((yv, xv))
            if status is not None:
                ax.add_patch(
                    Rectangle(
                        (c - 0.5, r - 0.5),
                        1.0,
                        1.0,
                        fill=False,
                        hatch="///",
                        edgecolor=BAD_COLOR,
                        lw=0.0,
                    )
                )
                text = (text + "\n" if np.isfinite(val) else "") + f"✗ {status}"
            if text:
                box = None
                if status is not None:  # keep the text readable over the hatching
                    color = "k"
                    box = {"boxstyle": "round,pad=0.2", "fc": "white", "alpha": 0.75, "lw": 0}
                ax.text(
                    c, r, text, ha="center", va="center", fontsize=fontsize, color=color, bbox=box
                )
    ax.set_xticks(range(len(xs)), [_fmt_tick(v) for v in xs])
    ax.set_yticks(range(len(ys)), [_fmt_tick(v) for v in ys])
    ax.set_xlabel(quantity_label(x))
    ax.set_ylabel(quantity_label(y))
    note = "  (hatched ✗: status ≠ ok)" if bad_status else ""
    if not finite.size:
        note += "  - no finite values"
    # wrapped to the figure's width: constrained layout cannot fit a title wider than the
    # figure, whose long key names were cut off at both edges
    width_chars = int(fig.get_figwidth() * CHARS_PER_INCH)
    ax.set_title(textwrap.fill((title or f"{metric} over {x} × {y}") + note, width_chars))
    return save_figure(fig, Path(out_path), 110)


def plot_sweep_panels(
    df: pd.DataFrame,
    x: str,
    metric: str,
    out_path: Path,
    *,
    panels: str,
    group: str | None = None,
    interval: tuple[str, str] | None = None,
    title: str = "",
) -> Path:
    """Metric vs one swept value, one panel per ``panels`` value and one line per ``group``
    value, with the ``interval`` columns (low, high) as error bars (a study's Wilson interval)."""
    panel_values = _sorted_unique(df[panels])
    fig = new_figure(4.0, 4.5 * max(len(panel_values), 1))
    axes = np.atleast_1d(fig.subplots(1, max(len(panel_values), 1), sharey=True))
    groups = _sorted_unique(df[group]) if group is not None and group in df else [None]
    colors = distinct_colors(len(groups))
    for ax, panel in zip(axes, panel_values, strict=False):
        for color, g in zip(colors, groups, strict=True):
            sel = df[panels] == panel
            if g is not None:
                sel &= df[group] == g
            rows = df[sel].sort_values(x)
            xs = pd.to_numeric(rows[x], errors="coerce").to_numpy(dtype=float)
            ys = pd.to_numeric(rows[metric], errors="coerce").to_numpy(dtype=float)
            errors = None
            if interval is not None and all(c in rows for c in interval):
                low, high = (
                    pd.to_numeric(rows[c], errors="coerce").to_numpy(float) for c in interval
                )
                errors = np.vstack([ys - low, high - ys])
            ax.errorbar(
                xs, ys, yerr=errors, fmt="o-", ms=4, lw=1.3, capsize=3, color=color,
                label=metric if g is None else f"{g}",
            )  # fmt: skip
        ax.set_title(f"{panels} = {_fmt_tick(panel)}", fontsize=9)
        ax.set_xlabel(quantity_label(x))
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(quantity_label(metric))
    axes[0].legend(fontsize=8, title=group)
    width_chars = int(fig.get_figwidth() * CHARS_PER_INCH)
    fig.suptitle(textwrap.fill(title or f"{metric} over {x}", width_chars))
    return save_figure(fig, Path(out_path), 110)


def panel_table(
    df: pd.DataFrame,
    x: str,
    metric: str,
    *,
    panels: str,
    group: str | None = None,
    interval: tuple[str, str] | None = None,
) -> str:
    """The data of :func:`plot_sweep_panels` as one Markdown table: a row per ``x`` value, a
    column per (panel, group), cells "metric [low, high]"."""
    keys = [panels] + ([group] if group is not None and group in df else [])
    present = {tuple(row) for row in df[keys].itertuples(index=False)}
    orders = [_sorted_unique(df[key]) for key in keys]  # the figure's panel and line order
    columns = [c for c in itertools.product(*orders) if c in present]
    header = "| " + x + " | " + " | ".join(" / ".join(map(_fmt_tick, c)) for c in columns) + " |"
    lines = [header, "|" + "---:|" * (len(columns) + 1)]
    for xv in _sorted_unique(df[x]):
        cells = []
        for c in columns:
            sel = df[x] == xv
            for key, value in zip(keys, c, strict=True):
                sel &= df[key] == value
            if not sel.any():
                cells.append("")
                continue
            row = df[sel].iloc[0]
            text = f"{float(row[metric]):.3f}"
            if interval is not None and all(k in row for k in interval):
                text += f" [{float(row[interval[0]]):.3f}, {float(row[interval[1]]):.3f}]"
            cells.append(text)
        lines.append(f"| {_fmt_tick(xv)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
