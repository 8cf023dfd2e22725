"""Monte-Carlo study figures: CDFs of key metrics; failure against the most influential drawn
parameter. Same conventions as :mod:`slcli.analysis.sweep_plots`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from slcli.outputs.figures.common import BAD_COLOR, new_figure, quantity_label, save_figure
from slcli.scenario.uncertainty import PARAMETERS

DPI = 110


def plot_cdfs(table: pd.DataFrame, metrics: list[str], out_path: Path) -> Path:
    """Empirical CDF of each metric over the samples; failed samples marked on the curve."""
    columns = 3
    rows = max(1, -(-len(metrics) // columns))
    fig = new_figure(2.8 * rows, 12.0)
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    failed = table["failed"].to_numpy(dtype=bool)
    for ax, metric in zip(axes, metrics, strict=False):
        values = pd.to_numeric(table[metric], errors="coerce").to_numpy(dtype=float)
        keep = np.isfinite(values)
        order = np.argsort(values[keep])
        sorted_values = values[keep][order]
        probability = np.arange(1, sorted_values.size + 1) / max(sorted_values.size, 1)
        ax.step(sorted_values, probability, where="post", color="tab:blue")
        bad = failed[keep][order]
        ax.plot(sorted_values[bad], probability[bad], "x", color=BAD_COLOR, ms=4, label="failed")
        ax.set_xlabel(quantity_label(metric))
        ax.set_ylabel("fraction of samples [-]")
        ax.grid(True, alpha=0.35)
    for ax in axes[len(metrics) :]:
        ax.set_visible(False)
    fig.suptitle(f"{len(table)} samples, {int(failed.sum())} failed (x)")
    return save_figure(fig, out_path, DPI)


def plot_failure_vs(
    table: pd.DataFrame, parameter: str, metric: str | None, out_path: Path, bins: int = 10
) -> Path:
    """Failure rate in bins of ``parameter`` (bars) and, when given, ``metric`` per sample."""
    values = table[parameter].to_numpy(dtype=float)
    failed = table["failed"].to_numpy(dtype=bool)
    edges = np.linspace(values.min(), values.max(), bins + 1)
    which = np.clip(np.digitize(values, edges) - 1, 0, bins - 1)
    counts = np.bincount(which, minlength=bins)
    rate = np.bincount(which, weights=failed, minlength=bins) / np.maximum(counts, 1)
    fig = new_figure(4.0 if metric is None else 6.5, 9.0)
    axes = fig.subplots(1 if metric is None else 2, 1, sharex=True, squeeze=False).ravel()
    centres = 0.5 * (edges[1:] + edges[:-1])
    axes[0].bar(centres, rate, width=0.9 * (edges[1] - edges[0]), color="tab:gray")
    for x, r, c in zip(centres, rate, counts, strict=True):
        axes[0].annotate(f"n={c}", (x, r), ha="center", va="bottom", fontsize="x-small")
    axes[0].set_ylabel("failure rate [-]")
    axes[0].set_ylim(0.0, 1.1)
    axes[0].grid(True, alpha=0.35)
    if metric is not None:
        m = pd.to_numeric(table[metric], errors="coerce").to_numpy(dtype=float)
        axes[1].plot(values[~failed], m[~failed], ".", color="tab:blue", label="ok")
        axes[1].plot(values[failed], m[failed], "x", color=BAD_COLOR, label="failed")
        axes[1].set_ylabel(quantity_label(metric))
        axes[1].grid(True, alpha=0.35)
        axes[1].legend(fontsize="small")
    axes[-1].set_xlabel(parameter_label(parameter.removeprefix("draw:")))
    return save_figure(fig, out_path, DPI)


def parameter_label(name: str) -> str:
    """A drawn parameter with what it is and its unit: ``lift_constant: rotor lift constant k
    (eq. 4), as k/k_nominal [-]`` (a ratio, beside parameters drawn in SI units)."""
    spec = PARAMETERS.get(name.split("[")[0])
    label = quantity_label(name)
    return label if spec is None else label.replace(" [", f": {spec.doc} [", 1)
