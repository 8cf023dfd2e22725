"""The LQR tuning study (issue 14): its metrics, the Pareto front, and a real two-trial study."""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from pathlib import Path
from subprocess import CompletedProcess

import numpy as np
import pytest

from slcli.analysis.tuning import OBJECTIVES, PENALTY, objectives, pareto_mask


def test_pareto_mask_keeps_only_undominated_rows() -> None:
    values = np.array([[1.0, 5.0], [2.0, 2.0], [3.0, 3.0], [5.0, 1.0], [2.0, 2.0]])
    assert pareto_mask(values).tolist() == [True, True, False, True, True]


def test_a_trial_that_fails_a_run_or_whose_kick_grows_is_penalised() -> None:
    good = {"cv_status": "ok", "nominal_status": "ok", "hover_kick_status": "ok",
            "hover_kick_decays": True, **{k: 1.0 for k in OBJECTIVES}}  # fmt: skip
    assert objectives(good) == [1.0, 1.0, 1.0]
    assert objectives({**good, "nominal_status": "infeasible"}) == list(PENALTY)
    assert objectives({**good, "hover_kick_decays": False}) == list(PENALTY)


@pytest.mark.slow
def test_tune_lqr_sweep_runs_optuna_trials(
    slcli: Callable[..., CompletedProcess[str]], tmp_path: Path
) -> None:
    """Two real Optuna trials (in-process launcher): each job returns its three objectives,
    writes its metrics, and the sweep dir gets the Pareto figure and the report's design."""
    done = slcli(
        "run", "+sweep=tune_lqr", "hydra.sweeper.n_trials=2", "hydra.sweeper.n_jobs=1",
        "hydra/launcher=basic", f"hydra.sweep.dir={tmp_path}", timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    with open(tmp_path / "sweep_summary.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 and all(r["status"] in ("ok", "penalised") for r in rows)
    assert all(float(r["cv_att_rms_60_70_deg"]) >= 0 for r in rows)
    results = (tmp_path / "optimization_results.yaml").read_text()
    assert "values" in results  # Optuna received the objectives
    reference = json.loads((tmp_path / "report_design.json").read_text())
    assert reference["cv_status"] == "ok" and reference["cv_post_violation_pct"] > 0
    assert (tmp_path / "pareto.png").read_bytes()[:4] == b"\x89PNG"


def test_pulse_is_a_kick_of_its_duration() -> None:
    from slcli.scenario.disturbance import Pulse

    t = np.arange(0.0, 3.0, 0.001)
    wrench = Pulse(start_time_s=1.0, duration_s=0.5, force_N=(0.0, 0.6, 0.0)).sample(t)
    impulse = wrench.sum(axis=0) * 0.001
    np.testing.assert_allclose(impulse, [0.0, 0.3, 0.0, 0.0, 0.0, 0.0], atol=1e-9)
    assert wrench[t < 1.0].max() == 0.0 and wrench[t >= 1.5].max() == 0.0


def test_a_trial_flies_the_users_plant_with_its_own_scenarios_and_controller() -> None:
    from slcli.analysis.tuning import TRIAL_RUNS
    from slcli.app.tune import passed_on, trial_configs

    task = ["+sweep=tune_lqr", "plant.load.mass_kg=0.8", "params.q_rate=3.0", "scenario=hover",
            "load_controller.integral_gain=0.1", "allocation.safety_distance_m=1.3"]  # fmt: skip
    overrides = passed_on(task)
    assert overrides == ["plant.load.mass_kg=0.8", "allocation.safety_distance_m=1.3"]
    gain = {"_target_": "slcli.control.lqr.LqrLoadController", "integral_gain": 0.2}
    configs = trial_configs(gain, overrides)
    assert list(configs) == [name for name, _ in TRIAL_RUNS]
    for name, run in TRIAL_RUNS:
        cfg = configs[name]
        assert cfg.plant.load.mass_kg == 0.8 and cfg.allocation.safety_distance_m == 1.3
        assert f"scenario={cfg.scenario.name}" == run[0]
        assert cfg.load_controller.integral_gain == 0.2
