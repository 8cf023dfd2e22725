"""Tests for the figures: the run figures (report Figs. 2-5), the box geometry, sweep figures."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from slcli.analysis.sweep_plots import (
    panel_table,
    plot_sweep_heatmap,
    plot_sweep_line,
    plot_sweep_panels,
)
from slcli.model.frames import BOX_EDGES, box_corners
from slcli.model.rotation import quaternions_to_matrices
from slcli.outputs.figures import run as run_figures

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _assert_valid_png(path: Path, min_w: int = 600, min_h: int = 400) -> None:
    assert path.is_file()
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    img = mpimg.imread(path)
    assert img.shape[0] >= min_h and img.shape[1] >= min_w, img.shape
    assert float(np.std(img[..., :3])) > 0.02, "image looks blank"


def _no_part_files(folder: Path) -> None:
    assert not [name for name in os.listdir(folder) if name.endswith(".part")]


@pytest.mark.parametrize(("n", "duration_s"), [(3, 5.0), (6, 2.0)])
def test_plot_run_writes_all_figures(
    make_runlog: Any, tmp_path: Path, n: int, duration_s: float
) -> None:
    log = make_runlog(n, duration_s)
    log.qp_failed[::7] = True  # exercise the "QP failed" markers
    out = run_figures.plot_run(log, tmp_path / "figs")
    assert tuple(out) == run_figures.RUN_FIGURES
    for name, path in out.items():
        assert path == tmp_path / "figs" / f"{name}.png"
        _assert_valid_png(path)
    _no_part_files(tmp_path / "figs")


def test_plot_run_leaves_no_pyplot_figures(make_runlog: Any, tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    run_figures.plot_run(make_runlog(3, 1.0), tmp_path)
    assert plt.get_fignums() == before


def test_failed_save_leaves_nothing(
    make_runlog: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def boom(self: Figure, *args: object, **kwargs: object) -> None:
        Path(str(args[0])).write_bytes(b"half a png")
        raise RuntimeError("killed mid-write")

    monkeypatch.setattr(Figure, "savefig", boom)
    with pytest.raises(RuntimeError):
        run_figures.plot_run(make_runlog(3, 1.0), tmp_path)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, 90.0, -135.0])
def test_box_corners_of_yawed_load(yaw_deg: float) -> None:
    yaw = np.deg2rad(yaw_deg)
    q = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    centre = np.array([1.0, -2.0, 3.0])
    size = np.array([0.8, 0.4, 0.2])
    corners = box_corners(centre, q, size)
    assert corners.shape == (8, 3)

    # every corner is half a space diagonal from the centre, and the box is centred
    np.testing.assert_allclose(
        np.linalg.norm(corners - centre, axis=1), 0.5 * np.linalg.norm(size), rtol=1e-12
    )
    np.testing.assert_allclose(corners.mean(axis=0), centre, atol=1e-12)

    # the long (body x) edges point along R e_x = (cos yaw, sin yaw, 0), with the box length
    rot = quaternions_to_matrices(q)
    for a, b in BOX_EDGES[:4]:
        edge = corners[b] - corners[a]
        assert np.linalg.norm(edge) == pytest.approx(size[0])
        np.testing.assert_allclose(edge / size[0], rot[:, 0], atol=1e-12)
    np.testing.assert_allclose(rot[:, 0], [np.cos(yaw), np.sin(yaw), 0.0], atol=1e-12)
    # yaw keeps the box level: heights are only centre +- half the height
    np.testing.assert_allclose(np.unique(corners[:, 2].round(12)), centre[2] + [-0.1, 0.1])

    # all 12 edges together have the lengths 4 x (l, w, h)
    lengths = sorted(np.linalg.norm(corners[b] - corners[a]) for a, b in BOX_EDGES)
    np.testing.assert_allclose(lengths, np.repeat(np.sort(size), 4))


def test_box_corners_batched(make_runlog: Any) -> None:
    log = make_runlog(3, 1.0)
    corners = box_corners(log.load_position_m, log.load_quaternion_wxyz, log.load_size_m)
    assert corners.shape == (log.t_s.size, 8, 3)
    np.testing.assert_allclose(corners.mean(axis=1), log.load_position_m, atol=1e-12)


@pytest.fixture
def sweep_df() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "mass_kg": [0.5, 1.0, 1.5, 2.0] * 2,
            "n_quads": [3] * 4 + [4] * 4,
            "rms_m": [0.01, 0.02, np.nan, 0.04, 0.015, 0.025, 0.035, 0.3],
            "status": ["ok", "ok", "failed", "ok", "ok", "ok", "ok", "infeasible"],
        }
    )


def test_sweep_line(tmp_path: Path, sweep_df: pd.DataFrame) -> None:
    out = plot_sweep_line(sweep_df, "mass_kg", "rms_m", tmp_path / "line.png")
    _assert_valid_png(out)
    out = plot_sweep_line(
        sweep_df, "mass_kg", "rms_m", tmp_path / "grouped.png", title="RMS", group="n_quads"
    )
    _assert_valid_png(out)
    _no_part_files(tmp_path)


def test_sweep_panels_and_their_table(tmp_path: Path) -> None:
    """A panel per turbulence, a line per design with its interval; the table has a row per
    speed and a "p [low, high]" cell per (panel, design), empty where a job is missing, its
    columns in the figure's order (panels by number: 7.7 before 15.4)."""
    df = pd.DataFrame(
        {
            "speed": [0, 3, 0, 3, 0, 0],
            "design": ["a", "a", "b", "b", "a", "a"],
            "w20": [0.0, 0.0, 0.0, 0.0, 7.7, 15.4],
            "p": [0.1, 0.5, 0.0, 1.0, 0.25, 0.5],
            "low": [0.02, 0.3, 0.0, 0.7, 0.1, 0.2],
            "high": [0.4, 0.7, 0.3, 1.0, 0.5, 0.8],
        }
    )
    options = {"panels": "w20", "group": "design", "interval": ("low", "high")}
    _assert_valid_png(plot_sweep_panels(df, "speed", "p", tmp_path / "panels.png", **options))
    lines = panel_table(df, "speed", "p", **options).splitlines()
    assert lines[0] == "| speed | 0 / a | 0 / b | 7.7 / a | 15.4 / a |"
    assert lines[2] == (
        "| 0 | 0.100 [0.020, 0.400] | 0.000 [0.000, 0.300] | 0.250 [0.100, 0.500]"
        " | 0.500 [0.200, 0.800] |"
    )
    assert lines[3] == "| 3 | 0.500 [0.300, 0.700] | 1.000 [0.700, 1.000] |  |  |"
    _no_part_files(tmp_path)


