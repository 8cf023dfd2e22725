"""``slcli run +study=monte_carlo ...``: a Monte-Carlo study inside one Hydra job.

The config is composed once (by Hydra) and the nominal system built once; the samples perturb
it (:mod:`slcli.analysis.study`). ``study.only=i`` reruns sample i alone with its full log;
``study.keep_logs=worst`` reruns the worst ``keep_worst`` samples with theirs under
``worst/sample_<i>/``. A study job also writes a summary.json (status and the failure
probability) so that a sweep over ``study.shard`` has its sweep table; the sweep callback merges
the shards' tables (:func:`merge_study_shards`).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import DictConfig, OmegaConf

from slcli.analysis.study import (
    StudySettings,
    merge_tables,
    run_samples,
    sample_system,
    table_row,
    worst_samples,
    write_study_outputs,
)
from slcli.app.run import EXIT_CODES, simulate_and_write
from slcli.config.build import assemble, build_study
from slcli.config.hashing import config_hash
from slcli.errors import EXIT_CONFIG, EXIT_INTERRUPTED, EXIT_OK, ConfigError, fail
from slcli.files import write_json_atomic
from slcli.scenario.uncertainty import ParameterUncertainty
from slcli.sim.system import System


def _full_log_config(cfg: DictConfig) -> DictConfig:
    """``cfg`` with the MCAP log and the figures switched on (a rerun sample's full log)."""
    full = cfg.copy()
    OmegaConf.set_struct(full, False)
    full.logging.mcap = True
    full.logging.figures = True
    return full


def rerun_sample(
    cfg: DictConfig,
    base: System,
    uncertainty: ParameterUncertainty,
    settings: StudySettings,
    index: int,
    out_dir: Path,
) -> dict[str, Any]:
    """Sample ``index`` alone with its full log in ``out_dir``; its study table row."""
    system, drawn = sample_system(base, uncertainty, settings.seed, index)
    _, summary = simulate_and_write(_full_log_config(cfg), system, out_dir)
    return table_row(index, drawn, summary, settings)


def _progress(done: int, total: int) -> None:
    if done == total or done % max(1, total // 10) == 0:
        print(f"study: {done}/{total} samples", file=sys.stderr, flush=True)


def run_study(cfg: DictConfig, out_dir: Path) -> int:
    """Run the study of ``cfg`` into ``out_dir``; returns the exit code."""
    try:
        settings, uncertainty = build_study(cfg)
        base = assemble(cfg)
    except ConfigError as error:
        write_json_atomic(
            out_dir / "summary.json", {"status": "invalid", "status_reason": str(error)}
        )
        return fail(str(error), EXIT_CONFIG)
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg_hash = config_hash(cfg)
    if settings.only is not None:
        row = rerun_sample(cfg, base, uncertainty, settings, settings.only, out_dir)
        write_study_outputs(pd.DataFrame([row]), settings, out_dir, {"config_hash": cfg_hash})
        print(f"study: sample {settings.only}: {row['status']}, failed={row['failed']} "
              f"({row['failure'] or 'no criterion crossed'}); outputs in {out_dir}")  # fmt: skip
        return EXIT_CODES.get(str(row["status"]), EXIT_OK)
    try:
        table, timing = run_samples(base, uncertainty, settings, cfg_hash, _progress)
    except KeyboardInterrupt:  # SIGINT/SIGTERM: the workers are stopped, nothing half-written
        reason = "interrupted before the last sample: no study table written (rerun the study)"
        interrupted = {"status": "interrupted", "status_reason": reason, "config_hash": cfg_hash}
        write_json_atomic(out_dir / "summary.json", interrupted)
        print(f"study: {reason}", file=sys.stderr)
        return EXIT_INTERRUPTED
    extra = {"config_hash": cfg_hash, "shard": settings.shard, "shards": settings.shards,
             "timing": timing}  # fmt: skip
    stats = write_study_outputs(table, settings, out_dir, extra)
    for index in worst_samples(table, settings):
        rerun_sample(cfg, base, uncertainty, settings, index, out_dir / "worst" / f"sample_{index}")
    low, high = stats["failure_probability_wilson95"]
    summary = {
        "status": "ok",
        "status_reason": "",
        "scenario": str(cfg.scenario.name),
        "study_samples": stats["samples"],
        "study_failures": stats["failures"],
        "failure_probability": stats["failure_probability"],
        "failure_probability_low": low,
        "failure_probability_high": high,
        "most_influential_parameter": stats["most_influential_parameter"],
        "wall_time_s": timing["wall_time_s"],
        "config_hash": cfg_hash,
    }
    write_json_atomic(out_dir / "summary.json", summary)
    print(
        f"study: {stats['samples']} samples, {stats['failures']} failed: P(failure) = "
        f"{stats['failure_probability']:.3f} (95 % Wilson {low:.3f}-{high:.3f}); most "
        f"influential: {stats['most_influential_parameter']}; {timing['wall_time_s']:.1f} s on "
        f"{int(timing['workers'])} workers; outputs in {out_dir}"
    )
    return EXIT_OK


def merge_study_shards(config: DictConfig, sweep_dir: Path) -> bool:
    """Merge the study tables of a sweep's jobs (``study.shard`` = 0..K-1) into the sweep dir;
    False when the sweep's jobs are not studies."""
    tables = sorted(sweep_dir.glob("*/study_summary.csv"))
    if not tables:
        return False
    node = OmegaConf.to_container(config.study, resolve=True)
    assert isinstance(node, dict)
    node.update(shard=0, only=None)
    settings = StudySettings(**{str(k): v for k, v in node.items()})
    merged = merge_tables(tables)
    stats = write_study_outputs(merged, settings, sweep_dir, {"merged_from": len(tables)})
    print(f"study: merged {len(tables)} shards, {stats['samples']} samples, "
          f"P(failure) = {stats['failure_probability']}")  # fmt: skip
    return True
