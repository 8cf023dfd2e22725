"""What a user waits for, whole process: a run, a sweep, the first run after install.

Every figure is a median over interleaved repetitions (A B A B ...: the machine's speed drifts,
pairing keeps ratios honest) of complete ``slcli`` processes, start-up and set-up included:

1. ``slcli run scenario=nominal`` (figures on) against the same run with ``logging.figures=false``
   (the figures' share of the run) and, with ``--udaan EXE``, against the MuJoCo-based peer's
   ``udaan run multi-quad-rigid -t 60 --no-render`` (install it into a scratch venv: it is not a
   dependency of slcli);
2. a ``--jobs``-job figureless ``nominal`` sweep on every core against the bench's warm run time
   (in-process, :func:`slcli.app.bench.warm_runs`): efficiency = jobs x warm / cores / sweep;
3. the run of 1. with an empty numba cache (a fresh ``NUMBA_CACHE_DIR`` each time) against the
   same run with a warm one.

Prints a Markdown table and writes it with the raw times to ``results/benchmarks/``.

    python benchmarks/whole_process.py [--pairs 5] [--jobs 32] [--udaan PATH] [--skip-cold]
        [--duration-s S]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from slcli.app.bench import warm_runs
from slcli.files import write_text_atomic

SLCLI = [sys.executable, "-m", "slcli", "run"]


def scenario_overrides(duration_s: float | None) -> list[str]:
    """§5.1's scenario, shortened to ``duration_s`` when given (the smoke test's tiny size)."""
    shorter = [] if duration_s is None else [f"scenario.duration_s={duration_s}"]
    return ["scenario=nominal", *shorter]


def wall_s(command: list[str], env: dict[str, str] | None = None) -> float:
    """Seconds from start to exit of ``command`` (output discarded; it must succeed)."""
    start = time.perf_counter()
    subprocess.run(command, check=True, env=env, capture_output=True)
    return time.perf_counter() - start


def interleaved(commands: dict[str, list[str]], repeats: int, tmp: Path) -> dict[str, list[float]]:
    """Each command ``repeats`` times in turn (A B C A B C ...), each into a fresh run dir."""
    times: dict[str, list[float]] = {name: [] for name in commands}
    for k in range(repeats):
        for name, command in commands.items():
            slcli = command[0] == sys.executable
            out = [f"hydra.run.dir={tmp / f'{name}{k}'}"] if slcli else []
            times[name].append(wall_s(command + out))
    return times


def sweep_command(jobs: int, sweep_dir: Path, scenario: list[str]) -> list[str]:
    masses = ",".join(f"{0.38 + 0.04 * k / jobs:.5f}" for k in range(jobs))
    return [
        *SLCLI, "-m", *scenario, "logging.figures=false", "logging.table=false",
        f"plant.load.mass_kg={masses}", f"hydra.sweep.dir={sweep_dir}",
    ]  # fmt: skip


def cold_run_s(run: list[str], tmp: Path, k: int) -> float:
    cache = tmp / f"numba-cache-{k}"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    return wall_s([*run, f"hydra.run.dir={tmp / f'cold{k}'}"], env)


def measure(
    pairs: int, jobs: int, udaan: str | None, cold: bool, duration_s: float | None
) -> dict[str, object]:
    scenario = scenario_overrides(duration_s)
    run = [*SLCLI, *scenario, "logging.table=false"]
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        wall_s([*run, f"hydra.run.dir={tmp / 'warmup'}"])  # numba's cache and the disk cache
        commands = {"run": run, "run_nofig": [*run, "logging.figures=false"]}
        if udaan:
            sim_time_s = f"{60.0 if duration_s is None else duration_s:g}"
            commands["udaan"] = [udaan, "run", "multi-quad-rigid", "-t", sim_time_s, "--no-render"]
        times = interleaved(commands, pairs, tmp)
        _, warm, _ = warm_runs(scenario, 5, tmp / "bench")
        repeats = max(pairs // 2, 1)
        sweeps = [wall_s(sweep_command(jobs, tmp / f"sweep{k}", scenario)) for k in range(repeats)]
        colds, warms = [], []
        for k in range(repeats if cold else 0):
            colds.append(cold_run_s(run, tmp, k))
            warms.append(wall_s([*run, f"hydra.run.dir={tmp / f'warm{k}'}"]))
    median = {name: statistics.median(values) for name, values in times.items()}
    cores = os.cpu_count() or 1
    result: dict[str, object] = {
        "sim_time_s": 60.0 if duration_s is None else duration_s,
        "run_s": median["run"],
        "run_nofig_s": median["run_nofig"],
        "figure_share": 1.0 - median["run_nofig"] / median["run"],
        "bench_warm_run_s": statistics.median(warm),
        "sweep_jobs": jobs,
        "cores": cores,
        "sweep_s": statistics.median(sweeps),
        "efficiency": jobs * statistics.median(warm) / cores / statistics.median(sweeps),
        "raw": {**times, "sweep": sweeps, "bench_warm": warm, "cold": colds, "warm": warms},
    }
    if udaan:
        result["udaan_s"] = median["udaan"]
        result["udaan_over_run"] = median["udaan"] / median["run"]
    if colds:
        result["cold_run_s"] = statistics.median(colds)
        result["cold_over_warm"] = statistics.median(colds) / statistics.median(warms)
    return result


def table(result: dict[str, object]) -> str:
    rows = [
        ("simulated time of each run", f"{result['sim_time_s']:g} s", ""),
        ("`slcli run scenario=nominal` (figures)", f"{result['run_s']:.2f} s", ""),
        ("  ... with `logging.figures=false`", f"{result['run_nofig_s']:.2f} s", ""),
        ("figures' share of the run", f"{result['figure_share']:.0%}", "<= 25 %"),
    ]
    if "udaan_s" in result:
        rows += [
            ("udaan `multi-quad-rigid -t 60 --no-render`", f"{result['udaan_s']:.2f} s", ""),
            ("udaan / slcli run", f"{result['udaan_over_run']:.1f}x", ">= 15x"),
        ]
    rows += [
        ("bench warm run (in-process)", f"{result['bench_warm_run_s']:.3f} s", ""),
        (f"{result['sweep_jobs']}-job figureless sweep", f"{result['sweep_s']:.2f} s", ""),
        (f"sweep efficiency ({result['cores']} cores)", f"{result['efficiency']:.2f}", ">= 0.67"),
    ]
    if "cold_run_s" in result:
        rows += [
            ("first run, empty numba cache", f"{result['cold_run_s']:.1f} s", ""),
            ("first run / warm run", f"{result['cold_over_warm']:.1f}x", "<= 4x"),
        ]
    lines = ["| measure | median | target |", "|---|---|---|"]
    return "\n".join(lines + [f"| {a} | {b} | {c} |" for a, b, c in rows]) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=5, help="repetitions of each run")
    parser.add_argument("--jobs", type=int, default=32, help="jobs of the sweep")
    parser.add_argument("--udaan", help="udaan's executable (in a scratch venv)")
    parser.add_argument("--skip-cold", action="store_true", help="no empty-cache runs")
    parser.add_argument("--duration-s", type=float, help="shorter than the scenario's 60 s")
    args = parser.parse_args()
    result = measure(args.pairs, args.jobs, args.udaan, not args.skip_cold, args.duration_s)
    markdown = table(result)
    out = Path("results/benchmarks")
    write_text_atomic(out / "whole_process.md", markdown)
    write_text_atomic(out / "whole_process.json", json.dumps(result, indent=2) + "\n")
    print(markdown)


if __name__ == "__main__":
    main()
