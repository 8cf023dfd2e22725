"""Objectives of the robust tuning study (``+sweep=tune_robust``): a design tuned over
Monte-Carlo samples of the plant and the air, not for one nominal run.

Every trial flies the §5.1 maneuver for ``samples`` draws of the typical uncertainty in each
of the study's airs (a wind with light Dryden turbulence on a mean, the study presets' light
turbulence), with the trial's load controller and allocation. A sample fails as in a study
(status not ok, or two quadrotors closer than ``separation_min_m``). The two objectives, both
minimised, are the fraction of samples that failed and the tail of the load's attitude error:
the conditional value at risk, the mean of the worst ``tail`` share of the samples' largest
attitude errors, a failed sample counting as :data:`FAILED_ATTITUDE_DEG`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import pandas as pd

from slcli.analysis.tuning import pareto_mask
from slcli.rules import POSITIVE, Range
from slcli.sim.loop import Outcome

ROBUST_OBJECTIVES = ("failure_fraction", "att_err_max_cvar_deg")
FAILED_ATTITUDE_DEG = 90.0  # a failed sample's attitude error in the tail statistic


@dataclass
class RobustTrialSettings:
    """The ``tune`` node of ``+sweep=tune_robust``: what one trial flies."""

    study: str = "tune_robust"
    samples: Annotated[int, Range(1)] = 8
    seed: Annotated[int, Range(0)] = 100  # the draws; a validation study uses another seed
    tail: Annotated[float, Range(0.0, 1.0, low_open=True)] = 0.25
    separation_min_m: Annotated[float, POSITIVE] = 1.0
    #: the airs, each a list of overrides (the wind group and its keys)
    airs: list[list[str]] = field(default_factory=list)


def conditional_value_at_risk(values: Iterable[float], tail: float) -> float:
    """The mean of the largest ceil(tail n) of the n values."""
    ordered = np.sort(np.asarray(list(values), dtype=float))[::-1]
    if ordered.size == 0:
        raise ValueError("conditional_value_at_risk: no values")
    return float(ordered[: max(1, math.ceil(tail * ordered.size))].mean())


def sample_result(outcome: Outcome, separation_min_m: float) -> tuple[bool, float]:
    """(failed, largest attitude error [deg]) of one sample."""
    log = outcome.log
    failed = outcome.status != "ok" or float(log.separation_m.min()) < separation_min_m
    attitude_deg = math.degrees(float(np.max(log.attitude_error_rad)))
    if failed or not math.isfinite(attitude_deg):
        return True, FAILED_ATTITUDE_DEG
    return False, attitude_deg


def robust_metrics(results: dict[str, list[tuple[bool, float]]], tail: float) -> dict[str, Any]:
    """The trial's metrics from each air's sample results: the failure fraction per air and
    overall, and the attitude tail over every sample (keys: ROBUST_OBJECTIVES and per air)."""
    every = [r for rows in results.values() for r in rows]
    metrics: dict[str, Any] = {
        f"air{k}_failure_fraction": float(np.mean([f for f, _ in rows]))
        for k, rows in enumerate(results.values())
    }
    metrics["failure_fraction"] = float(np.mean([f for f, _ in every]))
    metrics["att_err_max_cvar_deg"] = conditional_value_at_risk([a for _, a in every], tail)
    return metrics


def robust_objectives(metrics: dict[str, Any]) -> list[float]:
    """The values the Optuna sweeper minimises."""
    return [float(metrics[k]) for k in ROBUST_OBJECTIVES]


def robust_front(table: pd.DataFrame) -> pd.DataFrame:
    """The trials of the sweep table that no other trial beats on both objectives, lowest
    failure fraction first (ties: the smaller attitude tail)."""
    numbers = table[list(ROBUST_OBJECTIVES)].apply(pd.to_numeric, errors="coerce")
    valid = numbers.notna().all(axis=1) & (table.get("status") == "ok")
    rows = table[valid]
    front = rows[pareto_mask(numbers[valid].to_numpy(dtype=float))]
    return front.sort_values(list(ROBUST_OBJECTIVES)).reset_index(drop=True)


def plot_robust_front(
    table: pd.DataFrame, front: pd.DataFrame, start: dict[str, Any], out_path: Path, dpi: int = 110
) -> Path:
    """Failure fraction against the attitude tail for every trial, the Pareto-optimal ones
    ringed and the design the study started from starred."""
    from slcli.outputs.figures.common import new_figure, save_figure  # lazy: matplotlib

    numbers = table[list(ROBUST_OBJECTIVES)].apply(pd.to_numeric, errors="coerce").dropna()
    fig = new_figure(4.6, 7.0)
    ax = fig.subplots()
    ax.scatter(numbers.iloc[:, 1], numbers.iloc[:, 0], s=22, color="tab:blue", label="trial")
    ax.scatter(
        front[ROBUST_OBJECTIVES[1]], front[ROBUST_OBJECTIVES[0]], facecolors="none",
        edgecolors="k", s=90, label="Pareto-optimal",
    )  # fmt: skip
    ax.scatter(
        [start[ROBUST_OBJECTIVES[1]]], [start[ROBUST_OBJECTIVES[0]]], marker="*", s=200,
        color="tab:red", edgecolors="k", label="start design", zorder=5,
    )  # fmt: skip
    ax.set_xlabel("attitude error max, CVaR of the worst samples [deg]")
    ax.set_ylabel("failure fraction of the samples [-]")
    ax.set_title(f"Robust tuning: {len(table)} trials")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best")  # clear of the points
    return save_figure(fig, out_path, dpi)
