"""``slcli report``: rerun the report's three scenarios with slcli's defaults and with the
report-faithful settings, run the probes and side analyses, write Figures 2-13 and report.md."""

from __future__ import annotations

import json
import math
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import OmegaConf
from tqdm import tqdm

from slcli.analysis.feasibility import largest_feasible, static_map
from slcli.analysis.report import figure_names, render_markdown
from slcli.analysis.report_evidence import (
    COLUMNS,
    DISTURBANCE,
    DISTURBANCE_N,
    NOTES,
    PROBES,
    ROWS,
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
from slcli.model.params import PlantParams
from slcli.sim.system import System

#: Rays of the static attitude map: (roll, pitch) directions, in 2.5° steps up to 45°.
RAYS = {"roll": (1.0, 0.0), "pitch+": (0.0, 1.0), "pitch-": (0.0, -1.0),
        "both+": (1.0, 1.0), "both-": (1.0, -1.0)}  # fmt: skip
RAY_STEPS_DEG = np.arange(0.0, 45.1, 2.5)

#: The eq. 16 settings the notes read beside the linear gain: K_pI and the feed-forward mode.
EQ16_SETTINGS = ("integral_gain", "feedforward")


def static_attitude_limits(
    plant: PlantParams, allocator: ConstrainedAllocatorBase
) -> tuple[dict[str, float], float]:
    """(largest statically feasible angle along each ray, cone face half-angle) of the
    allocator's eq. 22 rows."""
    limits: dict[str, float] = {}
    for name, (dr, dp) in RAYS.items():
        points = []
        for step in RAY_STEPS_DEG:
            points += static_map(
                plant, allocator, np.array([dr * step]), np.array([dp * step]), starts=8
            )
            if not points[-1].feasible:
                break
        limits[name] = largest_feasible(points, (dr, dp))
    half_angle = np.radians(allocator.cone_half_angle_deg)
    face = np.degrees(np.arctan(np.tan(half_angle) * np.cos(np.pi / allocator.cone_faces)))
    return limits, float(face)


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


def rows_allocator(allocator: object) -> ConstrainedAllocatorBase | None:
    """The allocator whose eq. 22 rows the static attitude map reads: the design's own, or the
    one whose rows a force planner keeps at every step of its plan (its ``constraints``)."""
    if declares(allocator, Capability.FORCE_PLAN):
        allocator = getattr(allocator, "constraints", None)
    rows = declares(allocator, Capability.CONSTRAINT_ROWS)
    return allocator if rows and isinstance(allocator, ConstrainedAllocatorBase) else None


def changed_leaves(
    before: dict[Any, Any], after: dict[Any, Any], prefix: str = ""
) -> list[tuple[str, Any]]:
    """(dotted key, value) of every leaf of ``after`` that ``before`` lacks or holds otherwise."""
    changed = []
    for key, value in after.items():
        old = before.get(key)
        if isinstance(value, dict):
            changed += changed_leaves(
                old if isinstance(old, dict) else {}, value, f"{prefix}{key}."
            )
        elif key not in before or value != old:
            changed.append((f"{prefix}{key}", value))
    return changed


@dataclass(frozen=True)
class DesignPlan:
    """What ``slcli report`` runs for a design and what the design cannot give it."""

    system: System  # the design with the user's overrides (the defaults column)
    columns: dict[str, tuple[str, ...]]  # the settings each column runs with
    dropped_settings: dict[str, str]  # a column's setting the design does not have -> why
    gaps: dict[str, str]  # ROWS / NOTES -> why this design does not give them
    rows: ConstrainedAllocatorBase | None  # the constraint rows of the static attitude map


def _name(plugin: object) -> str:
    return f"{type(plugin).__module__}.{type(plugin).__qualname__}"


def column_settings(
    settings: tuple[str, ...], overrides: list[str], user_dir: Path | None, planner: str | None
) -> tuple[tuple[str, ...], dict[str, str]]:
    """A column's settings as this design can run them: the overlay as it is where it applies,
    else each setting it changes that the design has; the others -> why they are left out.
    ``planner`` names a force-planning allocation, which uses no load controller."""
    quiet = [*overrides, "sim.progress=false"]
    if planner is None:
        try:
            assemble(compose_config([*settings, *quiet], user_dir))
            return settings, {}
        except ConfigError:
            pass
    before = OmegaConf.to_container(compose_config(overrides, user_dir), resolve=False)
    after = OmegaConf.to_container(compose_config([*settings, *overrides], user_dir), resolve=False)
    assert isinstance(before, dict) and isinstance(after, dict)
    kept: list[str] = []
    dropped: dict[str, str] = {}
    for key, value in changed_leaves(before, after):
        shown = value if isinstance(value, str) else json.dumps(value)
        setting = f"{key}={shown}"
        if planner is not None and key.startswith("load_controller."):
            dropped[setting] = f"allocation {planner} plans the forces without a load controller"
            continue
        candidate = f"++{key}={json.dumps(value)}"
        try:
            assemble(compose_config([*kept, candidate, *quiet], user_dir))
        except ConfigError as error:
            reason = str(error).split("; allowed")[0]
            dropped[setting] = reason.split(": ", 1)[-1] if reason.startswith(key) else reason
            continue
        kept.append(candidate)
    return tuple(kept), dropped


def plan_design(overrides: list[str], user_dir: Path | None) -> DesignPlan:
    """The report's claims are judged on any design's runs. The static attitude map and the
    force limit read the allocation's constraint rows; the notes explain the report design's
    disagreements through its load controller's linear gain (eq. 36) and the probes' switches.
    A design without them gets its claims with those marked, and each column gets the
    settings of it that the design has (a design no column can configure is refused)."""
    cfg = compose_config([*overrides, "sim.progress=false"], user_dir)
    system = assemble(cfg)
    rows = rows_allocator(system.allocator)
    gaps: dict[str, str] = {}
    if rows is None:
        gaps[ROWS] = (
            f"the allocation ({_name(system.allocator)}) does not declare the "
            f"{Capability.CONSTRAINT_ROWS.value} capability (slcli.control.interfaces)"
        )
    planner = _name(system.allocator) if declares(system.allocator, Capability.FORCE_PLAN) else None
    explains = (
        "the notes explain the report design's disagreements through eq. 16's law (its "
        "linear gain, K_pI and feed-forward), the probes' switches and the constraint rows"
    )
    if planner is not None:
        gaps[NOTES] = f"{explains}; allocation {planner} plans the forces itself"
    elif not declares(system.load_controller, Capability.LINEAR_GAIN):
        gaps[NOTES] = (
            f"{explains}; the load controller ({_name(system.load_controller)}) does not "
            f"declare the {Capability.LINEAR_GAIN.value} capability"
        )
    elif missing := [key for key in EQ16_SETTINGS if key not in cfg.load_controller]:
        gaps[NOTES] = (
            f"{explains}; the load controller ({_name(system.load_controller)}) is not eq. 16's "
            f"law: it has no {' and no '.join(missing)} setting"
        )
    elif rows is None:
        gaps[NOTES] = f"{explains}; {gaps[ROWS]}"
    columns: dict[str, tuple[str, ...]] = {}
    dropped: dict[str, str] = {}
    for column, settings in COLUMNS.items():
        columns[column], left_out = column_settings(settings, overrides, user_dir, planner)
        dropped.update(left_out)
    return DesignPlan(system, columns, dropped, gaps, rows)


def write_report(
    out_dir: Path, overrides: list[str] | None = None, user_dir: Path | None = None
) -> Evidence:
    """Run everything into ``out_dir`` and write report.md; ``overrides`` apply to every run
    (e.g. ``logging.mcap=false`` or a shorter ``scenario.duration_s`` for a quick look),
    ``user_dir`` is a ``--config-dir`` tree searched first."""
    extra = list(overrides or [])
    plan = plan_design(extra, user_dir)
    probes_run = () if NOTES in plan.gaps else PROBES  # they only feed the notes
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = [(column, scenario, first) for column in COLUMNS for scenario, _, first in SCENARIOS]
    columns: dict[str, dict[str, Run]] = {column: {} for column in COLUMNS}
    experiments: dict[tuple[str, str], Experiment] = {}
    bar = tqdm(total=len(jobs) + len(probes_run) + 1, desc="report", unit="run")
    for column, scenario, first in jobs:
        run_dir = out_dir / column / scenario
        logging = [] if column == "default" else ["logging.mcap=false"]
        experiment = run_experiment(
            [
                f"scenario={scenario}",
                "logging.table=false",
                *plan.columns[column],
                *logging,
                *extra,
            ],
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
    for probe in probes_run:
        quiet = ["logging.table=false", "logging.mcap=false", "logging.figures=false"]
        experiment = run_experiment(
            [f"scenario={probe.scenario}", *probe.overrides, *quiet, *extra], None, user_dir
        )
        probes[probe.name] = (experiment.outcome.log, experiment.summary)
        experiments["probe", probe.name] = experiment
        bar.update(1)
    cfg = experiments["default", DISTURBANCE].cfg
    measured = {
        "load_drag_Nspm": float(cfg.plant.load.drag_Nspm[0]),
        "integral_gain": float(cfg.load_controller.get("integral_gain", 0.0)),
        "cable_stiffness_Npm": float(cfg.plant.cable.stiffness_Npm),
    }
    limits: dict[str, float] = {}
    max_force, face = math.nan, math.nan
    if plan.rows is not None:
        limits, face = static_attitude_limits(plan.system.plant, plan.rows)
        max_force = plan.rows.max_force_N
        measured["cone_half_angle_deg"] = plan.rows.cone_half_angle_deg
        measured["min_tension_N"] = plan.rows.min_tension_N
    bar.update(1)
    bar.close()
    peaks: dict[str, float] = {}
    if NOTES not in plan.gaps:
        peaks = point_mass_peaks(experiments["default", DISTURBANCE])
        physical = experiments["probe", "physical design"].outcome.lqr_gain
        measured["physical_velocity_gain"] = float(np.asarray(physical)[1, 7])
    evidence = Evidence(
        columns=columns,
        probes=probes,
        attitude_limits_deg=limits,
        point_mass_peak_m=peaks,
        max_force_N=max_force,
        cone_face_deg=face,
        extra=measured,
        gaps=plan.gaps,
        dropped_settings=plan.dropped_settings,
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
