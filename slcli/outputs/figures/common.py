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
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from slcli.files import atomic_path  # noqa: E402

XYZ_COLORS = ("tab:blue", "tab:orange", "tab:green")
BAD_COLOR = "tab:red"


#: Rows of an outside legend before it takes another column (12 rows fit beside a 2.3-in axes).
LEGEND_ROWS = 12


def finish_axis(ax: Axes, ylabel: str, *, handles: Sequence[Any] | None = None) -> None:
    """Y label with units, grid, and a legend outside the right edge (never hides data): as
    many columns as keep it within :data:`LEGEND_ROWS` rows, smaller type from three on."""
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.35)
    if handles is None:
        handles = ax.get_legend_handles_labels()[0]
    ncol = max(1, -(-len(handles) // LEGEND_ROWS))
    ax.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        ncol=ncol,
        fontsize="small" if ncol < 3 else "x-small",
        borderaxespad=0.0,
    )


#: The unit of a key by its SI suffix (slcli's names carry their unit: ``mass_kg``, ``dt_s``).
SUFFIX_UNITS = {
    "mps2": "m/s²", "radps": "rad/s", "mps": "m/s", "kgm2": "kg m²", "Nspm": "N s/m",
    "Npm": "N/m", "Nm": "N m", "pct": "%", "deg": "deg", "rad": "rad", "us": "µs", "hz": "Hz",
    "Hz": "Hz", "kg": "kg", "N": "N", "s": "s", "m": "m",
}  # fmt: skip


def quantity_label(key: str) -> str:
    """An axis label for a config key or metric, its unit from the name's suffix:
    ``plant.load.mass_kg`` -> ``plant.load.mass_kg [kg]``; without one it is a ratio or a
    count, ``[-]``."""
    stem, _, suffix = key.split("[")[0].rpartition(".")[2].rpartition("_")
    unit = SUFFIX_UNITS.get(suffix, "-") if stem else "-"
    return f"{key} [{unit}]"


def distinct_colors(count: int) -> list[Any]:
    """``count`` distinguishable colours: tab10, then tab20, then samples of turbo."""
    if count <= 10:
        return [f"C{i}" for i in range(count)]
    if count <= 20:
        return list(matplotlib.colormaps["tab20"].colors[:count])  # type: ignore[attr-defined]
    return [matplotlib.colormaps["turbo"](v) for v in np.linspace(0.05, 0.95, count)]


def label_view_axes(ax: Any, unit: str = "m") -> None:
    """Axis labels ``x [m]``, ``y [m]``, ``z [m]`` of a 3-D view, padded clear of the tick
    labels, and ticks in proportion to each side of its box (a short side keeps its labels
    apart). Call it once the box aspect is set."""
    box = np.asarray(ax.get_box_aspect(), dtype=float)
    for axis, name, side in zip(
        (ax.xaxis, ax.yaxis, ax.zaxis), "xyz", box / box.max(), strict=True
    ):
        axis.set_label_text(f"{name} [{unit}]")
        axis.labelpad = 20
        axis.set_major_locator(MaxNLocator(max(3, round(VIEW_TICKS * side))))


#: Ticks along the longest side of a 3-D view's box.
VIEW_TICKS = 7


def new_figure(height_in: float, width_in: float = 10.0, *, fixed: bool = False) -> Figure:
    """A figure laid out by matplotlib's constrained layout, or (``fixed``) by
    :func:`fixed_layout` when it is saved: the per-run figures, drawn in every run."""
    return Figure(figsize=(width_in, height_in), layout=None if fixed else "constrained")


#: Fixed margins [in]: y tick labels and label on the left, x tick labels and label at the
#: bottom, one line of suptitle plus the first axes' title on top, a title between axes.
LEFT_IN, BOTTOM_IN, TITLE_IN, LINE_IN, GAP_IN = 0.95, 0.6, 0.62, 0.24, 0.55


def fixed_layout(fig: Figure) -> None:
    """Margins in inches for a column of 2-D axes with outside legends (:func:`finish_axis`).

    Constrained layout measures every text of the figure twice (about half of a run figure's
    cost); here only the legends are measured, for the right margin."""
    width_in, height_in = fig.get_size_inches()
    renderer = FigureCanvasAgg(fig).get_renderer()
    legends_in = [  # outside the right edge (a 3-D axes keeps its legend inside)
        legend.get_window_extent(renderer).width / fig.dpi
        for ax in fig.axes
        if (legend := ax.get_legend()) is not None and ax.name != "3d"
    ]
    suptitle = fig.get_suptitle()
    if fig.axes and all(ax.name == "3d" for ax in fig.axes):
        _view_layout(fig, suptitle)
        return
    top_in = TITLE_IN + LINE_IN * suptitle.count("\n") + (0.0 if suptitle else -LINE_IN)
    specs = [spec for ax in fig.axes if (spec := ax.get_subplotspec()) is not None]
    rows = max((spec.get_gridspec().nrows for spec in specs), default=1)
    axes_in = (height_in - top_in - BOTTOM_IN - GAP_IN * (rows - 1)) / rows
    fig.subplots_adjust(
        left=LEFT_IN / width_in,
        right=1.0 - (max(legends_in, default=0.0) + 0.25) / width_in,
        top=1.0 - top_in / height_in,
        bottom=BOTTOM_IN / height_in,
        hspace=GAP_IN / axes_in,
    )


def _view_layout(fig: Figure, suptitle: str) -> None:
    """Margins of a 3-D view: its tick labels lie mostly inside its axes, its z label to the
    right; the title lines (the axes' and the figure's) on top."""
    width_in, height_in = fig.get_size_inches()
    lines = fig.axes[0].get_title().count("\n") + 1 + (suptitle.count("\n") + 1 if suptitle else 0)
    fig.subplots_adjust(
        left=0.02,
        right=1.0 - VIEW_RIGHT_IN / width_in,
        top=1.0 - (GAP_IN / 2 + LINE_IN * lines) / height_in,
        bottom=VIEW_BOTTOM_IN / height_in,
    )


#: Room for a 3-D view's z label right of its axes, and for its lowest tick labels below [in].
VIEW_RIGHT_IN, VIEW_BOTTOM_IN = 0.5, 0.4


def save_figure(fig: Figure, out_path: Path, dpi: int) -> Path:
    """Write ``fig`` as a PNG through a temporary ``.part`` file, then release it. Figures
    without a layout engine get :func:`fixed_layout`; zlib level 1 instead of 6 compresses a
    run figure 5x faster for a file about 1.3x larger."""
    out_path = Path(out_path)
    fig.set_dpi(dpi)  # text measured for the layout at the dpi it is drawn at: parsed once
    if fig.get_layout_engine() is None:
        fixed_layout(fig)
    with atomic_path(out_path) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, pil_kwargs={"compress_level": 1})
    fig.clear()
    return out_path


def warm_up() -> None:
    """Draw a small figure with the kinds of text the run figures use (plain, mathtext, 3-D
    tick labels) into memory: loads the fonts and builds the mathtext parser once, ~0.3 s that
    a figure helper spends while the run still simulates."""
    fig = new_figure(2.0, 3.0, fixed=True)
    ax = fig.add_subplot(1, 2, 1)
    ax.plot([0.0, 1.0], [0.0, 1.0], label=r"$v_{x,d}$ $\|f_i\|$ $\phi$")
    finish_axis(ax, "x [m]")
    ax.set_title("title")
    fig.add_subplot(1, 2, 2, projection="3d").plot([0.0, 1.0], [0.0, 1.0], [0.0, 1.0])
    fig.suptitle("warm-up")
    fixed_layout(fig)
    FigureCanvasAgg(fig).draw()
