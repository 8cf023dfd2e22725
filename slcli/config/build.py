"""The one builder from a composed config to a runnable :class:`~slcli.sim.system.System`:
plant parameters, plugins instantiated from their ``_target_``, the terrain, the start check.

The terrain is built once and shared with a trajectory whose ``terrain`` is ``${terrain.surface}``
(a DEM is read once); a DEM reads the cells under the reference's horizontal track
(``read_around``), known only once the trajectory exists."""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

import numpy as np
from hydra.utils import get_object, instantiate
from omegaconf import DictConfig, OmegaConf

from slcli.config.faults import fault_plan
from slcli.config.validation import team_geometry, validate
from slcli.control.capabilities import Capability, declares
from slcli.control.interfaces import FAMILIES, missing_members
from slcli.errors import ConfigError, show_value
from slcli.model.params import PlantParams, rotor_set_max_thrust_N
from slcli.model.quadrotor import mixer_matrices
from slcli.model.rotation import euler_to_matrix, matrix_to_quaternion
from slcli.rules import memory_budget_bytes
from slcli.scenario.terrain.surfaces import TerrainValueError
from slcli.scenario.trajectory import Trajectory
from slcli.scenario.uncertainty import ParameterUncertainty
from slcli.sim.kernel import DivergenceLimits
from slcli.sim.system import SimSettings, System
from slcli.sim.terrain_guard import TerrainSetup


def _plugin(cfg: DictConfig, key: str, share: dict[str, Any] | None = None) -> Any:
    """The plugin built from the config node at ``key`` (its ``_target_`` and parameters);
    ``share`` passes these built objects to its constructor as they are (instantiate's own
    keyword arguments would be deep-copied).

    Hydra wraps the constructor's errors; the cause is reported in one line naming the key: a
    :class:`~slcli.scenario.terrain.surfaces.TerrainValueError` by its parameter
    (``terrain.surface.spacing_m=...: ...``), any other error with the plugin's target.
    """
    node = OmegaConf.select(cfg, key)
    try:
        if share:
            factory = instantiate(node, _convert_="all", _partial_=True, **dict.fromkeys(share))
            return factory(**share)
        return instantiate(node, _convert_="all")
    except Exception as error:
        cause = error.__cause__ or error
        if isinstance(cause, TerrainValueError):
            raise ConfigError(f"{key}.{cause}") from error
        target = node.get("_target_", "?") if isinstance(node, DictConfig) else "?"
        message = str(cause).splitlines()[0] if str(cause) else type(cause).__name__
        if isinstance(cause, ValueError) and _names_a_field(message, node):
            raise ConfigError(f"{key}.{message}") from error  # a plugin's own cross-check
        raise ConfigError(f"{key} ({target}): {message}") from error


def _names_a_field(message: str, node: Any) -> bool:
    """Whether a plugin's error message starts with one of its fields (``shard=4: ...``), the
    form :mod:`slcli.rules` asks of checks across fields."""
    name = re.match(r"([A-Za-z_]\w*)[=.:]", message)
    if name is None or not isinstance(node, DictConfig):
        return False
    try:
        target = get_object(str(node.get("_target_")))
    except Exception:  # not importable: instantiate has said so already
        return False
    fields = (
        {f.name for f in dataclasses.fields(target)} if dataclasses.is_dataclass(target) else set()
    )
    return name.group(1) in fields | {str(k) for k in node}


