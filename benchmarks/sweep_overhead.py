"""What a sweep job costs beyond its simulation, and the sweep's efficiency on every core.

1. The simulation's CPU time in this process: ``time.process_time`` around
   :func:`slcli.sim.loop.simulate` of the built nominal system (median of ``--sim-repeat``, after
   one run that loads the compiled kernels).
2. ``slcli bench``'s warm run (:func:`slcli.app.bench.warm_runs`, median of 5): simulation, MCAP
   log and summary, in wall time.
3. A ``--jobs``-job figureless ``nominal`` sweep as a whole process, ``--repeat`` times: its wall
   time and the CPU time of the sweep and its workers (``RUSAGE_CHILDREN``). Each job writes what
   a user's does (``.hydra/``, ``log.mcap``, ``summary.json``); the swept value is the settling
   tolerance, a threshold of the summary, so every job simulates the same flight as 1.

efficiency = jobs x warm run / cores / sweep wall; overhead = (sweep CPU - jobs x simulation
CPU) / (jobs x simulation CPU). Prints one JSON object of medians, with the load average before
and after (the machine may be shared).

    python benchmarks/sweep_overhead.py [--jobs 128] [--repeat 3] [--sim-repeat 8] [--duration-s S]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from slcli.app.bench import warm_runs
from slcli.config.build import assemble
from slcli.config.compose import compose_config
from slcli.sim.loop import simulate

QUIET = ["sim.progress=false", "logging.mcap=false", "logging.figures=false", "logging.table=false"]


def simulation_cpu_s(scenario: list[str], repeat: int) -> list[float]:
    """The CPU seconds of ``simulate`` alone, ``repeat`` times (the kernels loaded first)."""
    cfg = compose_config([*scenario, *QUIET])
    simulate(assemble(cfg))
    times = []
    for _ in range(repeat):
        system = assemble(cfg)
        start = time.process_time()
        simulate(system)
        times.append(time.process_time() - start)
    return times


def sweep_s(jobs: int, scenario: list[str], sweep_dir: Path) -> tuple[float, float]:
    """(wall, CPU of it and its workers) of one whole-process sweep of ``jobs`` jobs."""
    values = ",".join(f"{0.05 + 1e-4 * k:.4f}" for k in range(jobs))
    command = [
        sys.executable, "-m", "slcli", "run", "-m", *scenario, "logging.figures=false",
        f"scenario.settling_tolerance_m={values}", f"hydra.sweep.dir={sweep_dir}",
    ]  # fmt: skip
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=128, help="jobs of the sweep")
    parser.add_argument("--repeat", type=int, default=3, help="sweeps (and warm-run medians)")
    parser.add_argument("--sim-repeat", type=int, default=8, help="simulations timed in-process")
    parser.add_argument("--duration-s", type=float, default=None, help="a shorter flight")
    args = parser.parse_args()
    scenario = ["scenario=nominal"]
    if args.duration_s is not None:
        scenario.append(f"scenario.duration_s={args.duration_s}")
    cores = os.cpu_count() or 1
    load_before = os.getloadavg()[0]
    sims, warms, walls, cpus = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):  # interleaved: the machine's speed drifts
            sims.append(statistics.median(simulation_cpu_s(scenario, args.sim_repeat)))
            warms.append(statistics.median(warm_runs(scenario, 5, Path(tmp) / f"bench{k}")[1]))
            wall, cpu = sweep_s(args.jobs, scenario, Path(tmp) / f"sweep{k}")
            walls.append(wall)
            cpus.append(cpu)
    sim, warm = statistics.median(sims), statistics.median(warms)
    wall, cpu = statistics.median(walls), statistics.median(cpus)
    print(json.dumps({
        "jobs": args.jobs,
        "cores": cores,
        "simulation_cpu_s": sim,
        "warm_run_s": warm,
        "sweep_wall_s": wall,
        "sweep_cpu_s": cpu,
        "efficiency": args.jobs * warm / cores / wall,
        "overhead": (cpu - args.jobs * sim) / (args.jobs * sim),
        "cpu_per_job_s": cpu / args.jobs,
        "load_average_before": load_before,
        "load_average_after": os.getloadavg()[0],
        "raw": {"simulation_cpu_s": sims, "warm_run_s": warms, "sweep_wall_s": walls,
                "sweep_cpu_s": cpus},
    }))  # fmt: skip


if __name__ == "__main__":
    main()
