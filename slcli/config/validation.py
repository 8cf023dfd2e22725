"""Physics validation of a composed config: every value against its declaration
(:func:`slcli.config.checks.check_config`), then what spans several keys (the team's geometry,
the step size against the plant's fastest modes, rates, memory, hover thrust). Every rejection
names the key, the value and what is allowed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from slcli.config.checks import check_config
from slcli.config.schema import Config
from slcli.errors import ConfigError, show_value
from slcli.model.params import rotor_set_max_thrust_N
from slcli.rules import memory_budget_bytes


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


#: Bytes per physics step: step times, the load's desired velocity and acceleration and the
#: disturbance (104 B) plus the trajectory's temporaries while it is sampled (~150 B).
BYTES_PER_STEP = 250
#: Bytes per log sample and quadrotor: kernel rows, RunLog arrays, MCAP messages and figures.
#: Peak RSS of 600-s nominal runs (3 quadrotors) grew 2.75 kB per sample from 100 to 1000 Hz.
BYTES_PER_SAMPLE_PER_QUAD = 1000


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
    budget = memory_budget_bytes()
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
