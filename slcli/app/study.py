"""``slcli run +study=monte_carlo ...``: a Monte-Carlo study inside one Hydra job.

The config is composed once (by Hydra) and the nominal system built once; the samples perturb
it (:mod:`slcli.analysis.study`). ``study.only=i`` reruns sample i alone with its full log;
``study.keep_logs=worst`` reruns the worst ``keep_worst`` samples with theirs under
``worst/sample_<i>/``. A study job also writes a summary.json (status and the failure
probability) so that a sweep over ``study.shard`` has its sweep table; the sweep callback merges
the shards' tables (:func:`merge_study_shards`).
"""

from __future__ import annotations

import contextlib
import shutil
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
    study_stats,
    table_row,
    worst_samples,
    write_study_outputs,
)
from slcli.app.run import EXIT_CODES, simulate_and_write
from slcli.config.build import assemble, build_study
from slcli.config.hashing import config_hash
from slcli.errors import EXIT_CONFIG, EXIT_INTERRUPTED, EXIT_OK, ConfigError, OutputError, fail
from slcli.files import write_json_atomic
from slcli.processes import interrupt_on_signals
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
    """The first sample (the study is under way), every tenth of the samples, the last."""
    if done in (1, total) or done % max(1, total // 10) == 0:
        print(f"study: {done}/{total} samples", file=sys.stderr, flush=True)


def run_study(cfg: DictConfig, out_dir: Path) -> int:
    """Run the study of ``cfg`` into ``out_dir``; returns the exit code.

    A signal in any phase (samples, tables, figures, reruns) stops the study: the file being
    written is dropped, summary.json says ``interrupted`` (exit 130). When an output cannot be
    written, summary.json still says what the study found, with ``output_error`` (exit 4)."""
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
    summary: dict[str, Any] = {"config_hash": cfg_hash}
    try:
        with interrupt_on_signals():  # the start-up handler (exit at once) ends here
            return _study_phases(cfg, base, uncertainty, settings, out_dir, summary)
    except KeyboardInterrupt:  # the workers are stopped, the file being written dropped
        done = "status" in summary  # the samples had finished: their outputs were being written
        reason = (
            "interrupted while writing the outputs: the study's files are incomplete (rerun it)"
            if done
            else "interrupted before the last sample: no study table written (rerun the study)"
        )
        interrupted = summary | {"status": "interrupted", "status_reason": reason}
        write_json_atomic(out_dir / "summary.json", interrupted)
        print(f"study: {reason}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OutputError as error:
        if "status" in summary and error.filename != str(out_dir / "summary.json"):
            with contextlib.suppress(OutputError):
                write_json_atomic(out_dir / "summary.json", summary | {"output_error": str(error)})
        raise


def _study_phases(
    cfg: DictConfig,
    base: System,
    uncertainty: ParameterUncertainty,
    settings: StudySettings,
    out_dir: Path,
    summary: dict[str, Any],
) -> int:
    """The study's samples, then its outputs; ``summary`` gets the study's result as soon as
    the samples are done (what summary.json says if a later phase fails)."""
    cfg_hash = summary["config_hash"]
    if settings.only is not None:
        row = rerun_sample(cfg, base, uncertainty, settings, settings.only, out_dir)
        write_study_outputs(pd.DataFrame([row]), settings, out_dir, {"config_hash": cfg_hash})
        print(f"study: sample {settings.only}: {row['status']}, failed={row['failed']} "
              f"({row['failure'] or 'no criterion crossed'}); outputs in {out_dir}")  # fmt: skip
        return EXIT_CODES.get(str(row["status"]), EXIT_OK)
    table, timing = run_samples(base, uncertainty, settings, cfg_hash, _progress)
    stats = study_stats(table, settings)
    low, high = stats["failure_probability_wilson95"]
    summary.update(
        status="ok",
        status_reason="",
        scenario=str(cfg.scenario.name),
        study_samples=stats["samples"],
        study_failures=stats["failures"],
        failure_probability=stats["failure_probability"],
        failure_probability_low=low,
        failure_probability_high=high,
        most_influential_parameter=stats["most_influential_parameter"],
        wall_time_s=timing["wall_time_s"],
    )
    extra = {"config_hash": cfg_hash, "shard": settings.shard, "shards": settings.shards,
             "timing": timing}  # fmt: skip
    write_study_outputs(table, settings, out_dir, extra)
    shutil.rmtree(out_dir / "worst", ignore_errors=True)  # an earlier study's reruns
    for index in worst_samples(table, settings):
        rerun_sample(cfg, base, uncertainty, settings, index, out_dir / "worst" / f"sample_{index}")
    write_json_atomic(out_dir / "summary.json", summary)
    probability = stats["failure_probability"]
    shown = "n/a" if probability is None else f"{probability:.3f}"
    print(
        f"study: {stats['samples']} samples, {stats['failures']} failed: P(failure) = "
        f"{shown} (95 % Wilson {low:.3f}-{high:.3f}); most "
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
    settings = StudySettings(**{str(k): v for k, v in node.items() if k != "_target_"})
    merged = merge_tables(tables)
    stats = write_study_outputs(merged, settings, sweep_dir, {"merged_from": len(tables)})
    print(f"study: merged {len(tables)} shards, {stats['samples']} samples, "
          f"P(failure) = {stats['failure_probability']}")  # fmt: skip
    return True
