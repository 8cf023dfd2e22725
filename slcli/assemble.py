"""Build a runnable system from a composed config: plant parameters and plugins (``_target_``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from slcli.config import ConfigError, team_geometry, validate
from slcli.control.allocation import Allocator
from slcli.control.geometric import GeometricForceController
from slcli.control.lqr import LoadController
from slcli.disturbance import Disturbance
from slcli.kernel import DivergenceLimits
from slcli.model.params import PlantParams
from slcli.model.quadrotor import mixer_matrices
from slcli.model.rotation import euler_to_matrix, matrix_to_quaternion
from slcli.terrain import TerrainSetup, build_terrain, check_start
from slcli.trajectory import Trajectory


@dataclass
class SimSettings:
    dt_s: float
    allocation_period_s: float
    duration_s: float
    log_every_steps: int
    limits: DivergenceLimits
    max_position_error_m: float
    infeasible_after_s: float
    progress: bool


@dataclass
class System:
    """Everything one run needs: plant, the three control levels, the scenario, the settings."""

    plant: PlantParams
    load_controller: LoadController
    allocator: Allocator
    quad_controller: GeometricForceController
    trajectory: Trajectory
    disturbance: Disturbance
    settings: SimSettings
    initial_position_m: np.ndarray
    initial_quaternion_wxyz: np.ndarray
    load_size_m: np.ndarray
    rotor_arm_m: float
    scenario: str
    settling_tolerance_m: float
    terrain: TerrainSetup | None = None  # issue 7: None = no terrain (flat z = 0 for metrics)


def _plugin(cfg: DictConfig, key: str) -> Any:
    node = OmegaConf.select(cfg, key)
    try:
        return instantiate(node, _convert_="all")
    except Exception as error:  # Hydra wraps constructor errors; report the cause in one line
        cause = error.__cause__ or error
        target = node.get("_target_", "?") if isinstance(node, DictConfig) else "?"
        raise ConfigError(f"{key} ({target}): {str(cause).splitlines()[0]}") from error


def plant_params(cfg: DictConfig, cable: Any) -> PlantParams:
    quad, load = cfg.plant.quadrotor, cfg.plant.load
    rho, offsets, lengths = team_geometry(cfg)
    mixer, mixer_inverse = mixer_matrices(quad.lift_constant, quad.drag_constant, quad.arm_length_m)
    return PlantParams(
        gravity_mps2=float(cfg.plant.gravity_mps2),
        load_mass_kg=float(load.mass_kg),
        load_inertia_kgm2=np.asarray(load.inertia_kgm2, dtype=float),
        load_drag_Nspm=np.asarray(load.drag_Nspm, dtype=float),
        quad_mass_kg=float(quad.mass_kg),
        quad_inertia_kgm2=np.asarray(quad.inertia_kgm2, dtype=float),
        quad_drag_Nspm=np.asarray(quad.drag_Nspm, dtype=float),
        mixer=mixer,
        mixer_inverse=mixer_inverse,
        motor_time_constant_s=float(quad.motor_time_constant_s),
        rotor_speed_max_radps=float(quad.rotor_speed_max_radps),
        load_attachment_m=np.ascontiguousarray(rho),
        quad_attachment_m=np.ascontiguousarray(offsets),
        cable_length_m=np.ascontiguousarray(lengths),
        cable_stiffness_Npm=float(cable.stiffness_Npm),
        cable_damping_Nspm=float(cable.damping_Nspm),
        cable_model=int(cable.model_id),
    )


def assemble(cfg: DictConfig) -> System:
    """Validate ``cfg`` and build the system; raises ConfigError on bad input."""
    validate(cfg)
    cable = _plugin(cfg, "plant.cable")
    plant = plant_params(cfg, cable)
    sim = cfg.sim
    euler = np.radians(np.asarray(cfg.scenario.initial_euler_deg, dtype=float))
    limits = DivergenceLimits(
        math.cos(math.radians(sim.max_quad_tilt_deg)),
        math.cos(math.radians(sim.max_load_tilt_deg)),
        float(sim.ground_height_m),
        float(sim.max_cable_stretch_m),
    )
    settings = SimSettings(
        dt_s=float(sim.dt_s),
        allocation_period_s=float(sim.allocation_period_s),
        duration_s=float(cfg.scenario.duration_s),
        log_every_steps=max(1, round(1.0 / (cfg.logging.rate_hz * sim.dt_s))),
        limits=limits,
        max_position_error_m=float(sim.max_position_error_m),
        infeasible_after_s=float(sim.infeasible_after_s),
        progress=bool(sim.progress),
    )
    terrain = build_terrain(cfg)
    system = System(
        plant=plant,
        load_controller=_plugin(cfg, "load_controller"),
        allocator=_plugin(cfg, "allocation"),
        quad_controller=_plugin(cfg, "quad_controller"),
        trajectory=_plugin(cfg, "scenario.trajectory"),
        disturbance=_plugin(cfg, "scenario.disturbance"),
        settings=settings,
        initial_position_m=np.asarray(cfg.scenario.initial_position_m, dtype=float),
        initial_quaternion_wxyz=matrix_to_quaternion(euler_to_matrix(*euler)),
        load_size_m=np.asarray(cfg.plant.load.size_m, dtype=float),
        rotor_arm_m=float(cfg.plant.quadrotor.arm_length_m),
        scenario=str(cfg.scenario.name),
        settling_tolerance_m=float(cfg.scenario.settling_tolerance_m),
        terrain=terrain,
    )
    check_start(system.initial_position_m, system.trajectory)
    return system
