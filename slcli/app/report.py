"""``slcli report``: rerun the report's three scenarios with slcli's defaults and with the
report-faithful settings, run the probes and side analyses, write Figures 2-13 and report.md."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from slcli.analysis.feasibility import largest_feasible, static_map
from slcli.analysis.report import figure_names, render_markdown
from slcli.analysis.report_evidence import (
    COLUMNS,
    DISTURBANCE,
    DISTURBANCE_N,
    PROBES,
    SCENARIOS,
    Evidence,
    Run,
)
from slcli.analysis.report_measures import point_mass_peak_m
from slcli.app.arguments import key_values, output_dir
from slcli.app.experiment import Experiment, run_experiment
from slcli.app.hydra_app import prevalidate, split_config_dir
from slcli.config.build import assemble
from slcli.config.compose import compose_config
from slcli.control.allocation import ConstrainedAllocatorBase
from slcli.control.capabilities import Capability, declares
from slcli.errors import EXIT_OUTPUT, ConfigError, OutputError, fail
from slcli.files import write_text_atomic

#: Rays of the static attitude map: (roll, pitch) directions, in 2.5° steps up to 45°.
RAYS = {"roll": (1.0, 0.0), "pitch+": (0.0, 1.0), "pitch-": (0.0, -1.0),
        "both+": (1.0, 1.0), "both-": (1.0, -1.0)}  # fmt: skip
RAY_STEPS_DEG = np.arange(0.0, 45.1, 2.5)


def static_attitude_limits(
    overrides: list[str], user_dir: Path | None = None
) -> tuple[dict[str, float], ConstrainedAllocatorBase, float]:
    """(largest statically feasible angle along each ray, the allocator, cone face half-angle)."""
    system = assemble(compose_config([*overrides, "sim.progress=false"], user_dir))
    allocator = system.allocator
    if not isinstance(allocator, ConstrainedAllocatorBase):
        raise ValueError("slcli report needs a constrained allocation (nullspace_qp or slsqp)")
    limits: dict[str, float] = {}
    for name, (dr, dp) in RAYS.items():
        points = []
        for step in RAY_STEPS_DEG:
            points += static_map(
                system.plant, allocator, np.array([dr * step]), np.array([dp * step]), starts=8
            )
            if not points[-1].feasible:
                break
        limits[name] = largest_feasible(points, (dr, dp))
    half_angle = np.radians(allocator.cone_half_angle_deg)
    face = np.degrees(np.arctan(np.tan(half_angle) * np.cos(np.pi / allocator.cone_faces)))
    return limits, allocator, float(face)


def point_mass_peaks(experiment: Experiment) -> dict[str, float]:
    """Ideal point-mass peak excursion in y and z for the §5.3 step, under the run's own gains."""
    gain = np.asarray(experiment.outcome.lqr_gain)  # the report's LQR: a linear gain
    plant = experiment.cfg.plant
    ki = float(experiment.cfg.load_controller.get("integral_gain", 0.0))
    peaks = {}
    for axis, name in ((1, "y"), (2, "z")):
        peaks[name] = point_mass_peak_m(
            float(plant.load.mass_kg), float(plant.load.drag_Nspm[axis]),
            float(gain[axis, axis]), float(gain[axis, 6 + axis]), ki, DISTURBANCE_N[axis],
        )  # fmt: skip
    return peaks


def check_design(overrides: list[str], user_dir: Path | None) -> None:
    """The report's claims read the load controller's linear gain (eq. 36) and the allocator's
    constraint rows (the static attitude map), and every column's settings must apply to the
    design: a design without either, or one a column cannot configure, is refused up front."""
    system = assemble(compose_config([*overrides, "sim.progress=false"], user_dir))
    needs = (
        ("load_controller", system.load_controller, Capability.LINEAR_GAIN),
        ("allocation", system.allocator, Capability.CONSTRAINT_ROWS),
    )
    for key, plugin, capability in needs:
        if not declares(plugin, capability):
            raise ConfigError(
                f"{key} ({type(plugin).__module__}.{type(plugin).__qualname__}): slcli report "
                f"reproduces the report's claims, which need the {capability.value} capability "
                "this design does not declare (slcli.control.interfaces)"
            )
    for column, settings in COLUMNS.items():
        try:
            assemble(compose_config([*settings, *overrides, "sim.progress=false"], user_dir))
        except ConfigError as error:
            raise ConfigError(
                f"slcli report's {column} column ({' '.join(settings) or 'the defaults'}) does "
                f"not apply to this design: {error}"
            ) from error


