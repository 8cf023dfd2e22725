"""Structured-config schemas (registered in Hydra's ConfigStore) and physics validation.

The schemas fix the shape, types and allowed values of the configuration (annotations as
:mod:`slcli.rules` describes); Hydra rejects a mistyped key or a wrong type when it composes.
Plugin nodes (controllers, allocators, cable model, trajectory, disturbance, terrain) carry a
``_target_`` and are declared by the plugin's own annotated fields. :func:`validate` checks every
value against those declarations (:func:`slcli.config.checks.check_config`), then the physics
that spans several keys: every rejection names the key, the value and what is allowed.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Annotated, Any

import numpy as np
from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from slcli.config.checks import check_config
from slcli.errors import ConfigError, show_value
from slcli.model.params import rotor_set_max_thrust_N
from slcli.rules import NON_NEGATIVE, POSITIVE, Length, OneOf, Range
from slcli.scenario.faults import KINDS as FAULT_KINDS

#: Type aliases of the schema (see slcli.rules): a positive number, a list of three of them ...
PosFloat = Annotated[float, POSITIVE]
NonNegFloat = Annotated[float, NON_NEGATIVE]
Vec3 = Annotated[list[float], Length(3)]
PosVec3 = Annotated[list[float], Length(3), POSITIVE]
NonNegVec3 = Annotated[list[float], Length(3), NON_NEGATIVE]
TiltDeg = Annotated[float, Range(0.0, 180.0, low_open=True)]
TEAM_LAYOUTS = ("explicit", "ring")


@dataclass
class QuadrotorConfig:
    """Table 1."""

    mass_kg: PosFloat = 0.468
    arm_length_m: PosFloat = 0.225
    lift_constant: PosFloat = 2.98e-6  # k [kg m]
    drag_constant: PosFloat = 1.14e-7  # b [kg m^2]
    rotor_inertia_kgm2: NonNegFloat = 3.357e-5  # I_M: listed in Table 1, not used by eq. 1-7
    inertia_kgm2: PosVec3 = field(default_factory=lambda: [4.856e-3, 4.856e-3, 8.801e-3])
    drag_Nspm: NonNegVec3 = field(default_factory=lambda: [0.25, 0.25, 0.25])
    motor_time_constant_s: PosFloat = 0.01
    rotor_speed_max_radps: PosFloat = 1000.0  # not in the report; ~11.9 N of thrust


@dataclass
class LoadConfig:
    """Table 2."""

    mass_kg: PosFloat = 0.4
    inertia_kgm2: PosVec3 = field(default_factory=lambda: [0.0017, 0.0057, 0.0067])
    drag_Nspm: NonNegVec3 = field(default_factory=lambda: [0.3, 0.3, 0.3])
    size_m: PosVec3 = field(default_factory=lambda: [0.8, 0.4, 0.2])


@dataclass
class TeamConfig:
    """Table 3 / eq. 37: where each cable is attached, and how long it is.

    ``layout: explicit`` takes the lists as given; ``layout: ring`` places ``n_quadrotors``
    attachment points on an ellipse of radii ``ring_radii_m`` at height ``ring_height_m``
    (the same cable length and quadrotor offset for all).
    """

    layout: Annotated[str, OneOf(*TEAM_LAYOUTS)] = "explicit"
    n_quadrotors: Annotated[int, Range(3)] = 3
    # list[list[Any]]: OmegaConf would reject whole numbers in nested float lists; the
    # entries are checked (and converted) by team_geometry.
    load_attachment_m: list[list[Any]] = field(
        default_factory=lambda: [[0.4, 0.2, 0.1], [0.4, -0.2, 0.1], [-0.4, 0.0, 0.1]]
    )
    quad_attachment_m: list[list[Any]] = field(
        default_factory=lambda: [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    )
    cable_length_m: Annotated[list[float], POSITIVE] = field(
        default_factory=lambda: [3.0, 3.0, 3.0]
    )
    ring_radii_m: Annotated[list[float], Length(2), POSITIVE] = field(
        default_factory=lambda: [0.4, 0.4]
    )
    ring_height_m: float = 0.1


@dataclass
class PlantConfig:
    gravity_mps2: PosFloat = 9.81
    quadrotor: QuadrotorConfig = field(default_factory=QuadrotorConfig)
    load: LoadConfig = field(default_factory=LoadConfig)
    cable: Any = MISSING  # plugin: slcli.model.cable.SpringDamperCable
    team: TeamConfig = field(default_factory=TeamConfig)


@dataclass
class SimConfig:
    dt_s: PosFloat = 0.001
    allocation_period_s: PosFloat = 0.05  # T_opt of Table 3
    max_quad_tilt_deg: TiltDeg = 80.0
    max_load_tilt_deg: TiltDeg = 75.0
    ground_height_m: float = -50.0
    max_cable_stretch_m: PosFloat = 1.0
    max_position_error_m: PosFloat = 25.0
    infeasible_after_s: PosFloat = 1.0  # allocation failing this long ends the run "infeasible"
    progress: bool = True


@dataclass
class LoggingConfig:
    rate_hz: PosFloat = 100.0  # <= 1/sim.dt_s; samples on the nearest steps (sim.loop)
    scene_rate_hz: PosFloat = 10.0  # <= rate_hz
    mcap: bool = True
    figures: bool = True
    table: bool = True
    video: bool = False  # video.mp4 from log.mcap at the end of a run (slcli render)


@dataclass
class ScenarioConfig:
    name: str = MISSING
    description: str = ""
    duration_s: PosFloat = 60.0
    # null: the reference's start (terrain-following runs over a DEM start at terrain + h_AGL)
    initial_position_m: Vec3 | None = field(default_factory=lambda: [0.0, 0.0, 1.0])
    initial_euler_deg: Vec3 = field(default_factory=lambda: [0.0, 0.0, 0.0])
    settling_tolerance_m: PosFloat = 0.05
    trajectory: Any = MISSING  # plugin: slcli.scenario.trajectory.PoseTrajectory
    disturbance: Any = MISSING  # plugin: slcli.scenario.disturbance.*


@dataclass
class TerrainConfig:
    """Issue 7: the ground under the team and the clearance margins (see slcli.scenario.terrain).

    ``surface`` is a terrain plugin (``_target_``) or null: no terrain (metrics use flat ground
    at z = 0, the allocation has no clearance rows).
    """

    surface: Any = None
    quad_margin_m: NonNegFloat = 1.0  # allocation row: quadrotor c.g. above the terrain
    load_margin_m: NonNegFloat = 0.3  # load's lowest point above the terrain (bounds height_agl_m)
    binding_tolerance_m: NonNegFloat = 0.01  # a clearance row within this of its margin "binds"


@dataclass
class AnalyzeConfig:
    """``slcli analyze`` (issue 14): where the loop is trimmed and how the modes are checked."""

    time_s: NonNegFloat | None = None  # reference time of the trim; null: the scenario's end
    relative_step: Annotated[float, Range(0.0, 1e-2, low_open=True)] = 1e-6  # x max(1, |value|)
    kick_size: PosFloat = 0.01  # largest body position [m] / rotation [rad] of the kick
    kick_cycles: PosFloat = 4.0  # the kicked run lasts this many periods of the mode
    validate: bool = True


@dataclass
class FaultConfig:
    """Issue 17 (slcli.scenario.faults): ``kind`` none | quad_loss | cable_break |
    motor_degradation of quadrotor ``quad`` (0-based) at ``time_s``; ``more``: further faults of
    the same run, each a mapping of these keys (kind, quad, time_s, release, rotor, efficiency)."""

    kind: Annotated[str, OneOf("none", *FAULT_KINDS)] = "none"
    quad: Annotated[int, Range(0)] = 0  # < n_quadrotors (checked in slcli.config.faults)
    time_s: NonNegFloat = 10.0  # <= scenario.duration_s (checked in slcli.config.faults)
    release: bool = True
    rotor: Annotated[int, Range(0, 3)] = 0
    efficiency: Annotated[float, Range(0.0, 1.0)] = 0.5
    detection_delay_s: NonNegFloat = 0.1
    hold_natural_frequency_radps: PosFloat = 2.0  # position hold of a cut-loose vehicle (zeta = 1)
    min_tension_after_N: NonNegFloat = 0.0  # eq. 22 T_min of the rebuilt team (README "Faults")
    more: list[Any] = field(default_factory=list)


@dataclass
class Config:
    plant: PlantConfig = field(default_factory=PlantConfig)
    load_controller: Any = MISSING
    allocation: Any = MISSING
    quad_controller: Any = MISSING
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    wind: Any = MISSING  # issue 16 plugin: slcli.scenario.wind.*
    uncertainty: Any = MISSING  # issue 16 plugin: slcli.scenario.uncertainty.ParameterUncertainty
    study: Any = None  # issue 16: +study=monte_carlo (slcli.analysis.study.StudySettings)
    fault: FaultConfig = field(default_factory=FaultConfig)
    params: dict[str, Any] = field(default_factory=dict)  # free values for sweeps to interpolate
    sweep_plots: list[Any] = field(default_factory=list)
    resume: bool = False
    analyze: AnalyzeConfig = field(default_factory=AnalyzeConfig)
    tune: Any = None  # +sweep=tune_lqr: the objectives of one Optuna trial (slcli.app.tune)


def register_configs() -> None:
    """The schema in Hydra's ConfigStore, and arithmetic resolvers for sweep configs."""
    ConfigStore.instance().store(name="slcli_schema", node=Config)
    resolvers: dict[str, Callable[..., float]] = {
        "mul": lambda a, b: float(a) * float(b),
        "add": lambda a, b: float(a) + float(b),
        "div": lambda a, b: float(a) / float(b),
        "cos_deg": lambda a: math.cos(math.radians(float(a))),
        "sin_deg": lambda a: math.sin(math.radians(float(a))),
    }
    for name, function in resolvers.items():
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, function)
    register_plugins()


