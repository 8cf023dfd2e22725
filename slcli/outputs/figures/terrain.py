"""Terrain figures of a run (issue 7): the height profile along the path and a 3D terrain view.

``plot_terrain_figures`` writes ``terrain_profile.png`` (terrain under the path, load and
quadrotor heights, AGL against its target, clearances against their margins, over the distance
travelled) and ``terrain_3d.png`` (the terrain surface with the load and quadrotor paths) for runs
with a terrain (``log.terrain`` set). Same conventions as :mod:`slcli.outputs.figures.run`: Agg
backend, explicit Figure objects, atomic writes; desired values dashed, actual solid.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from slcli.outputs.figures.common import (  # noqa: E402
    finish_axis,
    label_view_axes,
    new_figure,
    save_figure,
)  # noqa: E402
from slcli.outputs.terrain_track import run_track  # noqa: E402
from slcli.scenario.terrain.surfaces import terrain_grid  # noqa: E402
from slcli.sim.runlog import RunLog  # noqa: E402

FloatArray = NDArray[np.float64]
_GROUND = "#a0785a"
_GROUND_FILL = "#d9c3a5"


def path_distance(log: RunLog) -> FloatArray:
    """Distance travelled along the desired horizontal path [m] at each log sample."""
    step = np.linalg.norm(np.diff(log.desired_position_m[:, :2], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(step)])


def _colors(n: int) -> list[tuple[float, ...]]:
    """Quadrotor colours (tab10 without its blue, which is the load's)."""
    cmap = matplotlib.colormaps["tab10"]
    return [tuple(cmap(1 + k % 9)) for k in range(n)]


def figure_terrain_profile(log: RunLog) -> Figure:
    """Heights, AGL and clearances over the distance along the path."""
    track = run_track(log)
    s = path_distance(log)
    n = log.n_quadrotors
    colors = _colors(n)
    fig = new_figure(9.0)
    ax_h, ax_agl, ax_c = fig.subplots(3, 1, sharex=True, height_ratios=(2.2, 1.0, 1.0))
    floor = float(min(track.ground_load_m.min(), track.ground_quads_m.min())) - 1.0
    ax_h.fill_between(s, floor, track.ground_load_m, color=_GROUND_FILL, lw=0, label="terrain")
    ax_h.plot(s, track.ground_load_m, color=_GROUND, lw=1.2)
    for i in range(n):
        ax_h.plot(s, log.quad_position_m[:, i, 2], color=colors[i], lw=1.1, label=f"quadrotor {i}")
        ax_h.plot(s, track.ground_quads_m[:, i], color=colors[i], lw=0.8, ls=":", alpha=0.9)
    target = track.ground_desired_m + track.target_agl_m
    ax_h.plot(s, target, color="0.35", lw=1.0, ls="-.", label="terrain + h_AGL")
    ax_h.plot(s, log.desired_position_m[:, 2], "k--", lw=1.2, label="load desired z")
    ax_h.plot(s, log.load_position_m[:, 2], color="tab:blue", lw=1.6, label="load z")
    ax_h.set_ylim(bottom=floor)
    finish_axis(ax_h, "height [m]")  # legends right of the axes: never over the paths
    title = f"{log.scenario}: terrain profile along the path" if log.scenario else "terrain"
    ax_h.set_title(title + " (dotted: terrain under each quadrotor)")

    ax_agl.plot(s, track.target_agl_m, "k--", lw=1.2, label="target AGL")
    ax_agl.plot(s, track.agl_m, color="tab:blue", lw=1.4, label="load AGL (c.g.)")
    error = track.agl_m - track.target_agl_m
    rms, worst = float(np.sqrt(np.mean(error**2))), float(np.max(np.abs(error)))
    finish_axis(ax_agl, "AGL [m]")
    ax_agl.set_title(f"AGL error: RMS {rms:.3g} m, max {worst:.3g} m", fontsize="medium")

    ax_c.plot(s, track.clearance_load_m, color="tab:blue", lw=1.4, label="load (lowest corner)")
    for i in range(n):
        ax_c.plot(s, track.clearance_quads_m[:, i], color=colors[i], lw=1.0, label=f"quad {i}")
    if track.quad_margin_m > 0:
        ax_c.axhline(track.quad_margin_m, color="tab:red", ls="--", lw=1.0, label="quad margin")
    if track.load_margin_m > 0:
        ax_c.axhline(track.load_margin_m, color="tab:purple", ls=":", lw=1.0, label="load margin")
    ax_c.axhline(0.0, color=_GROUND, lw=1.2)
    binding = int(np.count_nonzero(track.clearance_binding))
    ax_c.set_title(
        f"clearance above the terrain (allocation clearance rows bound in {binding} periods)",
        fontsize="medium",
    )
    finish_axis(ax_c, "clearance [m]")
    ax_c.set_xlabel("distance along the path [m]")
    return fig


def figure_terrain_3d(log: RunLog) -> Figure:
    """Terrain surface with the load path (actual and desired) and the quadrotor paths."""
    track = run_track(log)
    fig = new_figure(6.0, 11.0)
    ax = fig.add_subplot(projection="3d")
    points = np.concatenate([log.load_position_m, log.quad_position_m.reshape(-1, 3)])
    xs, ys, zs = terrain_grid(track.surface, points)
    ax.plot_surface(xs, ys, zs, cmap="terrain", alpha=0.55, linewidth=0, antialiased=True)
    ax.plot(*log.desired_position_m.T, "k--", lw=1.0, label="load desired")
    ax.plot(*log.load_position_m.T, color="tab:blue", lw=1.8, label="load")
    colors = _colors(log.n_quadrotors)
    for i in range(log.n_quadrotors):
        ax.plot(*log.quad_position_m[:, i].T, color=colors[i], lw=0.9, label=f"quadrotor {i}")
    dx, dy = float(np.ptp(xs)), float(np.ptp(ys))
    dz = float(max(np.ptp(zs), np.ptp(log.quad_position_m[..., 2]), 1.0))
    top = float(max(log.quad_position_m[..., 2].max(), zs.max()))
    ax.set_zlim(float(zs.min()), top + 0.5)
    longest = max(dx, dy)
    box = (max(dx / longest, 0.4), max(dy / longest, 0.4), max(min(3 * dz / longest, 0.6), 0.2))
    ax.set_box_aspect(box, zoom=0.95)
    fig.set_size_inches(11.0, 5.5 + 3.0 * min(box[1] / box[0], 1.0))  # a deep view is taller
    label_view_axes(ax)
    ax.legend(loc="upper left", fontsize="small")
    ax.set_title(f"{log.scenario}: terrain and paths" if log.scenario else "terrain and paths")
    return fig


def plot_terrain_figures(log: RunLog, out_dir: Path, *, dpi: int = 110) -> dict[str, Path]:
    """Write ``terrain_profile.png`` and ``terrain_3d.png`` into ``out_dir`` for terrain runs
    (nothing for a run without terrain); returns the written paths by name."""
    if log.terrain is None:
        return {}
    out_dir = Path(out_dir)
    builders = {"terrain_profile": figure_terrain_profile, "terrain_3d": figure_terrain_3d}
    return {
        name: save_figure(builders[name](log), out_dir / f"{name}.png", dpi) for name in builders
    }