def _family_plugin(cfg: DictConfig, key: str) -> Any:
    """The plugin at ``key`` (a control family of slcli.control.interfaces), checked to have
    every member the run calls: one line naming the missing ones instead of an AttributeError
    after the simulation."""
    plugin = _plugin(cfg, key)
    missing = missing_members(plugin, key)
    if missing:
        protocol = FAMILIES[key][0].__name__
        raise ConfigError(
            f"{key} ({type(plugin).__module__}.{type(plugin).__qualname__}): lacks "
            f"{', '.join(missing)} of slcli.control.interfaces.{protocol}"
        )
    return plugin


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
        log_rate_hz=float(cfg.logging.rate_hz),
        limits=limits,
        max_position_error_m=float(sim.max_position_error_m),
        infeasible_after_s=float(sim.infeasible_after_s),
        progress=bool(sim.progress),
    )
    surface = build_surface(cfg)
    trajectory = build_trajectory(cfg, surface)
    terrain = terrain_setup(cfg, surface)
    wind = _plugin(cfg, "wind")
    check_wind_field(cfg, wind, trajectory)
    start = cfg.scenario.initial_position_m
    system = System(
        plant=plant,
        load_controller=_family_plugin(cfg, "load_controller"),
        allocator=_family_plugin(cfg, "allocation"),
        quad_controller=_family_plugin(cfg, "quad_controller"),
        trajectory=trajectory,
        disturbance=_plugin(cfg, "scenario.disturbance"),
        settings=settings,
        initial_position_m=(
            trajectory.sample(np.zeros(1)).position_m[0]
            if start is None
            else np.asarray(start, dtype=float)
        ),
        initial_quaternion_wxyz=matrix_to_quaternion(euler_to_matrix(*euler)),
        load_size_m=np.asarray(cfg.plant.load.size_m, dtype=float),
        rotor_arm_m=float(cfg.plant.quadrotor.arm_length_m),
        scenario=str(cfg.scenario.name),
        settling_tolerance_m=float(cfg.scenario.settling_tolerance_m),
        max_thrust_N=rotor_set_max_thrust_N(
            cfg.plant.quadrotor.lift_constant, cfg.plant.quadrotor.rotor_speed_max_radps
        ),
        terrain=terrain,
        wind=wind,
        faults=fault_plan(cfg, plant.n_quadrotors, plant.quad_mass_kg),
    )
    check_start(system.initial_position_m, system.trajectory)
    check_force_planner(system, cfg)
    return system


def check_force_planner(system: System, cfg: DictConfig) -> None:
    """An allocator that plans the forces over a horizon (``allocation=mpc_forces``) keeps its
    own team and rows: no team rebuilt after a fault, no terrain clearance rows."""
    if not declares(system.allocator, Capability.FORCE_PLAN):
        return
    for key, absent in (("fault", system.faults is None), ("terrain", system.terrain is None)):
        if not absent:
            raise ConfigError(
                f"{key}={show_value(OmegaConf.select(cfg, f'{key}.name', default=key))}: "
                f"allocation={type(system.allocator).__name__} plans the forces of the whole "
                f"team without {key} (use {key}=none, or allocation=nullspace_qp)"
            )


def check_wind_field(cfg: DictConfig, wind: Any, trajectory: Trajectory) -> None:
    """A wind whose field costs memory (``field_bytes``: Dryden turbulence along the air path)
    must fit this machine's budget (the reference sampled every ``TRACK_STEP_S``)."""
    field_bytes = getattr(wind, "field_bytes", None)
    if not callable(field_bytes):
        return
    duration = float(cfg.scenario.duration_s)
    t = np.linspace(0.0, duration, max(2, math.ceil(duration / TRACK_STEP_S) + 1))
    needed, budget = field_bytes(t, trajectory.sample(t).velocity_mps), memory_budget_bytes()
    if needed > budget:
        ppl = float(cfg.wind.points_per_length)
        raise ConfigError(
            f"wind.points_per_length={ppl!r}: the turbulence field along this run's air path "
            f"needs about {needed / 2**30:.3g} GiB; at most {budget / 2**30:.3g} GiB (half of "
            f"this machine's) allowed, i.e. points_per_length <= {ppl * budget / needed:.4g}"
        )


def build_terrain(cfg: DictConfig) -> TerrainSetup | None:
    """The run's TerrainSetup from ``cfg.terrain`` (None when ``terrain.surface`` is null), a DEM
    read under the flight of ``scenario.trajectory``. Raises ConfigError naming the key."""
    surface = build_surface(cfg)
    build_trajectory(cfg, surface)
    return terrain_setup(cfg, surface)


def build_surface(cfg: DictConfig) -> Any:
    """The terrain plugin of ``cfg.terrain.surface`` (None when null), its margins and the
    trajectory's AGL checked; raises :class:`~slcli.errors.ConfigError` naming the key
    (``terrain.surface.<field>``...)."""
    node = OmegaConf.select(cfg, "terrain")
    if node is None:
        return None
    size = np.asarray(cfg.plant.load.size_m, dtype=float)
    trajectory = OmegaConf.select(cfg, "scenario.trajectory")
    if isinstance(trajectory, DictConfig) and "height_agl_m" in trajectory:
        h_agl = trajectory.height_agl_m
        least = float(node.load_margin_m) + 0.5 * float(np.linalg.norm(size))
        if not (isinstance(h_agl, int | float) and h_agl >= least):
            raise ConfigError(
                f"scenario.trajectory.height_agl_m={show_value(h_agl)}: must be >= {least:.3g} m "
                f"(terrain.load_margin_m + half the load's diagonal)"
            )
    if node.get("surface") is None:
        return None
    surface = _plugin(cfg, "terrain.surface")
    for method in ("height", "gradient", "hessian"):
        if not callable(getattr(surface, method, None)):
            raise ConfigError(
                f"terrain.surface={type(surface).__name__}: a terrain needs a {method}(x, y) method"
            )
    return surface


