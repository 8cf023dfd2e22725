"""What every figure shares: the Agg backend, colours, axis finishing, atomic PNG writes.

Everything is drawn with explicit :class:`matplotlib.figure.Figure` objects (no pyplot state), and
every PNG is written through :func:`slcli.files.atomic_path`, so a killed run never leaves a
half-written image.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from slcli.files import atomic_path  # noqa: E402

XYZ_COLORS = ("tab:blue", "tab:orange", "tab:green")
BAD_COLOR = "tab:red"


def finish_axis(ax: Axes, ylabel: str, *, handles: Sequence[Any] | None = None) -> None:
    """Y label with units, grid, and a legend outside the right edge (never hides data)."""
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.35)
    if handles is None:
        handles = ax.get_legend_handles_labels()[0]
    ncol = 1 if len(handles) <= 4 else 2 if len(handles) <= 18 else 3
    ax.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        ncol=ncol,
        fontsize="small",
        borderaxespad=0.0,
    )


def distinct_colors(count: int) -> list[Any]:
    """``count`` distinguishable colours: tab10, then tab20, then samples of turbo."""
    if count <= 10:
        return [f"C{i}" for i in range(count)]
    if count <= 20:
        return list(matplotlib.colormaps["tab20"].colors[:count])  # type: ignore[attr-defined]
    return [matplotlib.colormaps["turbo"](v) for v in np.linspace(0.05, 0.95, count)]


def new_figure(height_in: float, width_in: float = 10.0) -> Figure:
    return Figure(figsize=(width_in, height_in), layout="constrained")


def save_figure(fig: Figure, out_path: Path, dpi: int) -> Path:
    """Write ``fig`` as a PNG through a temporary ``.part`` file, then release it."""
    out_path = Path(out_path)
    with atomic_path(out_path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi)
    fig.clear()
    return out_path
