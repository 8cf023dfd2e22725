"""``slcli feasibility``: the static attitude-feasibility map of the configured team (report
§5.4), optionally beside a finished ``+sweep=attitude_limits`` sweep's maneuver map.

    slcli feasibility [out=DIR] [step_deg=2.5] [max_deg=45] [sweep=SWEEP_DIR] [key=value ...]

writes ``static_feasibility.csv`` and ``attitude_feasibility.png`` into DIR (default
``results/feasibility``); other ``key=value`` pairs are config overrides (team, allocation).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from slcli.analysis.feasibility import (
    largest_feasible,
    plot_feasibility,
    static_map,
    write_static_csv,
)
from slcli.analysis.sweep import collect
from slcli.app.arguments import key_values
from slcli.config.build import assemble
from slcli.config.compose import compose_config
from slcli.control.allocation import ConstrainedAllocatorBase
from slcli.errors import ConfigError, fail


def _positive(key: str, value: str) -> float:
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not (math.isfinite(number) and number > 0):
        raise ConfigError(f"{key}={value}: must be a finite number > 0")
    return number


def feasibility_command(args: list[str]) -> int:
    out, sweep, step, largest = Path("results/feasibility"), None, 2.5, 45.0
    overrides = []
    try:
        for arg, key, value in key_values(args, "feasibility takes key=value arguments"):
            if key == "out":
                out = Path(value)
            elif key == "sweep":
                sweep = Path(value)
                if not sweep.is_dir():
                    raise ConfigError(f"sweep={value}: not a sweep directory")
            elif key == "step_deg":
                step = _positive(key, value)
            elif key == "max_deg":
                largest = _positive(key, value)
            else:
                overrides.append(arg)
        system = assemble(compose_config([*overrides, "sim.progress=false"]))
    except ConfigError as error:
        return fail(str(error))
    if not isinstance(system.allocator, ConstrainedAllocatorBase):
        return fail(
            "allocation: the static map needs a constrained allocation (nullspace_qp, slsqp)"
        )
    rolls = np.arange(0.0, largest + 1e-9, step)
    pitches = np.concatenate([-rolls[:0:-1], rolls])
    points = static_map(system.plant, system.allocator, rolls, pitches)
    out.mkdir(parents=True, exist_ok=True)
    write_static_csv(points, out / "static_feasibility.csv")
    dynamic = collect(sweep) if sweep is not None else None
    plot_feasibility(points, out / "attitude_feasibility.png", dynamic)
    limits = {
        name: largest_feasible(points, direction)
        for name, direction in {"roll": (1, 0), "pitch+": (0, 1), "pitch-": (0, -1),
                                "both+": (1, 1), "both-": (1, -1)}.items()
    }  # fmt: skip
    print(" ".join(f"{k}={v:g}" for k, v in limits.items()), f"(deg; outputs in {out})")
    return 0