def register_plugins() -> None:
    """slcli's Hydra plugins (``hydra_plugins.slcli_plugins``), registered by hand: Hydra finds
    plugins by scanning the ``hydra_plugins`` folders on sys.path, which an editable install
    does not put there. Registering twice is harmless (Hydra keeps each class once).

    Hydra's first scan re-executes the modules of the plugins it finds (its own sweeper and the
    joblib launcher among them): ours subclass them, so they are imported after that scan."""
    from hydra.core.plugins import Plugins  # lazy: with the plugin imports it orders

    plugins = Plugins.instance()  # the scan, before the subclasses below are made
    from hydra_plugins.slcli_plugins.launcher import IsolatingJoblibLauncher  # lazy: after scan
    from hydra_plugins.slcli_plugins.searchpath import UserConfigDirFirst  # lazy: after scan
    from hydra_plugins.slcli_plugins.sweeper import PerJobBasicSweeper  # lazy: after scan

    for plugin in (IsolatingJoblibLauncher, PerJobBasicSweeper, UserConfigDirFirst):
        plugins.register(plugin)


# ---------------------------------------------------------------------------------------------
# Physics validation
# ---------------------------------------------------------------------------------------------


def _check(condition: bool, key: str, value: Any, allowed: str) -> None:
    if not condition:
        raise ConfigError(f"{key}={show_value(value)}: {allowed}")


