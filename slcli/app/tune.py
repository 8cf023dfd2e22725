"""The LQR tuning study (``slcli run +sweep=tune_lqr``, issue 14): one Optuna trial, and the
study's Pareto figure with the report's design on it.

Hydra's Optuna sweeper (hydra-optuna-sweeper, multi-objective) proposes the Q/R weights; each
trial is a job whose return value is the list of objectives of
:mod:`slcli.analysis.tuning`. A trial flies its runs with the default config apart from its own
``load_controller`` node and the user's overrides of everything else (the plant, the allocation).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pandas as pd
from hydra.core.hydra_config import HydraConfig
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
from slcli.files import write_json_atomic, write_text_atomic
from slcli.sim.loop import simulate

QUIET = ("logging.mcap=false", "logging.figures=false", "logging.table=false", "sim.progress=false")


#: What a trial's runs set themselves (their scenario and load controller) or what belongs to
#: the sweep (its parameters, Hydra's keys): a user's override of these is not passed on.
TRIAL_OWN = ("scenario", "load_controller", "params", "sweep", "tune", "hydra")


def passed_on(task_overrides: list[str]) -> list[str]:
    """The user's overrides that every run of a trial flies with (the plant, the allocation, the
    wind...): all but those of :data:`TRIAL_OWN`."""
    return [o for o in task_overrides if re.split(r"[./=]", o.lstrip("+~"))[0] not in TRIAL_OWN]


def trial_configs(load_controller: dict[str, Any], overrides: list[str]) -> dict[str, DictConfig]:
    """The configs of one trial's runs with this ``load_controller`` node (resolved) and the
    user's ``overrides`` (:func:`passed_on`)."""
    configs = {}
    for name, run in TRIAL_RUNS:
        cfg = compose_config([*overrides, *run, *QUIET])
        cfg.load_controller = OmegaConf.create(load_controller)
        configs[name] = cfg
    return configs


def evaluate(
    load_controller: dict[str, Any], overrides: list[str]
) -> tuple[dict[str, Any], list[float]]:
    configs = trial_configs(load_controller, overrides)
    metrics = trial_metrics({name: simulate(assemble(cfg)) for name, cfg in configs.items()})
    return metrics, objectives(metrics)


def tune_trial(cfg: DictConfig, out_dir: Path) -> list[float]:
    """One trial: its summary.json (metrics, objectives) and the objectives for Optuna."""
    node = OmegaConf.to_container(cfg.load_controller, resolve=True)
    assert isinstance(node, dict)
    overrides = passed_on(list(HydraConfig.get().overrides.task))
    metrics, values = evaluate({str(k): v for k, v in node.items()}, overrides)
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


def report_design_metrics(overrides: list[str]) -> dict[str, Any]:
    """The same trial for the report's design (``load_controller=lqr``, Table 4)."""
    node = OmegaConf.to_container(compose_config(list(QUIET)).load_controller, resolve=True)
    assert isinstance(node, dict)
    return evaluate({str(k): v for k, v in node.items()}, overrides)[0]


def write_tuning_outputs(sweep_dir: Path, table: pd.DataFrame, overrides: list[str]) -> None:
    """report_design.json, pareto.png and the targets each trial meets (tuning_targets.csv);
    the report's design flies with the sweep's ``overrides`` (:func:`passed_on`) too."""
    reference = report_design_metrics(passed_on(overrides))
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
    write_text_atomic(sweep_dir / "tuning_targets.csv", pd.DataFrame(rows).to_csv(index=False))