TRACK_STEP_S = 0.1  # sampling of the horizontal track a DEM is read around


def build_trajectory(cfg: DictConfig, surface: Any) -> Any:
    """``scenario.trajectory``, sharing ``surface`` when its ``terrain`` is ``${terrain.surface}``;
    then every DEM among them (``read_around``) reads the cells under the reference's horizontal
    track over ``[0, scenario.duration_s]``."""
    node = OmegaConf.select(cfg, "scenario.trajectory")
    raw = OmegaConf.to_container(node, resolve=False) if isinstance(node, DictConfig) else None
    shares = (
        surface is not None and isinstance(raw, dict) and raw.get("terrain") == "${terrain.surface}"
    )
    trajectory = _plugin(cfg, "scenario.trajectory", {"terrain": surface} if shares else None)
    dems = {id(s): s for s in (surface, getattr(trajectory, "surface", None)) if s is not None}
    dems = {k: s for k, s in dems.items() if callable(getattr(s, "read_around", None))}
    if dems:
        duration = float(cfg.scenario.duration_s)
        t = np.linspace(0.0, duration, max(2, math.ceil(duration / TRACK_STEP_S) + 1))
        horizontal = getattr(trajectory, "horizontal_track", None)
        track = horizontal(t) if horizontal is not None else trajectory.sample(t).position_m[:, :2]
        for dem in dems.values():
            try:
                dem.read_around(track)
            except TerrainValueError as error:
                raise ConfigError(f"terrain.surface.{error}") from error
    return trajectory


def terrain_setup(cfg: DictConfig, surface: Any) -> TerrainSetup | None:
    """The TerrainSetup of a built surface (None without one)."""
    if surface is None:
        return None
    node = cfg.terrain
    return TerrainSetup(
        surface,
        float(node.quad_margin_m),
        float(node.load_margin_m),
        float(node.binding_tolerance_m),
        np.asarray(cfg.plant.load.size_m, dtype=float),
    )


START_TOLERANCE_M = 0.01


def check_start(initial_position_m: np.ndarray, trajectory: Trajectory) -> None:
    """A terrain-following run must start where its reference starts (terrain + h_AGL), to
    within ``START_TOLERANCE_M`` (the hover trim starts at ``scenario.initial_position_m``)."""
    height_agl_m = trajectory.height_agl_m
    if height_agl_m is None:
        return
    start = trajectory.sample(np.zeros(1)).position_m[0]
    if np.max(np.abs(start - initial_position_m)) > START_TOLERANCE_M:
        ground = start[2] - float(height_agl_m)
        raise ConfigError(
            f"scenario.initial_position_m={np.round(initial_position_m, 6).tolist()}: must be "
            f"the reference start {np.round(start, 6).tolist()} (terrain {ground:.4g} m + "
            f"scenario.trajectory.height_agl_m)"
        )


def build_tuning(cfg: DictConfig) -> Any:
    """The ``tune`` settings of a robust tuning trial (the plugin its ``_target_`` names)."""
    return _plugin(cfg, "tune")


def build_study(cfg: DictConfig) -> tuple[Any, ParameterUncertainty]:
    """The ``study`` settings (the plugin its ``_target_`` names) and the ``uncertainty`` plugin
    of a Monte-Carlo study; raises ConfigError naming the key."""
    node = OmegaConf.select(cfg, "study")
    if not (isinstance(node, DictConfig) and "_target_" in node):
        raise ConfigError(
            f"study={show_value(node)}: needs the study settings (+study=monte_carlo)"
        )
    settings = _plugin(cfg, "study")
    uncertainty = _plugin(cfg, "uncertainty")
    if not isinstance(uncertainty, ParameterUncertainty):
        raise ConfigError(f"uncertainty={type(uncertainty).__name__}: needs a ParameterUncertainty")
    return settings, uncertainty
