"""Benchmark grid: the nominal scenario and how the cost grows with team size.

Writes ``results/benchmarks/scaling.csv`` and ``scaling.md`` and prints the Markdown table.
Each cell is the median of ``--repeat`` warm runs (simulation + MCAP log; no plots).

Teams: n = 3 is the report's (Table 3); n = 4, 6, 8, 12 put the attachment points on a ring of
a larger, heavier square load (mass 0.4 kg * n / 3, ring radius growing with n so that d_s is
reachable with 3-m cables). The physics step is the largest of 1, 0.5, 0.25, 0.2, 0.1 ms that
the validator accepts for that plant (its fastest mode, see
``slcli.config.validation.max_stable_dt``).

    python benchmarks/run_benchmarks.py [--repeat 5] [--sizes 3 4 6 8 12]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

import numpy as np

from slcli.analysis.sweep import markdown_table
from slcli.app.bench import warm_runs
from slcli.errors import ConfigError
from slcli.files import write_text_atomic

RING_RADIUS_M = {4: 0.5, 6: 0.6, 8: 0.8, 12: 1.2}
STEPS_S = (0.001, 0.0005, 0.00025, 0.0002, 0.0001)
MANEUVER = (
    "scenario.trajectory.moves=[{kind: position, start_time_s: 0.0, duration_s: 10.0, "
    "target: [3.0, 2.0, 3.0, 0.0, 0.0, 30.0]}]"
)


def team_overrides(n: int) -> list[str]:
    if n == 3:
        return []
    radius = RING_RADIUS_M[n]
    mass = 0.4 * n / 3
    side = 2 * radius
    inertia = [mass / 12 * (side**2 + 0.2**2)] * 2 + [mass / 12 * 2 * side**2]
    return [
        "plant.team.layout=ring",
        f"plant.team.n_quadrotors={n}",
        f"plant.team.ring_radii_m=[{radius},{radius}]",
        f"plant.load.mass_kg={mass:.6g}",
        f"plant.load.inertia_kgm2=[{inertia[0]:.6g},{inertia[1]:.6g},{inertia[2]:.6g}]",
        f"plant.load.size_m=[{side},{side},0.2]",
        "allocation.max_force_N=6.0",
    ]


def run_case(overrides: list[str], repeat: int, out: Path) -> dict[str, float | str]:
    """Median wall time of warm runs, trying ever smaller steps until the config validates."""
    for dt in STEPS_S:
        try:
            experiment, walls, qp = warm_runs([*overrides, f"sim.dt_s={dt}"], repeat, out)
        except ConfigError:
            continue
        summary = experiment.summary
        wall = statistics.median(walls)
        return {
            "dt_ms": dt * 1e3,
            "status": summary["status"],
            "sim_time_s": summary["sim_time_s"],
            "wall_time_s": wall,
            "wall_per_sim_s_ms": 1e3 * wall / summary["sim_time_s"],
            "us_per_step": 1e6 * wall / (summary["sim_time_s"] / dt),
            "realtime_factor": summary["sim_time_s"] / wall,
            "alloc_us_per_period": float(np.median(qp)),
            "separation_min_m": summary["separation_min_m"],
        }
    raise ConfigError(f"no physics step in {STEPS_S} validates for {overrides}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--sizes", type=int, nargs="+", default=[3, 4, 6, 8, 12])
    parser.add_argument("--out", type=Path, default=Path("results/benchmarks"))
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            for name, scenario in (
                ("hover", ["scenario=hover", "scenario.duration_s=20"]),
                ("maneuver", ["scenario=nominal", "scenario.duration_s=20", MANEUVER]),
            ):
                result = run_case([*scenario, *team_overrides(n)], args.repeat, Path(tmp))
                rows.append({"n": n, "pairs": n * (n - 1) // 2, "case": name, **result})
                print(f"n={n} {name}: {result['wall_per_sim_s_ms']:.2f} ms per simulated s")
    import pandas as pd

    table = pd.DataFrame(rows)
    write_text_atomic(args.out / "scaling.csv", table.to_csv(index=False))
    markdown = markdown_table(table)
    write_text_atomic(args.out / "scaling.md", markdown)
    print(markdown)


if __name__ == "__main__":
    main()
