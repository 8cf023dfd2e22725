"""Monte-Carlo studies: N samples of one scenario, each with the plant's parameters
drawn around their nominal values and its own turbulence realisation, run over all cores.

The config is composed and the nominal :class:`~slcli.sim.system.System` built once; sample i
is that system with the plant drawn by the ``uncertainty`` plugin from the generator seeded by
(study seed, i) and the wind reseeded from the same sequence, so a sample's draws depend on its
index alone (not on N, the shard or the worker). The controllers keep the nominal design:
``design_plant`` is the nominal plant. Worker processes are forked from the process that built
the system, so they start with its compiled kernels, imports and LQR design in memory.

Outputs: ``study_summary.csv`` (one row per sample: index, status, failure, drawn parameters,
every scalar summary metric), ``study_stats.json`` (per metric mean, p5/p50/p95, max; failure
probability with its 95 % Wilson interval; the drawn parameter most correlated with failure)
and figures (CDFs of key metrics, failure against the most influential parameter).
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Generator, Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import pandas as pd

from slcli.files import write_json_atomic, write_text_atomic
from slcli.outputs.summary import summary_for
from slcli.processes import forked_results, interrupt_on_signals
from slcli.rules import Keys, OneOf, Range, memory_budget_bytes
from slcli.scenario.uncertainty import ParameterUncertainty
from slcli.sim.loop import simulate
from slcli.sim.system import System

#: Summary keys that are lists or timing (a table row must be the same on every rerun).
EXCLUDED_KEYS = (
    "cable_force_final_N",
    "lqr_gain",
    "config_hash",
    "wall_time_s",
    "realtime_factor",
    "qp_solve_time_median_us",
    "control_time_median_us",
    "mpc_solve_time_median_us",
    "scenario",
    "n_quadrotors",
)
#: The metrics whose CDFs the study plots (those present in the table).
KEY_METRICS = (
    "separation_min_m",
    "pos_err_max_m",
    "att_err_max_deg",
    "cable_tension_max_N",
    "thrust_ratio_max",
    "wind_speed_rms_mps",
)
PARAMETER_PREFIX = "draw:"
FAILURE_FIGURE = "failure_vs_parameter.png"
#: The columns of a table without samples (an empty shard): what the merge needs.
EMPTY_COLUMNS = ("sample", "failed", "failure", "status")
#: The numeric metrics of a study table: every scalar of summary.json but status, reason and
#: EXCLUDED_KEYS (a test checks this against a real run's summary). Those of a fault or a
#: terrain that the run does not have are null, which fails any criterion on them.
METRICS = (
    "sim_time_s", "pos_err_rms_m", "pos_err_max_m", "pos_err_final_m", "att_err_rms_deg",
    "att_err_max_deg", "att_err_final_deg", "settled", "settling_time_s", "separation_min_m",
    "separation_violation_max_pct", "cable_tension_min_N", "cable_tension_max_N",
    "cable_slack_time_s", "thrust_max_N", "thrust_ratio_max", "qp_solves", "qp_failures",
    "qp_relaxed", "agl_err_rms_m", "agl_err_max_m", "clearance_min_load_m",
    "clearance_min_quad_m", "clearance_binding_periods", "wind_speed_rms_mps", "fault_time_s",
    "reconfigured_time_s", "post_fault_pos_err_max_m", "post_fault_att_err_max_deg",
    "post_fault_separation_min_m", "post_fault_tension_max_N", "fault_clearance_min_m",
)  # fmt: skip
#: Bytes of one table row while a study runs (a dict of ~60 entries, its pickled copy from the
#: worker, its DataFrame cells): bounds the samples one job may hold.
BYTES_PER_ROW = 20_000

Criteria = Annotated[Mapping[str, float], Keys(*METRICS)]


def core_count() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


@dataclass(frozen=True)
class StudySettings:
    """The ``study`` config node (docs/how-to/studies.md); the fields' allowed values as
    :mod:`slcli.rules` declares them, the checks across fields in ``__post_init__``."""

    samples: Annotated[int, Range(1)] = 100
    seed: Annotated[int, Range(0)] = 0
    only: Annotated[int, Range(0)] | None = None  # rerun sample i alone, with its full log
    shard: Annotated[int, Range(0)] = 0  # this job runs the samples i with i % shards == shard
    shards: Annotated[int, Range(1)] = 1
    # none | worst: rerun the worst keep_worst samples with full logs
    keep_logs: Annotated[str, OneOf("none", "worst")] = "none"
    keep_worst: Annotated[int, Range(0)] = 3
    # the metric that ranks samples (lowest is worst)
    worst_by: Annotated[str, OneOf(*METRICS)] = "separation_min_m"
    failure_below: Criteria = field(default_factory=dict)  # metric < value: failure
    failure_above: Criteria = field(default_factory=dict)  # metric > value: failure
    workers: Annotated[int, Range(0)] = 0  # 0: one per core
    chunk_size: Annotated[int, Range(1)] = 4

    def __post_init__(self) -> None:
        if not self.shard < self.shards:
            raise ValueError(f"shard={self.shard}: must be in 0..{self.shards - 1} (< shards)")
        if self.only is not None and not self.only < self.samples:
            raise ValueError(f"only={self.only}: must be in 0..{self.samples - 1} (< samples)")
        if self.workers > core_count():
            raise ValueError(
                f"workers={self.workers}: must be <= {core_count()}, the cores of this machine "
                "(0: one per core)"
            )
        rows, budget = self.job_samples(), memory_budget_bytes()
        if rows * BYTES_PER_ROW > budget:
            raise ValueError(
                f"samples={self.samples}: this job's {rows} samples need about "
                f"{rows * BYTES_PER_ROW / 2**30:.3g} GiB for their table; at most "
                f"{budget / 2**30:.3g} GiB (half of this machine's) allowed, i.e. <= "
                f"{int(budget // BYTES_PER_ROW)} samples a job (split the study: study.shards)"
            )

    def job_samples(self) -> int:
        """How many samples this job runs."""
        if self.only is not None:
            return 1
        return len(range(self.shard, self.samples, self.shards))

    def indices(self) -> list[int]:
        """The sample indices this job runs."""
        if self.only is not None:
            return [self.only]
        return list(range(self.shard, self.samples, self.shards))


def sample_generators(seed: int, index: int) -> tuple[np.random.Generator, int]:
    """(the generator of sample ``index``'s parameter draws, its wind seed)."""
    parameters, wind = np.random.SeedSequence(seed, spawn_key=(index,)).spawn(2)
    return np.random.default_rng(parameters), int(wind.generate_state(1)[0])


def sample_system(
    base: System, uncertainty: ParameterUncertainty, seed: int, index: int
) -> tuple[System, dict[str, Any]]:
    """Sample ``index`` of a study: the drawn plant (controllers on the nominal design), its
    wind realisation, and {parameter column: drawn value}."""
    rng, wind_seed = sample_generators(seed, index)
    plant, drawn = uncertainty.draw(base.plant, rng)
    system = replace(
        base,
        plant=plant,
        design_plant=base.controller_plant,
        wind=base.wind.reseeded(wind_seed),
        max_thrust_N=base.max_thrust_N * float(drawn.get("lift_constant", 1.0)),
    )
    return system, drawn


def failure_flags(
    row: Mapping[str, Any], below: Mapping[str, float], above: Mapping[str, float]
) -> list[str]:
    """Why a sample failed: its status when not ``ok``, and each violated metric criterion."""
    reasons = [] if row.get("status") == "ok" else [f"status {row.get('status')}"]
    for key, limit in below.items():
        value = row.get(key)
        if value is None or not value >= limit:
            reasons.append(f"{key} < {limit}")
    for key, limit in above.items():
        value = row.get(key)
        if value is None or not value <= limit:
            reasons.append(f"{key} > {limit}")
    return reasons


def table_row(
    index: int, drawn: Mapping[str, Any], summary: Mapping[str, Any], settings: StudySettings
) -> dict[str, Any]:
    """One row of study_summary.csv."""
    metrics = {k: v for k, v in summary.items() if k not in EXCLUDED_KEYS}
    reasons = failure_flags(metrics, settings.failure_below, settings.failure_above)
    row: dict[str, Any] = {"sample": index, "failed": bool(reasons), "failure": "; ".join(reasons)}
    row.update({f"{PARAMETER_PREFIX}{k}": v for k, v in drawn.items()})
    row.update(metrics)
    return row


def run_sample(
    base: System,
    uncertainty: ParameterUncertainty,
    settings: StudySettings,
    config_hash: str,
    index: int,
) -> dict[str, Any]:
    """Simulate sample ``index`` in this process and return its table row (plus wall and CPU
    time, which the table does not keep)."""
    cpu_start = time.process_time()
    system, drawn = sample_system(base, uncertainty, settings.seed, index)
    outcome = simulate(system)
    summary = summary_for(outcome, system, outcome.wall_time_s, config_hash)
    row = table_row(index, drawn, summary, settings)
    row["_wall_time_s"] = outcome.wall_time_s
    row["_cpu_time_s"] = time.process_time() - cpu_start
    return row


def _worker_count(settings: StudySettings, jobs: int) -> int:
    return max(1, min(jobs, settings.workers or core_count()))


def run_samples(
    base: System,
    uncertainty: ParameterUncertainty,
    settings: StudySettings,
    config_hash: str,
    progress: Callable[[int, int], None] = lambda done, total: None,
) -> tuple[pd.DataFrame, dict[str, float]]:
    """Run this job's samples over the cores, ``settings.chunk_size`` samples a task; (table
    sorted by sample, timing)."""
    indices = settings.indices()
    workers = _worker_count(settings, len(indices))
    quiet = replace(base, settings=replace(base.settings, progress=False))

    def run_chunk(chunk: list[int]) -> list[dict[str, Any]]:
        # the forked workers inherit this closure: the nominal system is never pickled
        return [run_sample(quiet, uncertainty, settings, config_hash, i) for i in chunk]

    start = time.perf_counter()
    rows: list[dict[str, Any]] = []
    with interrupt_on_signals():  # a signal stops the samples (KeyboardInterrupt)
        if workers == 1:
            chunks: Generator[list[dict[str, Any]], None, None] = (run_chunk([i]) for i in indices)
        else:
            size = settings.chunk_size
            calls = [(indices[k : k + size],) for k in range(0, len(indices), size)]
            chunks = forked_results(workers, run_chunk, calls)
        with contextlib.closing(chunks):  # (closing: a signal between two chunks kills too)
            for chunk_rows in chunks:
                for row in chunk_rows:
                    rows.append(row)
                    progress(len(rows), len(indices))
    wall = time.perf_counter() - start
    sample_walls = np.array([row.pop("_wall_time_s") for row in rows])
    sample_cpus = np.array([row.pop("_cpu_time_s") for row in rows])
    table = pd.DataFrame(rows, columns=None if rows else list(EMPTY_COLUMNS))
    table = table.sort_values("sample", kind="stable").reset_index(drop=True)
    timing = {
        "wall_time_s": wall,
        "workers": float(workers),
        "samples": float(len(rows)),
        "wall_per_sample_s": wall / max(len(rows), 1),
        "sample_wall_median_s": float(np.median(sample_walls)) if rows else 0.0,
        # CPU seconds of one sample in its worker: what a sample costs on an idle core
        "sample_cpu_median_s": float(np.median(sample_cpus)) if rows else 0.0,
        "sample_cpu_total_s": float(sample_cpus.sum()),
    }
    return table, timing


# ---------------------------------------------------------------------------------------------
# Statistics
# ---------------------------------------------------------------------------------------------


def wilson_interval(failures: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion failures / n."""
    if n == 0:
        return 0.0, 1.0
    p = failures / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def metric_stats(values: pd.Series) -> dict[str, Any]:
    """mean, p5, p50, p95, max (and min) of a numeric column, over its non-missing values."""
    data = pd.to_numeric(values, errors="coerce").dropna().to_numpy(dtype=float)
    if data.size == 0:
        return {"count": 0}
    p5, p50, p95 = np.percentile(data, [5, 50, 95])
    return {
        "count": int(data.size),
        "mean": _finite(float(data.mean())),
        "p5": _finite(float(p5)),
        "p50": _finite(float(p50)),
        "p95": _finite(float(p95)),
        "max": _finite(float(data.max())),
        "min": _finite(float(data.min())),
    }


def parameter_columns(table: pd.DataFrame) -> list[str]:
    return [str(c) for c in table.columns if str(c).startswith(PARAMETER_PREFIX)]


def failure_correlations(table: pd.DataFrame) -> dict[str, float]:
    """Point-biserial correlation of each drawn parameter with the failure indicator (only
    parameters that vary; empty when every sample failed or none did)."""
    failed = table["failed"].astype(float).to_numpy()
    if failed.std() == 0:
        return {}
    result = {}
    for column in parameter_columns(table):
        values = table[column].to_numpy(dtype=float)
        if values.std() > 0:
            result[column.removeprefix(PARAMETER_PREFIX)] = float(np.corrcoef(values, failed)[0, 1])
    return result


def study_stats(table: pd.DataFrame, settings: StudySettings) -> dict[str, Any]:
    """The study_stats.json object for a study table (one or several merged shards)."""
    n = len(table)
    failures = int(table["failed"].sum()) if n else 0
    low, high = wilson_interval(failures, n)
    correlations = failure_correlations(table)
    strongest = max(correlations, key=lambda k: abs(correlations[k])) if correlations else None
    skip = {"sample", "failed", "failure", "status", "status_reason"}
    metrics = {
        str(c): metric_stats(table[c])
        for c in table.columns
        if str(c) not in skip
        and not str(c).startswith(PARAMETER_PREFIX)
        and pd.api.types.is_numeric_dtype(table[c])
    }
    criteria = {
        f"{key} < {limit}": int((~(pd.to_numeric(table[key], errors="coerce") >= limit)).sum())
        for key, limit in settings.failure_below.items()
        if key in table
    } | {
        f"{key} > {limit}": int((~(pd.to_numeric(table[key], errors="coerce") <= limit)).sum())
        for key, limit in settings.failure_above.items()
        if key in table
    }
    statuses = table["status"].value_counts().to_dict() if n else {}
    return {
        "samples": n,
        "seed": settings.seed,
        "controllers": "nominal design (the drawn plant is not known to the controllers)",
        "failure_definition": {
            "status_not_ok": True,
            "below": dict(settings.failure_below),
            "above": dict(settings.failure_above),
        },
        "failures": failures,
        "failure_probability": failures / n if n else None,
        "failure_probability_wilson95": [low, high],
        "failures_by_criterion": criteria,
        "statuses": {str(k): int(v) for k, v in statuses.items()},
        "most_influential_parameter": strongest,
        "most_influential_correlation": correlations.get(strongest) if strongest else None,
        "failure_correlation": correlations,
        "metrics": metrics,
    }


def write_study_outputs(
    table: pd.DataFrame, settings: StudySettings, out_dir: Path, extra: Mapping[str, Any]
) -> dict[str, Any]:
    """study_summary.csv, study_stats.json (with ``extra`` merged in) and the figures; a figure
    this table has none of (no samples, nothing correlated with failure) is removed, so an
    earlier study's figure never stands beside this table."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out_dir / "study_summary.csv", table.to_csv(index=False))
    stats = study_stats(table, settings) | dict(extra)
    write_json_atomic(out_dir / "study_stats.json", stats)
    cdfs, failure_vs = out_dir / "figures" / "study_cdfs.png", out_dir / "figures" / FAILURE_FIGURE
    parameter = stats["most_influential_parameter"]
    for figure, drawn in ((cdfs, len(table) > 0), (failure_vs, parameter is not None)):
        if not drawn:
            figure.unlink(missing_ok=True)
    if len(table):
        from slcli.analysis.study_plots import plot_cdfs, plot_failure_vs  # lazy: matplotlib

        plot_cdfs(table, [m for m in KEY_METRICS if m in table], cdfs)
        if parameter is not None:
            plot_failure_vs(
                table,
                PARAMETER_PREFIX + parameter,
                settings.worst_by if settings.worst_by in table else None,
                failure_vs,
            )
    return stats


def merge_tables(paths: Iterable[Path]) -> pd.DataFrame:
    """The study table of several shards (each a study_summary.csv), one row per sample."""
    tables = [pd.read_csv(p) for p in paths]
    if not tables:
        return pd.DataFrame()
    merged = pd.concat(tables, ignore_index=True)
    merged = merged.drop_duplicates("sample", keep="last")
    return merged.sort_values("sample", kind="stable").reset_index(drop=True)


def worst_samples(table: pd.DataFrame, settings: StudySettings) -> list[int]:
    """The ``keep_worst`` samples with the lowest ``worst_by`` (failed samples first)."""
    if settings.keep_logs != "worst" or settings.keep_worst == 0 or table.empty:
        return []
    column = (
        table[settings.worst_by]
        if settings.worst_by in table
        else pd.Series(np.nan, index=table.index)
    )
    key = pd.to_numeric(column, errors="coerce").fillna(-np.inf)
    order = table.assign(_key=key).sort_values(["failed", "_key"], ascending=[False, True])
    return [int(i) for i in order["sample"].head(settings.keep_worst)]