def test_sweep_line_edge_cases(tmp_path: Path) -> None:
    all_nan = pd.DataFrame({"x": [1, 2], "m": [np.nan, np.nan], "status": ["failed", "failed"]})
    _assert_valid_png(plot_sweep_line(all_nan, "x", "m", tmp_path / "nan.png"), 400, 300)
    categorical = pd.DataFrame({"scenario": ["b", "a", "c"], "m": [1.0, 2.0, 0.5]})
    _assert_valid_png(plot_sweep_line(categorical, "scenario", "m", tmp_path / "cat.png"))


def test_sweep_heatmap(tmp_path: Path, sweep_df: pd.DataFrame) -> None:
    out = plot_sweep_heatmap(
        sweep_df, "mass_kg", "n_quads", "rms_m", tmp_path / "heat.png", title="RMS error"
    )
    _assert_valid_png(out, 400, 250)
    _no_part_files(tmp_path)


def test_sweep_heatmap_all_nan_and_repeats(tmp_path: Path) -> None:
    df = pd.DataFrame(
        {"a": [1, 1, 2], "b": [0.1, 0.1, 0.2], "m": [np.nan] * 3, "state": ["x", "ok", "ok"]}
    )
    out = plot_sweep_heatmap(df, "a", "b", "m", tmp_path / "h.png", status_col="state")
    _assert_valid_png(out, 400, 250)


def test_displayed_yaw_is_unwrapped_and_aligned() -> None:
    actual = np.zeros((3, 3))
    actual[:, 2] = [3.1, -3.1, -3.0]  # crosses +-pi
    desired = np.zeros((3, 3))
    desired[:, 2] = [-3.1, -3.05, -3.0]  # starts on the other side of +-pi
    yaw_a = run_figures._display_euler_deg(actual)[:, 2]
    yaw_d = run_figures._display_euler_deg(desired, actual)[:, 2]
    assert np.all(np.abs(np.diff(yaw_a)) < 10.0)
    np.testing.assert_allclose(
        yaw_d - yaw_a, np.rad2deg(run_figures._wrap_pi(desired - actual)[:, 2])
    )


def test_sweep_plots_of_empty_table(tmp_path: Path) -> None:
    empty = pd.DataFrame({"x": [], "y": [], "m": [], "status": []})
    for path in (
        plot_sweep_line(empty, "x", "m", tmp_path / "line.png"),
        plot_sweep_heatmap(empty, "x", "y", "m", tmp_path / "heat.png"),
    ):
        assert path.read_bytes()[:8] == PNG_SIGNATURE


def _drawn_figures(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, Any, Any]]:
    """(title, bounding box of every artist, figure size) in inches of each figure saved from
    here on, taken as it is saved (save_figure clears it afterwards)."""
    kept: list[tuple[str, Any, Any]] = []
    save = Figure.savefig

    def measured(self: Figure, *args: Any, **kwargs: Any) -> None:
        save(self, *args, **kwargs)  # lays it out (a layout engine runs at draw time)
        box = self.get_tightbbox(FigureCanvasAgg(self).get_renderer())
        kept.append((self.get_suptitle(), box, self.get_size_inches()))

    monkeypatch.setattr(Figure, "savefig", measured)
    return kept


def _assert_inside(drawn: tuple[str, Any, Any]) -> None:
    title, box, (width_in, height_in) = drawn
    assert box.x0 >= -0.01 and box.y0 >= -0.01, (title, box)
    assert box.x1 <= width_in + 0.01 and box.y1 <= height_in + 0.01, (title, box)


def test_run_figures_fit_their_fixed_layout(
    make_runlog: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No layout engine for the run figures: titles, labels and the outside
    legends must still lie inside the figure, for 3 and for 12 quadrotors (66 pairs)."""
    kept = _drawn_figures(monkeypatch)
    run_figures.plot_run(make_runlog(3, 2.0), tmp_path / "a")
    run_figures.plot_run(make_runlog(12, 1.0), tmp_path / "b")
    assert len(kept) == 2 * len(run_figures.RUN_FIGURES)
    for drawn in kept:
        _assert_inside(drawn)


def test_heatmap_title_with_long_keys_fits(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    kept = _drawn_figures(monkeypatch)
    x, y = "plant.load.mass_kg", "scenario.disturbance.force_N"
    df = pd.DataFrame(
        {
            x: [0.38, 0.4, 0.38, 0.4],
            y: [0.0, 0.0, 2.2, 2.2],
            "separation_violation_max_pct": [1.0] * 4,
        }
    )
    plot_sweep_heatmap(df, x, y, "separation_violation_max_pct", tmp_path / "h.png")
    _assert_inside(kept[0])
