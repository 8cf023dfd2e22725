"""``slcli feasibility``: the static attitude-feasibility map of the configured team (report
§5.4), optionally beside a finished ``+sweep=attitude_limits`` sweep's maneuver map.

    slcli feasibility [out=DIR] [step_deg=2.5] [max_deg=45] [sweep=SWEEP_DIR] [key=value ...]

writes ``static_feasibility.csv`` and ``attitude_feasibility.png`` into DIR (default
``results/feasibility``); other ``key=value`` pairs are config overrides (team, allocation).

    slcli feasibility mode=wind [out=DIR] [direction_step_deg=15] [max_tilt_deg=45]
                      [max_speed_mps=40] [plants=report,four_corners]
                      [load_attitude=level|free] [max_load_tilt_deg=30]
                      [load_euler_deg=ROLL,PITCH,YAW] [key=value ...]

writes the static wind envelope (:mod:`slcli.analysis.wind_envelope`) of each team:
``wind_envelope_<plant>.csv`` / ``.md`` and one polar figure ``wind_envelope.png`` (with
``load_attitude=free``: ``wind_envelope_<plant>_free.*``, ``wind_envelope_free.png``; with a
held attitude ``load_euler_deg`` other than level, ``_euler_R_P_Y`` before the suffix).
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
from slcli.analysis.wind_envelope import (
    LOAD_ATTITUDES,
    WindEnvelope,
    plot_envelopes,
    write_envelope_tables,
)
from slcli.app.arguments import key_values, output_dir, positive_number
from slcli.config.build import assemble
from slcli.config.compose import compose_config
from slcli.control.allocation import ConstrainedAllocatorBase
from slcli.errors import EXIT_OUTPUT, ConfigError, OutputError, fail

MODES = ("attitude", "wind")
WIND_KEYS = ("direction_step_deg", "max_tilt_deg", "max_speed_mps", "max_load_tilt_deg")
#: The most attitudes one map may have: 101 x 201 (max_deg / 100 apart), ~2 min on one core.
MAX_STEPS = 100


def feasibility_command(args: list[str]) -> int:
    out, sweep, step, step_text, largest = "results/feasibility", None, 2.5, "2.5", 45.0
    mode, plants = "attitude", ["report", "four_corners"]
    wind = {"direction_step_deg": 15.0, "max_tilt_deg": 45.0, "max_speed_mps": 40.0,
            "max_load_tilt_deg": 30.0}  # fmt: skip
    load_attitude, euler_deg = "level", (0.0, 0.0, 0.0)
    overrides = []
    try:
        for arg, key, value in key_values(args, "feasibility takes key=value arguments"):
            if key == "mode":
                if value not in MODES:
                    raise ConfigError(f"mode={value}: one of {', '.join(MODES)}")
                mode = value
            elif key == "load_attitude":
                if value not in LOAD_ATTITUDES:
                    raise ConfigError(f"load_attitude={value}: one of {', '.join(LOAD_ATTITUDES)}")
                load_attitude = value
            elif key == "load_euler_deg":
                euler_deg = euler_angles(key, value)
            elif key == "plants":
                plants = value.split(",")
            elif key in WIND_KEYS:
                wind[key] = positive_number(key, value)
            elif key == "out":
                out = value
            elif key == "sweep":
                sweep = Path(value)
                if not sweep.is_dir():
                    raise ConfigError(f"sweep={value}: not a sweep directory")
            elif key == "step_deg":
                step, step_text = positive_number(key, value, 90.0), value
            elif key == "max_deg":
                largest = positive_number(key, value, 90.0)
            else:
                overrides.append(arg)
        if mode == "wind":
            return wind_envelope_command(out, plants, wind, (load_attitude, euler_deg), overrides)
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


def euler_angles(key: str, value: str) -> tuple[float, float, float]:
    """``ROLL,PITCH,YAW`` [deg] as three finite numbers, roll and pitch within +-90."""
    try:
        angles = tuple(float(part) for part in value.split(","))
    except ValueError:
        angles = ()
    if len(angles) != 3 or not all(np.isfinite(angles)) or max(map(abs, angles[:2])) >= 90.0:
        raise ConfigError(
            f"{key}={value}: three numbers ROLL,PITCH,YAW in degrees, |roll|, |pitch| < 90"
        )
    return (angles[0], angles[1], angles[2])


def wind_envelope_command(
    out_dir: str,
    plants: list[str],
    wind: dict[str, float],
    attitude: tuple[str, tuple[float, float, float]],
    overrides: list[str],
) -> int:
    """The static wind envelope of each team in ``plants`` with the load's ``attitude`` (level
    or free, and the held Euler angles [deg]): tables and one polar figure; ``out`` is created
    once every team is assembled (a bad override leaves nothing behind)."""
    load_attitude, euler_deg = attitude
    systems = {
        plant: assemble(compose_config([*overrides, f"plant={plant}", "sim.progress=false"]))
        for plant in plants
    }
    for system in systems.values():
        if not isinstance(system.allocator, ConstrainedAllocatorBase):
            raise ConfigError("allocation: the wind envelope needs a constrained allocation "
                              "(nullspace_qp, slsqp)")  # fmt: skip
    out = output_dir(out_dir)
    directions = np.arange(-180.0, 180.0 - 1e-9, wind["direction_step_deg"])
    envelopes = {}
    suffix = "" if load_attitude == "level" else f"_{load_attitude}"
    held = any(euler_deg)
    if held:
        suffix = "_euler_{:g}_{:g}_{:g}".format(*euler_deg) + suffix
    for plant, system in systems.items():
        assert isinstance(system.allocator, ConstrainedAllocatorBase)
        envelope = WindEnvelope(
            system.plant, system.allocator, system.max_thrust_N, wind["max_tilt_deg"],
            wind["max_speed_mps"], load_attitude=load_attitude,
            max_load_tilt_deg=wind["max_load_tilt_deg"], load_euler_deg=euler_deg,
        )  # fmt: skip
        points = envelope.sweep(directions)
        envelopes[f"plant={plant}"] = points
        title = f"Static wind envelope, plant={plant}, load attitude {load_attitude}"
        if held:
            title += " at roll, pitch, yaw {:g}, {:g}, {:g} deg".format(*euler_deg)
        write_envelope_tables(points, out / f"wind_envelope_{plant}{suffix}", title)
        limits = np.array([p.limit_mps for p in points])
        print(f"plant={plant}: limit min {limits.min():.2f} median {np.median(limits):.2f} "
              f"max {limits.max():.2f} m/s")  # fmt: skip
    plot_envelopes(envelopes, out / f"wind_envelope{suffix}.png")
    print(f"outputs in {out}")
    return 0
