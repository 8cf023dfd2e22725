"""The LQR tuning study (``slcli run +sweep=tune_lqr``): one Optuna trial, and the
study's Pareto figure with the report's design on it.

Hydra's Optuna sweeper (hydra-optuna-sweeper, multi-objective) proposes the Q/R weights; each
trial is a job whose return value is the list of objectives of
:mod:`slcli.analysis.tuning`. A trial flies its runs with the default config apart from its own
``load_controller`` node.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import DictConfig, OmegaConf

from slcli.analysis.tuning import (
    OBJECTIVES,
    PENALTY,
    TRIAL_RUNS,
    meets_targets,
    objectives,
    plot_pareto,
    trial_metrics,
)
from slcli.config.build import assemble
from slcli.config.compose import compose_config
from slcli.files import write_json_atomic
from slcli.sim.loop import Outcome, simulate

QUIET = ("logging.mcap=false", "logging.figures=false", "logging.table=false", "sim.progress=false")


def trial_outcomes(load_controller: dict[str, Any]) -> dict[str, Outcome]:
    """The runs of one trial with this ``load_controller`` node (resolved)."""
    outcomes = {}
    for name, overrides in TRIAL_RUNS:
        cfg = compose_config([*overrides, *QUIET])
        cfg.load_controller = OmegaConf.create(load_controller)
        outcomes[name] = simulate(assemble(cfg))
    return outcomes


def evaluate(load_controller: dict[str, Any]) -> tuple[dict[str, Any], list[float]]:
    metrics = trial_metrics(trial_outcomes(load_controller))
    return metrics, objectives(metrics)


def tune_trial(cfg: DictConfig, out_dir: Path) -> list[float]:
    """One trial: its summary.json (metrics, objectives) and the objectives for Optuna."""
    node = OmegaConf.to_container(cfg.load_controller, resolve=True)
    assert isinstance(node, dict)
    metrics, values = evaluate({str(k): v for k, v in node.items()})
    penalised = values == list(PENALTY)
    summary = {
        "status": "penalised" if penalised else "ok",
        "status_reason": "a run did not finish ok or the hover kick did not decay"
        if penalised
        else "",
        **metrics,
        **{f"objective_{k}": v for k, v in zip(OBJECTIVES, values, strict=True)},
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out_dir / "summary.json", summary)
    return values


def report_design_metrics() -> dict[str, Any]:
    """The same trial for the report's design (``load_controller=lqr``, Table 4)."""
    node = OmegaConf.to_container(compose_config(list(QUIET)).load_controller, resolve=True)
    assert isinstance(node, dict)
    return evaluate({str(k): v for k, v in node.items()})[0]


def write_tuning_outputs(sweep_dir: Path, table: pd.DataFrame) -> None:
    """report_design.json, pareto.png and the targets each trial meets (tuning_targets.csv)."""
    reference = report_design_metrics()
    write_json_atomic(sweep_dir / "report_design.json", reference)
    if table.empty or OBJECTIVES[0] not in table:
        return
    plot_pareto(table, reference, sweep_dir / "pareto.png")
    rows = []
    for _, row in table.iterrows():
        if row.get("status") not in ("ok", "penalised"):
            continue
        values = {str(name): value for name, value in row.to_dict().items()}
        targets = meets_targets(values, reference["cv_post_violation_pct"])
        rows.append({"job": row["job"], **targets, "all": all(targets.values())})
    pd.DataFrame(rows).to_csv(sweep_dir / "tuning_targets.csv", index=False)
