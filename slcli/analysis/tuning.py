"""Objectives of the LQR tuning study (``+sweep=tune_lqr``) and its Pareto front.

Every trial flies three short runs with the trial's load controller:

* §5.3 (``constant_velocity_disturbance``, 70 s): the attitude error RMS over 60-70 s (does the
  load settle after the 35-s step?), the separation violation after the step, the final position
  error;
* §5.1 (``nominal``, shortened to 40 s: the maneuver ends at 20 s): the separation violation;
* hover with a 0.6 N, 0.5-s lateral kick on the load at 1 s (20 s): does the kick decay?

The three objectives (all minimised) are the §5.3 attitude RMS [deg], the §5.3 post-disturbance
violation [%] and the §5.1 violation [%]. A trial whose runs do not all finish ``ok`` or whose
hover kick does not decay gets the penalty values instead.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from slcli.outputs.metrics import separation_violation_pct
from slcli.sim.loop import Outcome

#: (run name, overrides) of the three runs of a trial.
TRIAL_RUNS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("cv", ("scenario=constant_velocity_disturbance",)),
    ("nominal", ("scenario=nominal", "scenario.duration_s=40")),
    (  # Pulse's defaults: 0.6 N along y from 1 s for 0.5 s
        "hover_kick",
        (
            "scenario=hover",
            "scenario.duration_s=20",
            "scenario.disturbance._target_=slcli.scenario.disturbance.Pulse",
        ),
    ),
)
OBJECTIVES = ("cv_att_rms_60_70_deg", "cv_post_violation_pct", "nominal_violation_pct")
PENALTY = (90.0, 100.0, 100.0)
DISTURBANCE_TIME_S = 35.0  # §5.3
KICK_DECAYED = 0.5  # the hover kick decays: its last-2-s error below half its peak


def _window(outcome: Outcome, start_s: float, stop_s: float = np.inf) -> np.ndarray:
    t = outcome.log.t_s
    return (t >= start_s) & (t <= stop_s)


def _violation(outcome: Outcome, mask: np.ndarray) -> float:
    log = outcome.log
    return float(separation_violation_pct(log.separation_m[mask], log.safety_distance_m).max())


def trial_metrics(outcomes: dict[str, Outcome]) -> dict[str, Any]:
    """The metrics of one trial from its three runs (keys: OBJECTIVES and the targets)."""
    cv, nominal, kick = outcomes["cv"], outcomes["nominal"], outcomes["hover_kick"]
    metrics: dict[str, Any] = {f"{name}_status": o.status for name, o in outcomes.items()}
    late = _window(cv, 60.0, 70.0)
    metrics["cv_att_rms_60_70_deg"] = float(
        np.degrees(np.sqrt(np.mean(cv.log.attitude_error_rad[late] ** 2))) if late.any() else 90.0
    )
    metrics["cv_pos_err_final_m"] = float(np.linalg.norm(cv.log.position_error_m[-1]))
    metrics["cv_pre_violation_pct"] = _violation(cv, ~_window(cv, DISTURBANCE_TIME_S))
    after = _window(cv, DISTURBANCE_TIME_S)
    metrics["cv_post_violation_pct"] = _violation(cv, after) if after.any() else 100.0
    metrics["nominal_violation_pct"] = _violation(nominal, _window(nominal, 0.0))
    error = np.linalg.norm(kick.log.position_error_m, axis=1)
    metrics["hover_kick_peak_m"] = float(error.max())
    tail = _window(kick, kick.log.t_s[-1] - 2.0)
    metrics["hover_kick_residual"] = float(error[tail].max() / max(error.max(), 1e-12))
    metrics["hover_kick_decays"] = metrics["hover_kick_residual"] < KICK_DECAYED
    return metrics


def objectives(metrics: dict[str, Any]) -> list[float]:
    """The values the Optuna sweeper minimises (PENALTY for a failed trial)."""
    finished = all(v == "ok" for k, v in metrics.items() if k.endswith("_status"))
    if not (finished and metrics["hover_kick_decays"]):
        return list(PENALTY)
    return [float(metrics[k]) for k in OBJECTIVES]


def meets_targets(metrics: dict[str, Any], report_post_violation_pct: float) -> dict[str, bool]:
    """The targets a tuned design must meet (docs/results/tuning.md, "Targets")."""
    return {
        "cv_settles": metrics["cv_att_rms_60_70_deg"] < 0.5
        and metrics["cv_pos_err_final_m"] < 0.05,
        "hover_kick_decays": bool(metrics["hover_kick_decays"]),
        "nominal_violation_below_2pct": metrics["nominal_violation_pct"] < 2.0,
        "post_violation_below_report": metrics["cv_post_violation_pct"] < report_post_violation_pct,
    }


def pareto_mask(values: np.ndarray) -> np.ndarray:
    """Rows of ``values`` (trials x objectives, minimised) that no other row dominates."""
    keep = np.ones(len(values), dtype=bool)
    for i, row in enumerate(values):
        dominated = np.all(values <= row, axis=1) & np.any(values < row, axis=1)
        keep[i] = not dominated.any()
    return keep


def plot_pareto(
    table: pd.DataFrame,
    reference: dict[str, Any],
    out_path: Path,
    *,
    chosen: dict[str, Any] | None = None,
    dpi: int = 110,
) -> Path:
    """§5.3 attitude RMS against the post-disturbance violation, coloured by the §5.1
    violation; Pareto-optimal trials ringed, penalised ones grey; the report's design
    (``reference``) starred and a ``chosen`` design's metrics as a diamond."""
    from matplotlib.colors import Normalize  # lazy: matplotlib only when drawing

    from slcli.outputs.figures.common import new_figure, save_figure  # lazy: matplotlib

    numbers = table[list(OBJECTIVES)].apply(pd.to_numeric, errors="coerce")
    valid = numbers.notna().all(axis=1) & (numbers[OBJECTIVES[0]] < PENALTY[0])
    ok = valid & (table["status"] == "ok")
    values = numbers[ok].to_numpy(dtype=float)
    front = pareto_mask(values) if len(values) else np.zeros(0, dtype=bool)
    fig = new_figure(4.8, 8.5)
    ax = fig.subplots()
    bad = numbers[valid & ~ok].to_numpy(dtype=float)
    ax.scatter(bad[:, 1], bad[:, 0], marker="x", color="0.6", s=18, label="penalised")
    norm = Normalize(1.0, max(2.0, float(values[:, 2].max(initial=2.0))))
    points = ax.scatter(values[:, 1], values[:, 0], c=values[:, 2], cmap="viridis", norm=norm, s=22)
    ax.scatter(
        values[front, 1], values[front, 0], facecolors="none", edgecolors="k", s=90,
        label="Pareto-optimal (3 objectives)",
    )  # fmt: skip
    for design, marker, colour, label in (
        (reference, "*", "tab:red", "report design (Table 4, eq. 36)"),
        (chosen, "D", "tab:orange", "load_controller=lqr_tuned"),
    ):
        if design is not None:
            ax.scatter(
                [design["cv_post_violation_pct"]], [design["cv_att_rms_60_70_deg"]],
                marker=marker, s=200 if marker == "*" else 90, color=colour, edgecolors="k",
                label=label, zorder=5,
            )  # fmt: skip
    ax.axhline(0.5, color="tab:red", lw=0.8, ls="--")
    ax.axvline(reference["cv_post_violation_pct"], color="tab:red", lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_xlabel("§5.3 separation violation after the disturbance [%]")
    ax.set_ylabel("§5.3 attitude error RMS over 60-70 s [deg]")
    ax.set_title(f"LQR weights: {len(table)} trials (dashed: 0.5° target, dotted: report design)")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize="small", loc="upper right")
    fig.colorbar(points, ax=ax).set_label("§5.1 separation violation [%]")
    return save_figure(fig, out_path, dpi)
