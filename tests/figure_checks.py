"""Whether a drawn figure is readable, measured on what matplotlib actually draws.

:func:`figure_problems` draws a figure and returns what a reader would trip over, one sentence
each: a text on another text (tick labels piled up, a title on a legend, two legends), a legend
on a data line or on scatter points, a text cut off at the figure's edge, a numeric axis
without a unit in its label, a 3-D drawing that fills only a sliver of its axes. Texts are the
ones drawn (recorded as each is drawn, so only tick labels inside the view, 3-D texts at their
projected place); every box is the artist's window extent from the figure's renderer. The
:func:`checked_savefig` context checks every figure the project saves while it is active
(every figure goes through ``Figure.savefig`` in
:func:`slcli.outputs.figures.common.save_figure`, after its layout is set).
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.text import Text
from matplotlib.transforms import Bbox
from scipy.spatial import ConvexHull

#: Two boxes overlap when they share more than this many pixels each way (anti-aliased edges
#: and glyph padding touch without hiding anything).
TOLERANCE_PX = 1.0
#: A 3-D axes whose projected data box covers less of the axes than this is squashed.
MIN_3D_FILL = 0.3
#: An axis label names its unit in brackets: "time [s]", "failure rate [-]".
UNIT = re.compile(r"\[[^\]]+\]")
_NUMBER = re.compile(r"^[−\-+]?[\d.]+(e[−\-+]?\d+)?%?$")


@dataclass
class DrawnText:
    text: Text
    box: Bbox
    owner: Legend | None  # the legend this text belongs to (compared as the legend's box)

    def describe(self) -> str:
        return repr(self.text.get_text())


def _draw_recording_texts(fig: Figure) -> tuple[Any, list[tuple[Text, Bbox]]]:
    """Draw ``fig`` (Agg) and return its renderer and every non-empty text drawn, with its box."""
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    drawn: list[tuple[Text, Bbox]] = []
    original = Text.draw

    def record(self: Text, renderer: Any) -> None:
        original(self, renderer)
        if self.get_visible() and self.get_text().strip():
            drawn.append((self, self.get_window_extent(renderer)))  # inside a 3-D text's draw

    Text.draw = record
    try:
        canvas.draw()
    finally:
        Text.draw = original
    return canvas.get_renderer(), drawn


def _legends(fig: Figure) -> list[Legend]:
    found = [legend for ax in fig.axes if (legend := ax.get_legend()) is not None]
    return [legend for legend in found + list(fig.legends) if legend.get_visible()]


def _overlap(a: Bbox, b: Bbox) -> bool:
    return bool(a.padded(-TOLERANCE_PX).overlaps(b.padded(-TOLERANCE_PX)))


def text_overlaps(fig: Figure, texts: list[DrawnText], renderer: Any) -> list[str]:
    """Pairs of drawn texts (a legend counted as one box) whose boxes overlap."""
    items: list[tuple[str, Bbox, Legend | None]] = [
        (t.describe(), t.box, t.owner) for t in texts if t.owner is None
    ]
    items += [
        (f"legend {_legend_name(lg)}", lg.get_window_extent(renderer), lg) for lg in _legends(fig)
    ]
    problems = []
    for i, (name_a, box_a, _) in enumerate(items):
        for name_b, box_b, _ in items[i + 1 :]:
            if _overlap(box_a, box_b):
                problems.append(f"text {name_a} overlaps {name_b}")
    return problems


def _legend_name(legend: Legend) -> str:
    labels = [t.get_text() for t in legend.get_texts()]
    return repr(labels[0] + (", ..." if len(labels) > 1 else ""))


def cut_off(fig: Figure, texts: list[DrawnText], renderer: Any) -> list[str]:
    """Texts and legends that reach past the figure's edge (cut off in the PNG)."""
    inside = fig.bbox.padded(TOLERANCE_PX)
    boxes = [(t.describe(), t.box) for t in texts if t.owner is None]
    boxes += [
        (f"legend {_legend_name(lg)}", lg.get_window_extent(renderer)) for lg in _legends(fig)
    ]
    return [
        f"text {name} is cut off at the figure's edge"
        for name, box in boxes
        if Bbox.union([box, inside]).bounds != inside.bounds
    ]


