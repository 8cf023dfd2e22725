"""Structured-config schemas: the shape, types and allowed values of the configuration
(annotations as :mod:`slcli.rules` describes), registered in Hydra's ConfigStore
(:mod:`slcli.config.registration`), so Hydra rejects a mistyped key or a wrong type when it
composes. Plugin nodes (controllers, allocators, cable model, trajectory, disturbance, terrain,
wind, uncertainty, study) carry a ``_target_`` and are declared by the plugin's own annotated
fields; :mod:`slcli.config.validation` checks every value and the physics across keys.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Any

from omegaconf import MISSING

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
