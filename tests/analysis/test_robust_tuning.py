"""The robust tuning study: its tail statistic and objectives, and a real two-trial study."""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from pathlib import Path
from subprocess import CompletedProcess

import pytest

from slcli.analysis.robust_tuning import (
    FAILED_ATTITUDE_DEG,
    ROBUST_OBJECTIVES,
    conditional_value_at_risk,
    robust_metrics,
    robust_objectives,
)


def test_conditional_value_at_risk_is_the_mean_of_the_worst_share() -> None:
    values = [1.0, 9.0, 3.0, 7.0, 5.0, 2.0, 8.0, 4.0]
    assert conditional_value_at_risk(values, 0.25) == pytest.approx((9.0 + 8.0) / 2)
    assert conditional_value_at_risk(values, 0.3) == pytest.approx((9.0 + 8.0 + 7.0) / 3)
    assert conditional_value_at_risk(values, 1.0) == pytest.approx(sum(values) / 8)
    assert conditional_value_at_risk([4.0], 0.01) == 4.0
    with pytest.raises(ValueError):
        conditional_value_at_risk([], 0.25)


def test_failed_samples_count_in_the_fraction_and_as_the_tail() -> None:
    """Two airs of four samples, one failure in the first: failure fraction 1/8, 1/4 in air 0;
    the worst quarter (two samples) is the failed one at FAILED_ATTITUDE_DEG and the 12°."""
    results = {
        "air0": [(False, 5.0), (True, FAILED_ATTITUDE_DEG), (False, 12.0), (False, 3.0)],
        "air1": [(False, 2.0), (False, 4.0), (False, 6.0), (False, 1.0)],
    }
    metrics = robust_metrics(results, tail=0.25)
    assert metrics["air0_failure_fraction"] == 0.25 and metrics["air1_failure_fraction"] == 0.0
    assert robust_objectives(metrics) == [0.125, pytest.approx((FAILED_ATTITUDE_DEG + 12.0) / 2)]
    assert tuple(k for k in metrics if k in ROBUST_OBJECTIVES) == ROBUST_OBJECTIVES


@pytest.mark.slow
def test_tune_robust_sweep_runs_optuna_trials(
    slcli: Callable[..., CompletedProcess[str]], tmp_path: Path
) -> None:
    """Two real Optuna trials of one sample in the study presets' air: each job returns its two
    objectives and writes its metrics; the sweep dir gets the start design on the same sample,
    the Pareto-optimal trials and their figure."""
    done = slcli(
        "run", "+sweep=tune_robust", "hydra.sweeper.n_trials=2", "hydra.sweeper.n_jobs=1",
        "hydra/launcher=basic", "tune.samples=1", "tune.airs=[['wind=light_turbulence']]",
        f"hydra.sweep.dir={tmp_path}", timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    with open(tmp_path / "sweep_summary.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    assert {float(r["failure_fraction"]) for r in rows} <= {0.0, 1.0}
    assert "values" in (tmp_path / "optimization_results.yaml").read_text()
    start = json.loads((tmp_path / "start_design.json").read_text())
    assert start["failure_fraction"] == 0.0 and 0.0 < start["att_err_max_cvar_deg"] < 30.0
    with open(tmp_path / "robust_front.csv", newline="") as handle:
        front = list(csv.DictReader(handle))
    assert 1 <= len(front) <= 2
    assert (tmp_path / "robust_pareto.png").read_bytes()[:4] == b"\x89PNG"
