"""Figures of ``slcli analyze``: the pole map, the kick validation, the root locus of a sweep."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd
from matplotlib.colors import LogNorm, Normalize

from slcli.outputs.figures.common import BAD_COLOR, new_figure, quantity_label, save_figure

if TYPE_CHECKING:
    from slcli.analysis.mode_records import KickValidation, Mode

#: The s-plane panels show modes up to this natural frequency (the slow, load-level ones).
SLOW_MODES_HZ = 2.0


def _damping_rays(ax: Any, radius: float) -> None:
    """Lines of constant damping ratio, labelled at their ends."""
    for k, zeta in enumerate((0.05, 0.2, 0.5, 0.7)):
        end = radius * (0.95 - 0.12 * k)
        x, y = -end * zeta, end * math.sqrt(1.0 - zeta * zeta)
        ax.plot([0, x], [0, y], color="0.8", lw=0.7, zorder=0)
        ax.annotate(f"ζ={zeta:g}", (x, y), fontsize="x-small", color="0.45", ha="right")


def plot_pole_map(modes: list[Mode], out_path: Path, *, title: str = "", dpi: int = 110) -> Path:
    """Continuous-equivalent eigenvalues (all, and the slow ones with damping rays) and the
    period map's eigenvalues against the unit circle."""
    fig = new_figure(4.2, 13.0)
    ax_all, ax_slow, ax_z = fig.subplots(1, 3)
    lam = np.array([m.continuous for m in modes])
    lam = np.concatenate([lam, np.conj(lam[np.abs(lam.imag) > 0])])
    mu = np.array([m.discrete for m in modes])
    mu = np.concatenate([mu, np.conj(mu[np.abs(mu.imag) > 0])])
    unstable = lam.real > 0
    for ax in (ax_all, ax_slow):
        ax.scatter(lam.real[~unstable], lam.imag[~unstable], marker="x", color="tab:blue")
        ax.scatter(lam.real[unstable], lam.imag[unstable], marker="x", color=BAD_COLOR)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel("Re λ [1/s]")
        ax.set_ylabel("Im λ [rad/s]")
        ax.grid(True, alpha=0.3)
    ax_all.set_title("all modes (continuous equivalent)")
    radius = 2 * math.pi * SLOW_MODES_HZ
    _damping_rays(ax_slow, radius)
    ax_slow.set_xlim(-radius, 0.15 * radius)
    ax_slow.set_ylim(-0.05 * radius, radius)
    ax_slow.set_title(f"slow modes (|λ| < 2π·{SLOW_MODES_HZ:g} Hz)")
    least = modes[0]
    ax_slow.annotate(
        f"least damped: {least.frequency_hz:.3g} Hz, ζ={least.damping_ratio:.3g}\n"
        f"{least.dominant_states[0][0]}",
        (least.continuous.real, least.continuous.imag),
        fontsize="small",
        xytext=(8, -18),
        textcoords="offset points",
    )
    circle = np.exp(1j * np.linspace(0, 2 * math.pi, 361))
    ax_z.plot(circle.real, circle.imag, color="k", lw=0.8)
    ax_z.scatter(mu.real, mu.imag, marker="x", color="tab:blue")
    ax_z.set_aspect("equal")
    ax_z.set_xlabel("Re μ [-]")
    ax_z.set_ylabel("Im μ [-]")
    ax_z.set_title("period map (T_opt) eigenvalues")
    ax_z.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    return save_figure(fig, out_path, dpi)


def plot_kick(validation: KickValidation, out_path: Path, *, dpi: int = 110) -> Path:
    """Nonlinear response of the kicked coordinate against the linear model's."""
    fig = new_figure(3.6, 9.0)
    ax = fig.subplots()
    v = validation
    ax.plot(v.t_s, v.signal, label="nonlinear loop (eq. 11 cables, warm-started SQP)")
    ax.plot(v.t_s, v.prediction, "--", label="linearised period map")
    ax.set_xlabel("time after the kick [s]")
    ax.set_ylabel(quantity_label(v.state))
    ax.set_title(
        f"kick: {v.nonlinear_frequency_hz:.4g} Hz / {v.nonlinear_decay_per_s:.4g} 1/s "
        f"(linear {v.linear_frequency_hz:.4g} Hz / {v.linear_decay_per_s:.4g} 1/s)"
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return save_figure(fig, out_path, dpi)


def plot_root_locus(
    sweep_dir: Path, table: pd.DataFrame, out_path: Path, *, dpi: int = 110
) -> Path | None:
    """The slow modes of every job of an analyze sweep, coloured by the first swept value, and
    the least-damped mode's damping ratio against it. None when no job wrote modes.json."""
    swept = [c for c in table.columns if "." in str(c) and table[c].nunique() > 1]
    jobs: list[tuple[Any, np.ndarray]] = []
    for _, row in table.iterrows():
        path = sweep_dir / str(int(row["job"])) / "modes.json"
        if not path.exists():
            continue
        modes = json.loads(path.read_text())["modes"]
        lam = np.array([complex(*m["eigenvalue"]) for m in modes])
        jobs.append((row[swept[0]] if swept else row["job"], lam))
    if not jobs:
        return None
    key = swept[0] if swept else "job"
    values = [v for v, _ in jobs]
    numeric = all(isinstance(v, int | float) for v in values)
    positions = np.asarray(values, float) if numeric else np.arange(len(values), dtype=float)
    low, high = float(positions.min()), float(max(positions.max(), positions.min() + 1e-12))
    logarithmic = numeric and low > 0 and high / low > 20  # values over decades
    norm = LogNorm(low, high) if logarithmic else Normalize(low, high)
    fig = new_figure(4.6, 12.0)
    ax, ax_zeta = fig.subplots(1, 2, width_ratios=[1.6, 1.0])
    radius = 2 * math.pi * SLOW_MODES_HZ
    _damping_rays(ax, radius)
    scatter = None
    for position, lam in zip(positions, (lam for _, lam in jobs), strict=True):
        slow = lam[np.abs(lam) < radius]
        scatter = ax.scatter(
            slow.real,
            np.abs(slow.imag),
            c=np.full(slow.size, position),
            cmap="viridis",
            norm=norm,
            marker="x",
        )
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlim(-radius, 0.15 * radius)
    ax.set_ylim(-0.05 * radius, radius)
    ax.set_xlabel("Re λ [1/s]")
    ax.set_ylabel("|Im λ| [rad/s]")
    ax.set_title(f"root locus over {key}")
    ax.grid(True, alpha=0.3)
    if scatter is not None:
        bar = fig.colorbar(scatter, ax=ax)
        bar.set_label(quantity_label(key))
        if not numeric:
            bar.set_ticks(positions.tolist(), labels=[str(v) for v in values])
    zeta = [(-lam.real / np.abs(lam)).min() for _, lam in jobs]
    ax_zeta.plot(positions, zeta, "o-")
    ax_zeta.axhline(0.0, color=BAD_COLOR, lw=0.8)
    ax_zeta.set_xlabel(quantity_label(key))
    if logarithmic:
        ax_zeta.set_xscale("log")
    ax_zeta.set_ylabel("least damping ratio ζ [-]")
    if not numeric:
        ax_zeta.set_xticks(positions, [str(v) for v in values])
    ax_zeta.grid(True, alpha=0.3)
    return save_figure(fig, out_path, dpi)