def _vector(cfg: DictConfig, key: str, length: int, positive: bool) -> np.ndarray:
    value = OmegaConf.select(cfg, key)
    is_list = value is not None and not isinstance(value, str | int | float | bool)
    values = list(value) if is_list else []
    _check(is_list and len(values) == length, key, value, f"needs a list of {length} numbers")
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{key}={show_value(values)}: entries must be numbers") from None
    if positive:
        _check(bool(np.all(np.isfinite(arr) & (arr > 0))), key, values, "entries must be > 0")
    else:
        _check(bool(np.all(np.isfinite(arr))), key, values, "entries must be finite")
    return arr


def team_geometry(cfg: DictConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(load attachment rho (n, 3), quadrotor offsets R_q (n, 3), cable lengths (n,))."""
    team = cfg.plant.team
    if team.layout == "ring":
        n = int(team.n_quadrotors)
        radii = _vector(cfg, "plant.team.ring_radii_m", 2, positive=True)
        angle = 2 * np.pi * np.arange(n) / n
        rho = np.stack(
            [radii[0] * np.cos(angle), radii[1] * np.sin(angle), np.full(n, team.ring_height_m)],
            axis=1,
        )
        offsets = np.broadcast_to(_vector(cfg, "plant.team.quad_attachment_m.0", 3, False), (n, 3))
        _check(
            len(team.cable_length_m) >= 1,
            "plant.team.cable_length_m",
            list(team.cable_length_m),
            "needs at least one length (the ring uses the first)",
        )
        lengths = np.full(n, float(team.cable_length_m[0]))
        return rho, offsets.copy(), lengths
    n = len(team.load_attachment_m)
    _check(n >= 3, "plant.team.load_attachment_m", n, "needs at least 3 attachment points")
    rho = np.array([_vector(cfg, f"plant.team.load_attachment_m.{i}", 3, False) for i in range(n)])
    _check(
        len(team.quad_attachment_m) == n,
        "plant.team.quad_attachment_m",
        f"{len(team.quad_attachment_m)} entries",
        f"needs {n} entries (one per quadrotor)",
    )
    offsets = np.array(
        [_vector(cfg, f"plant.team.quad_attachment_m.{i}", 3, False) for i in range(n)]
    )
    lengths = _vector(cfg, "plant.team.cable_length_m", n, positive=True)
    return rho, offsets, lengths


def max_stable_dt(cfg: DictConfig, rho: np.ndarray) -> float:
    """Largest RK4 step that resolves the plant's fastest modes with a safety margin.

    Modes: the motor lag (eq. 5), each body bouncing on its cables (K_s, C_d with the body's
    mass), and the load rotating about each axis against the cables, whose stiffness and damping
    act through the lever arms of the attachment points (sum of squared distances from the axis).
    RK4 is stable to |lambda dt| ~ 2.8 on the real axis; the limit keeps |lambda dt| <= 2.5.
    """
    stiffness, damping = float(cfg.plant.cable.stiffness_Npm), float(cfg.plant.cable.damping_Nspm)
    n = rho.shape[0]
    inertia = np.asarray(cfg.plant.load.inertia_kgm2, dtype=float)
    # near-vertical cables: roll acts through y, pitch through x, yaw through the radius
    lever_sq = np.array(
        [np.sum(rho[:, 1] ** 2), np.sum(rho[:, 0] ** 2), np.sum(rho[:, 0] ** 2 + rho[:, 1] ** 2)]
    )
    rates = [1.0 / float(cfg.plant.quadrotor.motor_time_constant_s)]
    for mass, stiff, damp in (
        (float(cfg.plant.quadrotor.mass_kg), stiffness, damping),
        (float(cfg.plant.load.mass_kg), n * stiffness, n * damping),
    ):
        rates += [math.sqrt(stiff / mass), damp / mass]
    rates += list(np.sqrt(stiffness * lever_sq / inertia)) + list(damping * lever_sq / inertia)
    return min(2.5 / max(rates), 0.005)


#: Memory a run may plan for, as a fraction of this machine's physical memory.
MEMORY_FRACTION = 0.5
#: Bytes per physics step: step times, the load's desired velocity and acceleration and the
#: disturbance (104 B) plus the trajectory's temporaries while it is sampled (~150 B).
BYTES_PER_STEP = 250
#: Bytes per log sample and quadrotor: kernel rows, RunLog arrays, MCAP messages and figures.
#: Peak RSS of 600-s nominal runs (3 quadrotors) grew 2.75 kB per sample from 100 to 1000 Hz.
BYTES_PER_SAMPLE_PER_QUAD = 1000


def _physical_memory_bytes() -> int:
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # not a POSIX system: do not refuse
        return 1 << 62


def run_memory_bytes(duration_s: float, dt_s: float, log_rate_hz: float, n: int) -> float:
    """Estimated peak memory of a run's arrays: per step plus per log sample and quadrotor."""
    return (duration_s / dt_s) * BYTES_PER_STEP + (
        duration_s * log_rate_hz + 1
    ) * BYTES_PER_SAMPLE_PER_QUAD * n


def validate(cfg: DictConfig) -> None:
    """Checks on a composed config; raises ConfigError naming the first bad key.

    Every value against its declaration first (:mod:`slcli.rules`), then what spans keys.
    """
    from slcli.control.allocation import geometry_matrix  # lazy: scipy only when validating

    check_config(cfg, Config)
    rho, _, lengths = team_geometry(cfg)
    n = rho.shape[0]
    _check(
        bool(np.linalg.matrix_rank(geometry_matrix(rho)) == 6),
        "plant.team.load_attachment_m",
        rho.tolist(),
        "the points must not be coincident or collinear (the cables could not produce every "
        "moment: G of eq. 17 has rank < 6)",
    )
    quad = cfg.plant.quadrotor
    sim = cfg.sim
    dt_max = max_stable_dt(cfg, rho)
    _check(
        sim.dt_s <= dt_max,
        "sim.dt_s",
        sim.dt_s,
        f"must be <= {dt_max:.4g} s for this plant (fastest cable, motor and load modes)",
    )
    ratio = sim.allocation_period_s / sim.dt_s
    _check(
        abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1,
        "sim.allocation_period_s",
        sim.allocation_period_s,
        f"must be a whole multiple of sim.dt_s={sim.dt_s}",
    )
    log_ratio = 1.0 / (cfg.logging.rate_hz * sim.dt_s)
    _check(
        log_ratio >= 1 - 1e-9,
        "logging.rate_hz",
        cfg.logging.rate_hz,
        f"must be <= 1/sim.dt_s = {1 / sim.dt_s:g} Hz (the physics rate)",
    )
    _check(
        cfg.logging.scene_rate_hz <= cfg.logging.rate_hz,
        "logging.scene_rate_hz",
        cfg.logging.scene_rate_hz,
        f"must be <= logging.rate_hz = {cfg.logging.rate_hz:g} Hz (the scene draws log samples)",
    )
    _check(
        cfg.logging.mcap or not cfg.logging.video,
        "logging.video",
        cfg.logging.video,
        "needs logging.mcap=true (the video is drawn from log.mcap)",
    )
    _check(
        cfg.scenario.duration_s >= sim.allocation_period_s,
        "scenario.duration_s",
        cfg.scenario.duration_s,
        f"must be >= sim.allocation_period_s={sim.allocation_period_s}",
    )
    needed = run_memory_bytes(cfg.scenario.duration_s, sim.dt_s, cfg.logging.rate_hz, n)
    budget = MEMORY_FRACTION * _physical_memory_bytes()
    _check(
        needed <= budget,
        "scenario.duration_s",
        cfg.scenario.duration_s,
        f"needs about {needed / 2**30:.3g} GiB of memory at sim.dt_s={sim.dt_s} and "
        f"logging.rate_hz={cfg.logging.rate_hz:g}; at most {budget / 2**30:.3g} GiB "
        f"(half of this machine's) allowed, i.e. <= "
        f"{cfg.scenario.duration_s * budget / needed:.4g} s",
    )
    # Hover feasibility: each rotor set must lift its airframe plus a fair share of the load.
    max_thrust = rotor_set_max_thrust_N(quad.lift_constant, quad.rotor_speed_max_radps)
    hover = (quad.mass_kg + cfg.plant.load.mass_kg / n) * cfg.plant.gravity_mps2
    _check(
        max_thrust > 1.2 * hover,
        "plant.quadrotor.rotor_speed_max_radps",
        quad.rotor_speed_max_radps,
        f"gives {max_thrust:.3g} N of thrust; hover needs > {1.2 * hover:.3g} N "
        f"(1.2 x weight of quadrotor + load share), i.e. > "
        f"{math.sqrt(1.2 * hover / (4 * quad.lift_constant)):.4g} rad/s",
    )
    allocation = cfg.allocation
    if "safety_distance_m" in allocation:
        d_s = allocation.safety_distance_m
        reach = float(np.max(np.linalg.norm(rho[:, :2], axis=1)) + lengths.max())
        _check(
            d_s < 2 * reach,
            "allocation.safety_distance_m",
            d_s,
            f"must be < {2 * reach:.3g} m (twice the farthest cable reach)",
        )
        _check(
            allocation.max_force_N > allocation.min_tension_N,
            "allocation.max_force_N",
            allocation.max_force_N,
            f"must be > allocation.min_tension_N={allocation.min_tension_N}",
        )