def legend_on_lines(fig: Figure, renderer: Any) -> list[str]:
    """Legends drawn over a data line of their axes (or of any axes they reach into)."""
    problems = []
    for legend in _legends(fig):
        box = legend.get_window_extent(renderer)
        for ax in fig.axes:
            region = Bbox.intersection(box, ax.bbox)
            if region is None or region.width <= 0 or region.height <= 0:
                continue
            for line in ax.get_lines():
                if not line.get_visible() or len(line.get_xydata()) == 0:
                    continue
                path = line.get_transform().transform_path(line.get_path())
                inside = _path_in(path.vertices, region) or path.intersects_bbox(
                    region, filled=False
                )
                if inside:
                    problems.append(
                        f"legend {_legend_name(legend)} covers the line {line.get_label()!r}"
                    )
            for points in ax.collections:  # scatter markers
                if not (isinstance(points, PathCollection) and points.get_visible()):
                    continue
                offsets = points.get_offset_transform().transform(points.get_offsets())
                if len(offsets) and _path_in(np.asarray(offsets), region):
                    problems.append(
                        f"legend {_legend_name(legend)} covers the points {points.get_label()!r}"
                    )
    return problems


def _path_in(vertices: np.ndarray, box: Bbox) -> bool:
    x, y = vertices[:, 0], vertices[:, 1]
    return bool(np.any((x > box.x0) & (x < box.x1) & (y > box.y0) & (y < box.y1)))


def missing_units(fig: Figure, texts: list[DrawnText]) -> list[str]:
    """Axes whose drawn tick labels are numbers but whose axis label names no unit."""
    drawn = {id(t.text) for t in texts}
    problems = []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        for axis in _axes_of(ax):
            shown = [t.get_text() for t in axis.get_majorticklabels() if id(t) in drawn]
            if not shown or not all(_is_number(label) for label in shown):
                continue  # no ticks drawn here (a shared axis), or categories
            label = axis.label.get_text()
            if not UNIT.search(label):
                problems.append(f"axis label {label!r} (ticks {shown[0]}...) names no [unit]")
    return problems


def _axes_of(ax: Axes) -> list[Any]:
    return [ax.xaxis, ax.yaxis] + ([ax.zaxis] if hasattr(ax, "zaxis") else [])


def _is_number(label: str) -> bool:
    plain = re.sub(r"\$|\\mathdefault|[{}]|\^|\\times|\s", "", label)
    return bool(_NUMBER.match(plain))


def squashed_3d(fig: Figure) -> list[str]:
    """3-D axes whose data box, as projected, covers less than :data:`MIN_3D_FILL` of them."""
    from mpl_toolkits.mplot3d import proj3d

    problems = []
    for ax in fig.axes:
        if ax.name != "3d":
            continue
        limits = [ax.get_xlim(), ax.get_ylim(), ax.get_zlim()]
        corners = np.array(np.meshgrid(*limits)).reshape(3, -1)
        x, y, _ = proj3d.proj_transform(*corners, ax.get_proj())
        points = ax.transData.transform(np.column_stack([x, y]))
        fill = ConvexHull(points).volume / (ax.bbox.width * ax.bbox.height)
        if fill < MIN_3D_FILL:
            problems.append(f"3-D axes {ax.get_title()!r}: the data box fills {fill:.0%} of it")
    return problems


def figure_problems(fig: Figure) -> list[str]:
    """Everything :mod:`this module tests.figure_checks>` finds wrong with ``fig``."""
    renderer, drawn = _draw_recording_texts(fig)
    owners = {id(t): lg for lg in _legends(fig) for t in [*lg.get_texts(), lg.get_title()]}
    texts = [DrawnText(text, box, owners.get(id(text))) for text, box in drawn]
    return (
        text_overlaps(fig, texts, renderer)
        + cut_off(fig, texts, renderer)
        + legend_on_lines(fig, renderer)
        + missing_units(fig, texts)
        + squashed_3d(fig)
    )


@contextlib.contextmanager
def checked_savefig() -> Iterator[dict[str, list[str]]]:
    """While active, every ``Figure.savefig`` first checks the figure; yields file name ->
    its problems (an empty list: none) for every figure saved."""
    found: dict[str, list[str]] = {}
    original = Figure.savefig

    def savefig(self: Figure, fname: Any, *args: Any, **kwargs: Any) -> None:
        name = Path(fname).name  # atomic_path's ".<name>.png.<random>.part"
        found[re.sub(r"^\.(.+?\.png)\..*$", r"\1", name)] = figure_problems(self)
        original(self, fname, *args, **kwargs)

    Figure.savefig = savefig
    try:
        yield found
    finally:
        Figure.savefig = original
