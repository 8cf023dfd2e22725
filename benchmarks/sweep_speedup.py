"""Parallel sweep speed-up: a 16-job nominal sweep with the joblib launcher against the same sweep
run serially (``hydra/launcher=basic``), in interleaved pairs (the machine's load drifts).

Prints one JSON object: each pair's wall times and ratio, and the median ratio.

    python benchmarks/sweep_speedup.py [--pairs 3] [--jobs 16]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LAUNCHERS = ("local_parallel", "basic")


def sweep_wall_s(launcher: str, jobs: int, sweep_dir: Path) -> float:
    """Wall time of one ``slcli run -m`` over ``jobs`` values of the safety distance."""
    values = ",".join(f"{1.40 + 0.005 * k:.3f}" for k in range(jobs))
    command = [
        sys.executable, "-m", "slcli", "run", "-m", "scenario=nominal",
        f"allocation.safety_distance_m={values}", f"hydra/launcher={launcher}",
        f"hydra.sweep.dir={sweep_dir}", "logging.table=false",
    ]  # fmt: skip
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=16)
    args = parser.parse_args()
    pairs = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.pairs):
            walls = {name: sweep_wall_s(name, args.jobs, Path(tmp) / f"{name}{k}")
                     for name in LAUNCHERS}  # fmt: skip
            pairs.append({**walls, "ratio": walls["local_parallel"] / walls["basic"]})
            print(json.dumps(pairs[-1]), file=sys.stderr)
    median = statistics.median(p["ratio"] for p in pairs)
    print(json.dumps({"jobs": args.jobs, "pairs": pairs, "median_ratio": median}))


if __name__ == "__main__":
    main()
