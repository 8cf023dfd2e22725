"""The tuning studies: one Optuna trial and the study's Pareto figure. ``+sweep=tune_lqr``
tunes the LQR weights on three nominal runs, the report's design on its figure;
``+sweep=tune_robust`` tunes a design over Monte-Carlo samples of the plant and the air
(:mod:`slcli.analysis.robust_tuning`), the design it starts from on its figure.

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

from slcli.analysis.robust_tuning import (
    ROBUST_OBJECTIVES,
    RobustTrialSettings,
    plot_robust_front,
    robust_front,
    robust_metrics,
    robust_objectives,
    sample_result,
)
from slcli.analysis.study import sample_system
from slcli.analysis.tuning import (
    OBJECTIVES,
    PENALTY,
    TRIAL_RUNS,
    meets_targets,
    objectives,
    plot_pareto,
    trial_metrics,
)
from slcli.config.build import assemble, build_study, build_tuning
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


def _node(cfg: DictConfig, key: str) -> dict[str, Any]:
    node = OmegaConf.to_container(cfg[key], resolve=True)
    assert isinstance(node, dict)
    return {str(k): v for k, v in node.items()}


def evaluate_robust(
    nodes: dict[str, dict[str, Any]], settings: RobustTrialSettings, overrides: list[str]
) -> tuple[dict[str, Any], list[float]]:
    """The robust trial of a design (its ``load_controller`` and ``allocation`` nodes): the §5.1
    maneuver for ``settings.samples`` draws of the typical uncertainty in each air."""
    results = {}
    for k, air in enumerate(settings.airs):
        cfg = compose_config(
            [*overrides, "scenario=nominal", "+study=monte_carlo_nominal", *air, *QUIET]
        )
        for key, node in nodes.items():
            cfg[key] = OmegaConf.create(node)
        base = assemble(cfg)
        _, uncertainty = build_study(cfg)
        rows = []
        for index in range(settings.samples):
            system, _ = sample_system(base, uncertainty, settings.seed, index)
            rows.append(sample_result(simulate(system), settings.separation_min_m))
        results[f"air{k}"] = rows
    metrics = robust_metrics(results, settings.tail)
    return metrics, robust_objectives(metrics)


def tune_trial(cfg: DictConfig, out_dir: Path) -> list[float]:
    """One trial: its summary.json (metrics, objectives) and the objectives for Optuna."""
    overrides = passed_on(list(HydraConfig.get().overrides.task))
    names: tuple[str, ...]
    if cfg.tune.get("study") == "tune_robust":
        nodes = {key: _node(cfg, key) for key in ("load_controller", "allocation")}
        metrics, values = evaluate_robust(nodes, build_tuning(cfg), overrides)
        names, reason = ROBUST_OBJECTIVES, ""
    else:
        metrics, values = evaluate(_node(cfg, "load_controller"), overrides)
        names, reason = OBJECTIVES, ""
        if values == list(PENALTY):
            reason = "a run did not finish ok or the hover kick did not decay"
    summary = {
        "status": "penalised" if reason else "ok", "status_reason": reason, **metrics,
        **{f"objective_{k}": v for k, v in zip(names, values, strict=True)},
    }  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out_dir / "summary.json", summary)
    return values


def report_design_metrics(overrides: list[str]) -> dict[str, Any]:
    """The same trial for the report's design (``load_controller=lqr``, Table 4)."""
    return evaluate(_node(compose_config(list(QUIET)), "load_controller"), overrides)[0]


def write_tuning_outputs(
    sweep_dir: Path, table: pd.DataFrame, overrides: list[str], study: str
) -> None:
    """The study's outputs: for ``tune_robust`` :func:`write_robust_outputs`; else
    report_design.json, pareto.png and the targets each trial meets (tuning_targets.csv). The
    reference design flies with the sweep's ``overrides`` (:func:`passed_on`) too."""
    if study == "tune_robust":
        write_robust_outputs(sweep_dir, table, overrides)
        return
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


def write_robust_outputs(sweep_dir: Path, table: pd.DataFrame, overrides: list[str]) -> None:
    """start_design.json (the preset's design on the trials' samples), robust_front.csv (the
    Pareto-optimal trials, best failure fraction first) and robust_pareto.png."""
    own = [o for o in overrides if o.lstrip("+~").startswith("tune.")]  # the trials' samples
    cfg = compose_config(["+sweep=tune_robust", *passed_on(overrides), *own, *QUIET])
    nodes = {key: _node(cfg, key) for key in ("load_controller", "allocation")}
    reference = evaluate_robust(nodes, build_tuning(cfg), passed_on(overrides))[0]
    write_json_atomic(sweep_dir / "start_design.json", reference)
    if table.empty or ROBUST_OBJECTIVES[0] not in table:
        return
    front = robust_front(table)
    write_text_atomic(sweep_dir / "robust_front.csv", front.to_csv(index=False))
    plot_robust_front(table, front, reference, sweep_dir / "robust_pareto.png")
