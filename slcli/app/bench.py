"""``slcli bench``: warm, repeated runs of one scenario; prints one JSON object of medians.

Logging (MCAP at the configured rate) is included, plotting excluded. Cold start (interpreter,
imports, config composition and loading the compiled kernels from numba's on-disk cache) is
measured apart in a fresh subprocess. Per period: ``qp_solve_time_median_us`` is the
allocation's QP, ``control_time_median_us`` the whole control period (load controller, e.g. the
wrench MPC, plus allocation; or the cable-force MPC alone), ``mpc_solve_time_median_us`` the
MPC's own share of it (null for a design without an MPC).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from slcli.app.experiment import Experiment, run_experiment
from slcli.app.hydra_app import prevalidate
from slcli.errors import fail

COLD_START_SNIPPET = (
    "from slcli.app.experiment import run_experiment; "
    "run_experiment(['scenario=hover','scenario.duration_s=0.1','logging.figures=false',"
    "'logging.mcap=false','logging.table=false'], None)"
)


def cold_start_s() -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", COLD_START_SNIPPET], check=True, capture_output=True)
    return time.perf_counter() - start


def warm_runs(
    overrides: list[str], repeat: int, out_dir: Path
) -> tuple[Experiment, list[float], list[float]]:
    """One warm-up run (JIT and caches), then ``repeat`` timed runs without figures or table:
    (the last run, the wall times, each run's median QP time [us])."""
    overrides = [*overrides, "logging.figures=false", "logging.table=false"]
    run_experiment(overrides, out_dir / "warmup")
    walls, qp_medians = [], []
    for k in range(repeat):
        experiment = run_experiment(overrides, out_dir / f"run{k}")
        walls.append(experiment.wall_time_s)
        qp_medians.append(experiment.summary["qp_solve_time_median_us"])
    return experiment, walls, qp_medians


def bench(overrides: list[str], repeat: int) -> dict[str, Any]:
    cold = cold_start_s()
    with tempfile.TemporaryDirectory() as tmp:
        experiment, walls, qp_medians = warm_runs(overrides, repeat, Path(tmp))
    summary = experiment.summary
    wall = float(np.median(walls))
    dt = float(experiment.cfg.sim.dt_s)
    return {
        "scenario": summary["scenario"],
        "sim_time_s": summary["sim_time_s"],
        "wall_time_s": wall,
        "realtime_factor": summary["sim_time_s"] / wall,
        "physics_dt_s": dt,
        "steps_per_s": summary["sim_time_s"] / dt / wall,
        "qp_solve_time_median_us": float(np.median(qp_medians)),
        # load controller + allocation (or a force planner such as the cable-force MPC), the
        # median over the periods of the last run
        "control_time_median_us": summary["control_time_median_us"],
        "mpc_solve_time_median_us": summary["mpc_solve_time_median_us"],
        "n_quadrotors": summary["n_quadrotors"],
        "cold_start_s": cold,
        "repeat": repeat,
        "wall_time_runs_s": walls,
        "status": summary["status"],
    }


def bench_command(args: list[str]) -> int:
    repeat, overrides = 5, []
    for arg in args:
        if arg.startswith("repeat="):
            try:
                repeat = int(arg.split("=", 1)[1])
            except ValueError:
                return fail(f"repeat={arg.split('=', 1)[1]}: must be a whole number >= 1")
            if repeat < 1:
                return fail(f"repeat={repeat}: must be a whole number >= 1")
        else:
            overrides.append(arg)
    if not any(o.startswith("scenario=") for o in overrides):
        overrides.insert(0, "scenario=nominal")
    problem = prevalidate(overrides)
    if problem is not None:
        return fail(problem)
    print(json.dumps(bench(overrides, repeat)))
    return 0
