"""Report figures from a :class:`~slcli.sim.runlog.RunLog`.

``plot_run`` writes the per-run figures in the style of the report's Figures 2-5 (states,
errors, forces and separation, 3D trajectory). Desired values are dashed, actual values solid.

Everything is drawn on the non-interactive Agg backend with explicit
:class:`matplotlib.figure.Figure` objects (no pyplot state), and every PNG is written through
:func:`slcli.files.atomic_path`, so a killed run never leaves a half-written image.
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
from matplotlib.lines import Line2D  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from slcli.model.frames import BOX_FACES, box_corners, cable_ends  # noqa: E402
from slcli.outputs.figures.common import (  # noqa: E402
    BAD_COLOR,
    XYZ_COLORS,
    distinct_colors,
    finish_axis,
    label_view_axes,
    new_figure,
    save_figure,
)
from slcli.outputs.metrics import separation_violation_pct  # noqa: E402
from slcli.sim.runlog import RunLog  # noqa: E402

FloatArray = NDArray[np.float64]

RUN_FIGURES = ("states", "errors", "forces_separation", "trajectory_3d")

_N_SNAPSHOTS = 5  # start, three intermediate times, end (Fig. 5)

# --------------------------------------------------------------------------------------------
# geometry helpers
# --------------------------------------------------------------------------------------------


def _wrap_pi(angle_rad: FloatArray) -> FloatArray:
    """Wrap angles to [-pi, pi)."""
    return (angle_rad + np.pi) % (2.0 * np.pi) - np.pi


def _display_euler_deg(
    euler_rad: FloatArray, reference_rad: FloatArray | None = None
) -> FloatArray:
    """Roll/pitch/yaw in degrees with yaw unwrapped (no +-180 deg jumps on the plot).

    With ``reference_rad`` the unwrapped yaw is shifted by whole turns so it starts within half a
    turn of the reference's unwrapped yaw (desired and actual do not end up 360 deg apart).
    """
    out = np.array(euler_rad, dtype=float, copy=True)
    out[:, 2] = np.unwrap(out[:, 2])
    if reference_rad is not None and out.shape[0]:
        ref0 = np.unwrap(reference_rad[:, 2])[0]
        out[:, 2] -= 2.0 * np.pi * np.round((out[0, 2] - ref0) / (2.0 * np.pi))
    return np.rad2deg(out)


# --------------------------------------------------------------------------------------------
# drawing helpers
# --------------------------------------------------------------------------------------------


def _desired_label(name: str) -> str:
    """Mathtext label of the desired value: ``x`` -> ``x_d``, ``v_x`` -> ``v_{x,d}``."""
    if "_" in name:
        base, sub = name.split("_", 1)
        return f"${base}_{{{sub.strip('{}')},d}}$"
    return f"${name}_d$"


def _plot_components(
    ax: Axes,
    t: FloatArray,
    actual: FloatArray,
    desired: FloatArray | None = None,
    *,
    names: Sequence[str] = ("x", "y", "z"),
    ylabel: str = "",
) -> None:
    """Actual components solid and (optionally) desired dashed, one colour per component."""
    actual_lines: list[Any] = []
    desired_lines: list[Any] = []
    for k, name in enumerate(names):
        color = XYZ_COLORS[k % len(XYZ_COLORS)]
        actual_lines += ax.plot(t, actual[:, k], color=color, lw=1.3, label=f"${name}$")
        if desired is not None:
            desired_lines += ax.plot(
                t, desired[:, k], color=color, lw=1.1, ls="--", label=_desired_label(name)
            )
    finish_axis(ax, ylabel, handles=actual_lines + desired_lines)


def _run_title(log: RunLog, what: str) -> str:
    name = f" - {log.scenario}" if log.scenario else ""
    return f"{what}{name} ({log.n_quadrotors} quadrotors)"


# --------------------------------------------------------------------------------------------
# per-run figures (report Figs. 2-5)
# --------------------------------------------------------------------------------------------


def _figure_states(log: RunLog) -> Figure:
    """Report Fig. 2: load position, attitude and velocity, actual vs desired."""
    t = log.t_s
    fig = new_figure(8.5, fixed=True)
    ax_p, ax_a, ax_v = fig.subplots(3, 1, sharex=True)
    _plot_components(ax_p, t, log.load_position_m, log.desired_position_m, ylabel="position [m]")
    _plot_components(
        ax_a,
        t,
        _display_euler_deg(log.load_euler_rad),
        _display_euler_deg(log.desired_euler_rad, log.load_euler_rad),
        names=(r"\phi", r"\theta", r"\psi"),
        ylabel="attitude [deg]",
    )
    _plot_components(
        ax_v,
        t,
        log.load_velocity_mps,
        log.desired_velocity_mps,
        names=("v_x", "v_y", "v_z"),
        ylabel="velocity [m/s]",
    )
    ax_p.set_title("load position")
    ax_a.set_title(r"load attitude (roll $\phi$, pitch $\theta$, yaw $\psi$ unwrapped)")
    ax_v.set_title("load velocity")
    ax_v.set_xlabel("time [s]")
    fig.suptitle(_run_title(log, "Load states"))
    return fig


def _figure_errors(log: RunLog) -> Figure:
    """Report Fig. 3: position, attitude and velocity tracking errors (desired - actual)."""
    t = log.t_s
    fig = new_figure(8.5, fixed=True)
    ax_p, ax_a, ax_v = fig.subplots(3, 1, sharex=True)
    _plot_components(
        ax_p, t, log.position_error_m, names=("e_x", "e_y", "e_z"), ylabel="position error [m]"
    )
    euler_err_deg = np.rad2deg(_wrap_pi(log.desired_euler_rad - log.load_euler_rad))
    ax_a.plot(t, np.rad2deg(log.attitude_error_rad), color="k", lw=1.5, label=r"$\|e_R\|$ angle")
    for k, name in enumerate((r"\phi", r"\theta", r"\psi")):
        ax_a.plot(t, euler_err_deg[:, k], color=XYZ_COLORS[k], lw=1.0, label=f"$e_{{{name}}}$")
    finish_axis(ax_a, "attitude error [deg]")
    vel_err = log.desired_velocity_mps - log.load_velocity_mps
    _plot_components(
        ax_v, t, vel_err, names=("e_{v,x}", "e_{v,y}", "e_{v,z}"), ylabel="velocity error [m/s]"
    )
    rms = np.sqrt(np.mean(np.sum(log.position_error_m**2, axis=1))) if t.size else np.nan
    ax_p.set_title(f"position error (desired - actual), RMS |e| = {rms:.3g} m")
    ax_a.set_title("attitude error: rotation angle and Euler differences wrapped to ±180°")
    ax_v.set_title("velocity error (desired - actual)")
    ax_v.set_xlabel("time [s]")
    fig.suptitle(_run_title(log, "Tracking errors"))
    return fig


def separation_violation(log: RunLog) -> tuple[FloatArray, FloatArray]:
    """Per pair: the largest violation 100 max(0, d_s - d) / d_s (the summary's
    separation_violation_max_pct, per pair) and the minimum distance."""
    sep = np.asarray(log.separation_m, dtype=float).reshape(len(log.t_s), len(log.pairs))
    if sep.shape[0] == 0:
        return np.zeros(sep.shape[1]), np.full(sep.shape[1], np.nan)
    closest = np.min(sep, axis=0)
    return separation_violation_pct(closest, log.safety_distance_m), closest


def _figure_forces_separation(log: RunLog) -> Figure:
    """Report Fig. 4: load acceleration, cable forces (allocated vs actual), pair separations."""
    t = log.t_s
    n = log.n_quadrotors
    fig = new_figure(9.5, fixed=True)
    ax_acc, ax_f, ax_d = fig.subplots(3, 1, sharex=True)

    _plot_components(
        ax_acc,
        t,
        log.load_acceleration_mps2,
        log.desired_acceleration_mps2,
        names=("a_x", "a_y", "a_z"),
        ylabel="acceleration [m/s²]",
    )
    ax_acc.set_title("load acceleration")

    quad_colors = distinct_colors(n)
    alloc_mag = np.linalg.norm(log.allocated_force_N, axis=2)
    for i in range(n):
        ax_f.plot(t, alloc_mag[:, i], color=quad_colors[i], lw=1.6, alpha=0.9)
        ax_f.plot(t, log.cable_tension_N[:, i], color=quad_colors[i], lw=0.7)
    handles: list[Any] = [
        Line2D([], [], color=c, lw=2.0, label=f"quad {i}") for i, c in enumerate(quad_colors)
    ]
    handles += [
        Line2D([], [], color="0.3", lw=1.6, label=r"allocated $\|f_i\|$"),
        Line2D([], [], color="0.3", lw=0.7, label="cable tension $T_i$"),
    ]
    failed = np.asarray(log.qp_failed, dtype=bool)
    if failed.any():
        ax_f.plot(
            log.alloc_t_s[failed],
            np.zeros(int(failed.sum())),
            "|",
            color=BAD_COLOR,
            ms=10,
            mew=1.5,
            transform=ax_f.get_xaxis_transform(),
        )
        handles.append(Line2D([], [], color=BAD_COLOR, ls="", marker="|", ms=10, label="QP failed"))
    finish_axis(ax_f, "cable force [N]", handles=handles)
    ax_f.set_title("cable force per quadrotor: allocated (thick) and actual tension (thin)")

    pairs = log.pairs
    pct, dmin = separation_violation(log)
    pair_colors = distinct_colors(len(pairs))
    for k, (i, j) in enumerate(pairs):
        ax_d.plot(t, log.separation_m[:, k], lw=1.0, color=pair_colors[k], label=f"$d_{{{i}{j}}}$")
    ax_d.axhline(
        log.safety_distance_m,
        color="k",
        ls="--",
        lw=1.3,
        label=f"$d_s$ = {log.safety_distance_m:.3g} m",
    )
    if pairs:
        worst = int(np.argmin(dmin))
        wi, wj = pairs[worst]
        ax_d.set_title(
            f"quadrotor separation: closest pair {wi}-{wj}, min {dmin[worst]:.3g} m "
            f"({pct[worst]:.1f} % below $d_s$)"
        )
    else:
        ax_d.set_title("quadrotor separation (single quadrotor: no pairs)")
    finish_axis(ax_d, "separation [m]")
    ax_d.set_xlabel("time [s]")
    fig.suptitle(_run_title(log, "Forces and separation"))
    return fig


#: The shortest side of a 3-D view's box against its longest. At true scale a long flight (140 m
#: along x, a few metres across) is a strip with its tick labels piled up: shorter sides are
#: stretched to this, and the title says by how much.
MIN_BOX_RATIO = 0.4
#: Snapshot labels closer than this in the view (fractions of its width and height) would
#: overlap: they become one label.
SAME_PLACE = (0.1, 0.03)


def _scaled_box_3d(ax: Any, points: FloatArray, pad: float = 0.05) -> str:
    """Limits from the data range and a box aspect proportional to it (true 1:1:1 scale), with
    sides shorter than :data:`MIN_BOX_RATIO` of the longest stretched to it. Returns the note
    on stretched axes ("" at true scale)."""
    pts = points.reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.size == 0:
        return ""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    min_span = max(0.05 * float(np.max(hi - lo)), 0.2)  # flat paths still get some depth
    span = np.maximum(hi - lo, min_span)
    centre = 0.5 * (lo + hi)
    half = 0.5 * span * (1.0 + 2.0 * pad)
    ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
    ax.set_ylim(centre[1] - half[1], centre[1] + half[1])
    ax.set_zlim(centre[2] - half[2], centre[2] + half[2])
    box = np.maximum(2.0 * half, MIN_BOX_RATIO * 2.0 * half.max())
    ax.set_box_aspect(tuple(box), zoom=0.9)  # room for the axis labels
    stretch = box / (2.0 * half)
    note = ", ".join(f"{name} ×{k:.2g}" for name, k in zip("xyz", stretch, strict=True) if k > 1.05)
    return f"not to scale: {note} against the longest axis" if note else ""


def _snapshot_indices(n_samples: int, count: int = _N_SNAPSHOTS) -> NDArray[np.intp]:
    return np.unique(np.linspace(0, max(n_samples - 1, 0), count).round().astype(np.intp))


def _snapshot_groups(places: FloatArray) -> list[list[int]]:
    """Snapshots (rows of ``places``: where the view shows them, as fractions of its width and
    height) grouped where they are within :data:`SAME_PLACE` of a group's first: one label for
    a load that waited there, or passed behind itself."""
    groups: list[list[int]] = []
    for k, place in enumerate(places):
        near = [g for g in groups if np.all(np.abs(places[g[0]] - place) < SAME_PLACE)]
        if near:
            near[0].append(k)
        else:
            groups.append([k])
    return groups


def _figure_trajectory_3d(log: RunLog) -> Figure:
    """Report Fig. 5: 3D paths with the load box, cables and quadrotors at snapshot times."""
    n = log.n_quadrotors
    fig = new_figure(8.0, 9.0, fixed=True)
    ax: Any = fig.add_subplot(projection="3d")
    p_load = log.load_position_m
    ax.plot(*p_load.T, color="k", lw=1.6, label="load c.g.")
    ax.plot(*log.desired_position_m.T, color="k", lw=1.1, ls="--", label="desired")
    quad_colors = distinct_colors(n)
    for i in range(n):
        ax.plot(
            *log.quad_position_m[:, i].T, color=quad_colors[i], lw=0.8, alpha=0.8, label=f"quad {i}"
        )

    idx = _snapshot_indices(p_load.shape[0])
    drawn: list[FloatArray] = [p_load, log.desired_position_m, log.quad_position_m]
    if idx.size and p_load.shape[0]:
        q_load = log.load_quaternion_wxyz[idx]  # (K, 4)
        corners = box_corners(p_load[idx], q_load, log.load_size_m)  # (K, 8, 3)
        faces = corners[:, np.asarray(BOX_FACES)].reshape(-1, 4, 3)
        ax.add_collection3d(
            Poly3DCollection(faces, facecolor="tan", edgecolor="saddlebrown", lw=0.6, alpha=0.35)
        )
        # cables: load attachment p_L + R_L rho_i  ->  quad attachment p_q + R_q r_i
        p_quad = log.quad_position_m[idx]
        ends = cable_ends(
            p_load[idx],
            q_load,
            p_quad,
            log.quad_quaternion_wxyz[idx],
            log.load_attachment_m,
            log.quad_attachment_m,
        )  # (K, n, 2, 3)
        quad_att = ends[..., 1, :]
        attached = ~log.cable_gone()[idx]  # (K, n): released or broken cables are not drawn
        segments = ends[attached]
        ax.add_collection3d(Line3DCollection(segments, colors="0.25", linewidths=0.9))
        for i in range(n):
            ax.scatter(*p_quad[:, i].T, color=quad_colors[i], marker="X", s=45, depthshade=False)
        drawn += [corners, quad_att]
    ax.plot([], [], color="0.25", lw=0.9, label="cables (snapshots)")
    _draw_lost_vehicles_3d(ax, log)
    note = _scaled_box_3d(ax, np.concatenate([d.reshape(-1, 3) for d in drawn]))
    label_view_axes(ax)
    box = np.asarray(ax.get_box_aspect())
    fig.set_size_inches(9.0, 5.5 + 2.5 * box[2] / box.max())  # a flat view in a lower figure
    if idx.size and p_load.shape[0]:
        _label_snapshots(ax, log.t_s[idx], p_load[idx], corners[:, :, 2].max(axis=1))
    ax.legend(loc="upper left", fontsize="small", ncol=2)
    ax.set_title(_run_title(log, "Trajectory") + (f"\n{note}" if note else ""))
    return fig


#: Behind a label in a 3-D view: readable over the paths and cables it sits on.
_LABEL_BOX = {"boxstyle": "round,pad=0.1", "fc": "white", "alpha": 0.7, "lw": 0}


def _label_snapshots(ax: Any, t_s: FloatArray, place_m: FloatArray, top_m: FloatArray) -> None:
    """One label "t=..." per place the view shows the load at at the snapshot times, above it
    and turned away from the nearer side edge (clear of the tick labels at the view's edges)."""
    from mpl_toolkits.mplot3d import proj3d  # lazy: only with a 3-D view

    limits = (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())
    cube = np.array(np.meshgrid(*limits)).reshape(3, -1)
    cube_2d = np.array(proj3d.proj_transform(*cube, ax.get_proj())[:2]).T
    lo, size = cube_2d.min(axis=0), np.ptp(cube_2d, axis=0)
    shown = np.array(proj3d.proj_transform(*place_m[:, :2].T, top_m, ax.get_proj())[:2]).T
    shown = (shown - lo) / size  # where the view shows each snapshot, 0..1 across it
    for group in _snapshot_groups(shown):
        x, y, z = place_m[group[0], 0], place_m[group[0], 1], top_m[group[0]]
        times = ", ".join(f"{t_s[k]:.3g}" for k in group)
        across = shown[group[0], 0]
        side = "right" if across > 0.6 else "left" if across < 0.4 else "center"
        ax.text(x, y, z, f"t={times} s", fontsize=7, ha=side, va="bottom", bbox=_LABEL_BOX)


def _draw_lost_vehicles_3d(ax: Any, log: RunLog) -> None:
    """Issue 17: each vehicle that left the team, from its fault on, red and dashed (falling or
    holding), with a ring where the fault struck and a cross where it ended."""
    for event in log.faults:
        if not event.removes_cable:
            continue
        path = log.quad_position_m[log.t_s >= event.time_s - 1e-9, event.quad]
        if not path.size:
            continue
        label = f"quad {event.quad} after {event.kind}"
        ax.plot(*path.T, color="red", lw=1.6, ls="--", label=label)
        ax.scatter(*path[0], color="red", marker="o", s=60, facecolors="none", depthshade=False)
        ax.scatter(*path[-1], color="red", marker="x", s=60, depthshade=False)


def mark_faults(fig: Figure, log: RunLog) -> None:
    """Issue 17: every fault (solid red) and the allocation rebuild (dashed) on the time axes."""
    for ax in fig.axes:
        if ax.name == "3d":
            continue
        for event in log.faults:
            ax.axvline(event.time_s, color="red", lw=1.0, alpha=0.8)
        if log.reconfigured_time_s is not None:
            ax.axvline(log.reconfigured_time_s, color="red", lw=1.0, ls="--", alpha=0.8)
    if log.faults:
        what = "; ".join(e.describe() for e in log.faults)
        rebuilt = log.reconfigured_time_s
        when = "" if rebuilt is None else f", team rebuilt at t={rebuilt:.3f} s (dashed)"
        title = fig.get_suptitle()
        fig.suptitle(f"{title}\nfault: {what}{when}" if title else f"fault: {what}{when}")


_RUN_BUILDERS = {
    "states": _figure_states,
    "errors": _figure_errors,
    "forces_separation": _figure_forces_separation,
    "trajectory_3d": _figure_trajectory_3d,
}


def plot_run(
    log: RunLog, out_dir: Path, *, dpi: int = 110, names: Sequence[str] = RUN_FIGURES
) -> dict[str, Path]:
    """Write ``out_dir/<name>.png`` for each of ``names`` (:data:`RUN_FIGURES`: report
    Figs. 2-5)."""
    out_dir = Path(out_dir)
    paths = {}
    for name in names:
        fig = _RUN_BUILDERS[name](log)
        mark_faults(fig, log)
        paths[name] = save_figure(fig, out_dir / f"{name}.png", dpi)
    return paths


# --------------------------------------------------------------------------------------------
# sweep figures
# --------------------------------------------------------------------------------------------
