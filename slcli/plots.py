"""Report figures from a :class:`~slcli.runlog.RunLog` and from sweep result tables.

``plot_run`` writes the per-run figures in the style of the report's Figures 2-5 (states,
errors, forces and separation, 3D trajectory); ``plot_sweep_line`` and ``plot_sweep_heatmap``
draw one metric of a parameter sweep. Desired values are dashed, actual values solid.

Everything is drawn on the non-interactive Agg backend with explicit
:class:`matplotlib.figure.Figure` objects (no pyplot state), and every PNG is written through
:func:`slcli.io.atomic.atomic_path`, so a killed run never leaves a half-written image.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402
from numpy.typing import ArrayLike, NDArray  # noqa: E402

from slcli.io.atomic import atomic_path  # noqa: E402
from slcli.metrics import separation_violation_pct  # noqa: E402
from slcli.model.rotation import quaternions_to_matrices  # noqa: E402
from slcli.runlog import RunLog  # noqa: E402

FloatArray = NDArray[np.float64]

RUN_FIGURES = ("states", "errors", "forces_separation", "trajectory_3d")

_XYZ_COLORS = ("tab:blue", "tab:orange", "tab:green")
_BAD_COLOR = "tab:red"
_N_SNAPSHOTS = 5  # start, three intermediate times, end (Fig. 5)

# Box corners are indexed 4*ix + 2*iy + iz with i* = 0 for the -half and 1 for the +half side.
_BOX_SIGNS = np.array(
    [[sx, sy, sz] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0) for sz in (-1.0, 1.0)]
)
BOX_EDGES: tuple[tuple[int, int], ...] = tuple(
    (i, i | bit) for bit in (4, 2, 1) for i in range(8) if not i & bit
)
"""The 12 edges of the box as corner index pairs; the first 4 run along the body x axis."""
BOX_FACES: tuple[tuple[int, int, int, int], ...] = (
    (0, 1, 3, 2),  # -x
    (4, 5, 7, 6),  # +x
    (0, 1, 5, 4),  # -y
    (2, 3, 7, 6),  # +y
    (0, 2, 6, 4),  # -z
    (1, 3, 7, 5),  # +z
)


# --------------------------------------------------------------------------------------------
# geometry helpers
# --------------------------------------------------------------------------------------------


def quat_to_rotmat(q_wxyz: ArrayLike) -> FloatArray:
    """Rotation matrices (..., 3, 3) from scalar-first quaternions (..., 4), body -> world (eq. 3).

    Quaternions are normalised first, so slightly drifted logged values are fine.
    """
    q = np.asarray(q_wxyz, dtype=float)
    return quaternions_to_matrices(q / np.linalg.norm(q, axis=-1, keepdims=True))


def box_corners(position_m: ArrayLike, q_wxyz: ArrayLike, size_m: ArrayLike) -> FloatArray:
    """World-frame corners (..., 8, 3) of a box of edge lengths ``size_m`` at the given pose.

    ``position_m`` (..., 3) is the box centre, ``q_wxyz`` (..., 4) its body -> world attitude;
    corner ``k`` sits at body offset ``_BOX_SIGNS[k] * size_m / 2`` (index 4*ix + 2*iy + iz).
    """
    half = 0.5 * _BOX_SIGNS * np.asarray(size_m, dtype=float)  # (8, 3) body frame
    rot = quat_to_rotmat(q_wxyz)  # (..., 3, 3)
    offsets = np.einsum("...ij,kj->...ki", rot, half)
    return np.asarray(position_m, dtype=float)[..., None, :] + offsets


def _body_points_world(
    position_m: FloatArray, q_wxyz: FloatArray, body_points_m: FloatArray
) -> FloatArray:
    """``p + R(q) r`` for body points; position (..., 3), q (..., 4), points broadcast (..., 3)."""
    return position_m + np.einsum("...ij,...j->...i", quat_to_rotmat(q_wxyz), body_points_m)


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
        color = _XYZ_COLORS[k % len(_XYZ_COLORS)]
        actual_lines += ax.plot(t, actual[:, k], color=color, lw=1.3, label=f"${name}$")
        if desired is not None:
            desired_lines += ax.plot(
                t, desired[:, k], color=color, lw=1.1, ls="--", label=_desired_label(name)
            )
    _finish_axis(ax, ylabel, handles=actual_lines + desired_lines)


def _finish_axis(ax: Axes, ylabel: str, *, handles: Sequence[Any] | None = None) -> None:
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


def _distinct_colors(count: int) -> list[Any]:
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


def _run_title(log: RunLog, what: str) -> str:
    name = f" - {log.scenario}" if log.scenario else ""
    return f"{what}{name} ({log.n_quadrotors} quadrotors)"


# --------------------------------------------------------------------------------------------
# per-run figures (report Figs. 2-5)
# --------------------------------------------------------------------------------------------


def _figure_states(log: RunLog) -> Figure:
    """Report Fig. 2: load position, attitude and velocity, actual vs desired."""
    t = log.t_s
    fig = new_figure(8.5)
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
    fig = new_figure(8.5)
    ax_p, ax_a, ax_v = fig.subplots(3, 1, sharex=True)
    _plot_components(
        ax_p, t, log.position_error_m, names=("e_x", "e_y", "e_z"), ylabel="position error [m]"
    )
    euler_err_deg = np.rad2deg(_wrap_pi(log.desired_euler_rad - log.load_euler_rad))
    ax_a.plot(t, np.rad2deg(log.attitude_error_rad), color="k", lw=1.5, label=r"$\|e_R\|$ angle")
    for k, name in enumerate((r"\phi", r"\theta", r"\psi")):
        ax_a.plot(t, euler_err_deg[:, k], color=_XYZ_COLORS[k], lw=1.0, label=f"$e_{{{name}}}$")
    _finish_axis(ax_a, "attitude error [deg]")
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
    fig = new_figure(9.5)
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

    quad_colors = _distinct_colors(n)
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
            color=_BAD_COLOR,
            ms=10,
            mew=1.5,
            transform=ax_f.get_xaxis_transform(),
        )
        handles.append(
            Line2D([], [], color=_BAD_COLOR, ls="", marker="|", ms=10, label="QP failed")
        )
    _finish_axis(ax_f, "cable force [N]", handles=handles)
    ax_f.set_title("cable force per quadrotor: allocated (thick) and actual tension (thin)")

    pairs = log.pairs
    pct, dmin = separation_violation(log)
    pair_colors = _distinct_colors(len(pairs))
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
    _finish_axis(ax_d, "separation [m]")
    ax_d.set_xlabel("time [s]")
    fig.suptitle(_run_title(log, "Forces and separation"))
    return fig


def _equal_aspect_3d(ax: Any, points: FloatArray, pad: float = 0.05) -> None:
    """Limits from the data range and a box aspect proportional to it (true 1:1:1 scale)."""
    pts = points.reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.size == 0:
        return
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    min_span = max(0.05 * float(np.max(hi - lo)), 0.2)  # flat paths still get some depth
    span = np.maximum(hi - lo, min_span)
    centre = 0.5 * (lo + hi)
    half = 0.5 * span * (1.0 + 2.0 * pad)
    ax.set_xlim(centre[0] - half[0], centre[0] + half[0])
    ax.set_ylim(centre[1] - half[1], centre[1] + half[1])
    ax.set_zlim(centre[2] - half[2], centre[2] + half[2])
    ax.set_box_aspect(tuple(2.0 * half))


def _snapshot_indices(n_samples: int, count: int = _N_SNAPSHOTS) -> NDArray[np.intp]:
    return np.unique(np.linspace(0, max(n_samples - 1, 0), count).round().astype(np.intp))


def _figure_trajectory_3d(log: RunLog) -> Figure:
    """Report Fig. 5: 3D paths with the load box, cables and quadrotors at snapshot times."""
    n = log.n_quadrotors
    fig = new_figure(8.0, 9.0)
    ax: Any = fig.add_subplot(projection="3d")
    p_load = log.load_position_m
    ax.plot(*p_load.T, color="k", lw=1.6, label="load c.g.")
    ax.plot(*log.desired_position_m.T, color="k", lw=1.1, ls="--", label="desired")
    quad_colors = _distinct_colors(n)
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
        load_att = _body_points_world(
            p_load[idx][:, None, :], q_load[:, None, :], log.load_attachment_m[None]
        )  # (K, n, 3)
        p_quad = log.quad_position_m[idx]
        quad_att = _body_points_world(
            p_quad, log.quad_quaternion_wxyz[idx], log.quad_attachment_m[None]
        )
        segments = np.stack([load_att, quad_att], axis=2).reshape(-1, 2, 3)
        ax.add_collection3d(Line3DCollection(segments, colors="0.25", linewidths=0.9))
        for i in range(n):
            ax.scatter(*p_quad[:, i].T, color=quad_colors[i], marker="X", s=45, depthshade=False)
        for k, j in enumerate(idx):
            top = corners[k, :, 2].max()
            ax.text(p_load[j, 0], p_load[j, 1], top, f" t={log.t_s[j]:.3g}s", fontsize=7)
        drawn += [corners, quad_att]
    ax.plot([], [], color="0.25", lw=0.9, label="cables (snapshots)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    _equal_aspect_3d(ax, np.concatenate([d.reshape(-1, 3) for d in drawn]))
    ax.legend(loc="upper left", fontsize="small", ncol=2)
    ax.set_title(_run_title(log, "Trajectory"))
    return fig


_RUN_BUILDERS = {
    "states": _figure_states,
    "errors": _figure_errors,
    "forces_separation": _figure_forces_separation,
    "trajectory_3d": _figure_trajectory_3d,
}


def plot_run(log: RunLog, out_dir: Path, *, dpi: int = 110) -> dict[str, Path]:
    """Write ``out_dir/<name>.png`` for each name in :data:`RUN_FIGURES` (report Figs. 2-5)."""
    out_dir = Path(out_dir)
    return {
        name: save_figure(_RUN_BUILDERS[name](log), out_dir / f"{name}.png", dpi)
        for name in RUN_FIGURES
    }


# --------------------------------------------------------------------------------------------
# sweep figures
# --------------------------------------------------------------------------------------------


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
        groups = [(g, (df[group] == g).to_numpy()) for g in _sorted_unique(df[group])]
    ok = (status == "ok").to_numpy()
    finite = np.isfinite(ys)
    group_colors = _distinct_colors(len(groups))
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
            color=_BAD_COLOR,
            ms=9,
            mec="k",
            mew=0.5,
            label="status ≠ ok",
            zorder=5,
        )
        for xv, yv, s in zip(xs[bad], ys[bad], status[bad], strict=True):
            ax.annotate(
                s, (xv, yv), xytext=(4, 4), textcoords="offset points", fontsize=7, color=_BAD_COLOR
            )
    nan_rows = ~finite
    if nan_rows.any():
        ax.plot(
            xs[nan_rows],
            np.full(int(nan_rows.sum()), 0.02),
            "v",
            color=_BAD_COLOR,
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
                color=_BAD_COLOR,
            )
    if not finite.any():
        ax.text(0.5, 0.5, "no finite values", transform=ax.transAxes, ha="center", va="center")
    if cats is not None:
        ax.set_xticks(range(len(cats)), cats, rotation=30, ha="right")
    ax.set_xlabel(x)
    ax.set_ylabel(metric)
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
    fig.colorbar(image, ax=ax, label=metric)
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
                        edgecolor=_BAD_COLOR,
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
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    note = "  (hatched ✗: status ≠ ok)" if bad_status else ""
    if not finite.size:
        note += "  - no finite values"
    ax.set_title((title or f"{metric} over {x} × {y}") + note)
    return save_figure(fig, Path(out_path), 110)