def write_report(
    out_dir: Path, overrides: list[str] | None = None, user_dir: Path | None = None
) -> Evidence:
    """Run everything into ``out_dir`` and write report.md; ``overrides`` apply to every run
    (e.g. ``logging.mcap=false`` or a shorter ``scenario.duration_s`` for a quick look),
    ``user_dir`` is a ``--config-dir`` tree searched first."""
    extra = list(overrides or [])
    check_design(extra, user_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = [(column, scenario, first) for column in COLUMNS for scenario, _, first in SCENARIOS]
    columns: dict[str, dict[str, Run]] = {column: {} for column in COLUMNS}
    experiments: dict[tuple[str, str], Experiment] = {}
    bar = tqdm(total=len(jobs) + len(PROBES) + 1, desc="report", unit="run")
    for column, scenario, first in jobs:
        run_dir = out_dir / column / scenario
        logging = [] if column == "default" else ["logging.mcap=false"]
        experiment = run_experiment(
            [f"scenario={scenario}", "logging.table=false", *COLUMNS[column], *logging, *extra],
            run_dir,
            user_dir,
        )
        experiments[column, scenario] = experiment
        columns[column][scenario] = (experiment.outcome.log, experiment.summary)
        if column == "default":
            for name, file in figure_names(first).items():
                shutil.copyfile(run_dir / "figures" / f"{name}.png", out_dir / file)
        bar.update(1)
    probes: dict[str, Run] = {}
    for probe in PROBES:
        quiet = ["logging.table=false", "logging.mcap=false", "logging.figures=false"]
        experiment = run_experiment(
            [f"scenario={probe.scenario}", *probe.overrides, *quiet, *extra], None, user_dir
        )
        probes[probe.name] = (experiment.outcome.log, experiment.summary)
        experiments["probe", probe.name] = experiment
        bar.update(1)
    limits, allocator, face = static_attitude_limits(extra, user_dir)
    bar.update(1)
    bar.close()
    cfg = experiments["default", DISTURBANCE].cfg
    evidence = Evidence(
        columns=columns,
        probes=probes,
        attitude_limits_deg=limits,
        point_mass_peak_m=point_mass_peaks(experiments["default", DISTURBANCE]),
        max_force_N=allocator.max_force_N,
        cone_face_deg=face,
        extra={
            "load_drag_Nspm": float(cfg.plant.load.drag_Nspm[0]),
            "integral_gain": float(cfg.load_controller.get("integral_gain", 0.0)),
            "cable_stiffness_Npm": float(cfg.plant.cable.stiffness_Npm),
            "cone_half_angle_deg": allocator.cone_half_angle_deg,
            "min_tension_N": allocator.min_tension_N,
            "physical_velocity_gain": float(
                np.asarray(experiments["probe", "physical design"].outcome.lqr_gain)[1, 7]
            ),
        },
    )
    write_text_atomic(out_dir / "report.md", render_markdown(evidence))
    return evidence


def report_command(args: list[str]) -> int:
    out = "results/report"
    overrides = []
    try:
        args, user_dir = split_config_dir(args)
        for arg, key, value in key_values(args, "report takes out=DIR and key=value overrides"):
            if key == "out":
                out = value
            else:
                overrides.append(arg)
        problem = prevalidate(overrides, user_dir)
        if problem is not None:
            raise ConfigError(problem)
        folder = output_dir(out)
        write_report(folder, overrides, user_dir)
    except ConfigError as error:
        return fail(str(error))
    except OutputError as error:
        return fail(str(error), EXIT_OUTPUT)
    print(f"report written to {folder / 'report.md'}", file=sys.stderr)
    return 0
