"""``slcli feasibility``: the static attitude-feasibility map of the configured team (report
§5.4), optionally beside a finished ``+sweep=attitude_limits`` sweep's maneuver map.

    slcli feasibility [out=DIR] [step_deg=2.5] [max_deg=45] [sweep=SWEEP_DIR] [key=value ...]

writes ``static_feasibility.csv`` and ``attitude_feasibility.png`` into DIR (default
``results/feasibility``); other ``key=value`` pairs are config overrides (team, allocation).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slcli.analysis.feasibility import (
    largest_feasible,
    plot_feasibility,
    static_map,
    write_static_csv,
)
from slcli.analysis.sweep import collect
from slcli.app.arguments import key_values, output_dir, positive
from slcli.config.build import assemble
from slcli.config.compose import compose_config
from slcli.control.allocation import ConstrainedAllocatorBase
from slcli.errors import EXIT_OUTPUT, ConfigError, OutputError, fail

#: The most attitudes one map may have: 101 x 201 (max_deg / 100 apart), ~2 min on one core.
MAX_STEPS = 100


def feasibility_command(args: list[str]) -> int:
    out, sweep, step, step_text, largest = "results/feasibility", None, 2.5, "2.5", 45.0
    overrides = []
    try:
        for arg, key, value in key_values(args, "feasibility takes key=value arguments"):
            if key == "out":
                out = value
            elif key == "sweep":
                sweep = Path(value)
                if not sweep.is_dir():
                    raise ConfigError(f"sweep={value}: not a sweep directory")
            elif key == "step_deg":
                step, step_text = positive(key, value, 90.0), value
            elif key == "max_deg":
                largest = positive(key, value, 90.0)
            else:
                overrides.append(arg)
        if step < largest / MAX_STEPS:
            raise ConfigError(
                f"step_deg={step_text}: must be >= max_deg / {MAX_STEPS} = {largest / MAX_STEPS:g} "
                f"(at most {MAX_STEPS + 1} x {2 * MAX_STEPS + 1} attitudes)"
            )
        system = assemble(compose_config([*overrides, "sim.progress=false"]))
        folder = output_dir(out)
    except ConfigError as error:
        return fail(str(error))
    except OutputError as error:
        return fail(str(error), EXIT_OUTPUT)
    if not isinstance(system.allocator, ConstrainedAllocatorBase):
        return fail(
            "allocation: the static map needs a constrained allocation (nullspace_qp, slsqp)"
        )
    rolls = np.arange(0.0, largest + 1e-9, step)
    pitches = np.concatenate([-rolls[:0:-1], rolls])
    points = static_map(system.plant, system.allocator, rolls, pitches)
    try:
        write_static_csv(points, folder / "static_feasibility.csv")
        dynamic = collect(sweep) if sweep is not None else None
        plot_feasibility(points, folder / "attitude_feasibility.png", dynamic)
    except OutputError as error:
        return fail(str(error), EXIT_OUTPUT)
    limits = {
        name: largest_feasible(points, direction)
        for name, direction in {"roll": (1, 0), "pitch+": (0, 1), "pitch-": (0, -1),
                                "both+": (1, 1), "both-": (1, -1)}.items()
    }  # fmt: skip
    print(" ".join(f"{k}={v:g}" for k, v in limits.items()), f"(deg; outputs in {folder})")
    return 0
