"""The compiled inner loop: physics steps with quadrotor control between allocation updates.

The Python driver (slcli.sim.loop) calls :func:`advance` once per allocation period T_opt;
inside it, every physics step runs the geometric controller of each quadrotor (eq. 23-34) on the
held allocation, then one RK4 step of the plant (eq. 1-11), checks for divergence and records
log samples. Nothing here allocates memory: all buffers come in from the driver.

The controller sees ``model``, the plant it was designed for; the physics runs ``p``, the plant
as it is. They are the same object unless a study draws the plant's parameters (issue 16).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from slcli.control.geometric import GeometricGains, geometric_control
from slcli.model.dynamics import cable_state_oriented, cable_stretch_oriented, rk4_step, system_rhs
from slcli.model.params import PlantParams
from slcli.model.quadrotor import rotor_wrench
from slcli.model.rotation import kernel_jit, quat_to_matrix
from slcli.model.state import POS, QUAT, VEL, quad_base, quat, rotor_speeds

OK = 0
NONFINITE = 1
QUAD_TILT = 2
LOAD_TILT = 3
BELOW_GROUND = 4
CABLE_OVERSTRETCH = 5
DIVERGENCE_REASONS = {
    NONFINITE: "non-finite state",
    QUAD_TILT: "quadrotor tilt beyond limit",
    LOAD_TILT: "load tilt beyond limit",
    BELOW_GROUND: "body below the ground",
    CABLE_OVERSTRETCH: "cable stretch beyond limit",
}


class DivergenceLimits(NamedTuple):
    max_quad_tilt_cos: float  # cos of the largest allowed angle between body z and world z
    max_load_tilt_cos: float
    ground_height_m: float
    max_cable_stretch_m: float


class LogBuffers(NamedTuple):
    """Log samples, one row per entry of the run's ``log_steps`` (see slcli.sim.loop)."""

    state: np.ndarray  # (N, state size)
    cable: np.ndarray  # (N, n, 5): force on load xyz (world), tension, stretch
    thrust_N: np.ndarray  # (N, n)
    load_accel: np.ndarray  # (N, 3)


class Scratch(NamedTuple):
    work: np.ndarray  # (6, state size) RK4 stages
    dx: np.ndarray  # (state size,)
    rotor_command: np.ndarray  # (n, 4)


@kernel_jit
def record_sample(
    x: np.ndarray,
    p: PlantParams,
    disturbance: np.ndarray,
    wind: np.ndarray,
    log: LogBuffers,
    row: int,
    scratch: Scratch,
) -> None:
    """Store state, cable forces, rotor thrusts and load acceleration in log row ``row``."""
    for j in range(x.size):
        log.state[row, j] = x[j]
    system_rhs(x, p, scratch.rotor_command, disturbance, wind, scratch.dx)
    for k in range(3):
        log.load_accel[row, k] = scratch.dx[VEL + k]
    load_rot = quat_to_matrix(quat(x, QUAT))
    for i in range(p.load_attachment_m.shape[0]):
        b = quad_base(i)
        quad_rot = quat_to_matrix(quat(x, b + QUAT))
        force, tension, stretch = cable_state_oriented(x, p, i, load_rot, quad_rot)
        log.cable[row, i, 0] = force[0]
        log.cable[row, i, 1] = force[1]
        log.cable[row, i, 2] = force[2]
        log.cable[row, i, 3] = tension
        log.cable[row, i, 4] = stretch
        w = rotor_speeds(x, b)
        log.thrust_N[row, i] = rotor_wrench(p.mixer, w[0], w[1], w[2], w[3])[3]


@kernel_jit
def check_divergence(x: np.ndarray, p: PlantParams, limits: DivergenceLimits) -> tuple[int, int]:
    """(reason code, body index; -1 for the load) of the first violated limit, or (OK, -1)."""
    finite = True
    for j in range(x.size):
        finite &= math.isfinite(x[j])  # no early exit: this loop vectorises
    if not finite:
        return NONFINITE, -1
    if x[POS + 2] < limits.ground_height_m:
        return BELOW_GROUND, -1
    _qw, qx, qy, _qz = x[QUAT], x[QUAT + 1], x[QUAT + 2], x[QUAT + 3]
    if 1.0 - 2.0 * (qx * qx + qy * qy) < limits.max_load_tilt_cos:
        return LOAD_TILT, -1
    load_rot = quat_to_matrix(quat(x, QUAT))
    for i in range(p.load_attachment_m.shape[0]):
        b = quad_base(i)
        if x[b + POS + 2] < limits.ground_height_m:
            return BELOW_GROUND, i
        qx, qy = x[b + QUAT + 1], x[b + QUAT + 2]
        if 1.0 - 2.0 * (qx * qx + qy * qy) < limits.max_quad_tilt_cos:
            return QUAD_TILT, i
        quad_rot = quat_to_matrix(quat(x, b + QUAT))
        if cable_stretch_oriented(x, p, i, load_rot, quad_rot) > limits.max_cable_stretch_m:
            return CABLE_OVERSTRETCH, i
    return OK, -1


@kernel_jit
def advance(
    x: np.ndarray,
    p: PlantParams,
    model: PlantParams,
    gains: GeometricGains,
    limits: DivergenceLimits,
    allocated_force: np.ndarray,
    attitude_integral: np.ndarray,
    desired_velocity: np.ndarray,
    desired_acceleration: np.ndarray,
    disturbance: np.ndarray,
    wind: np.ndarray,
    dt_s: float,
    first_step: int,
    log_steps: np.ndarray,
    log_row: int,
    log: LogBuffers,
    scratch: Scratch,
) -> tuple[int, int, int]:
    """Run ``len(desired_velocity)`` physics steps from global step ``first_step``.

    Rows k of ``desired_velocity``, ``desired_acceleration`` (the load's, eq. 23),
    ``disturbance`` (F, M world) and ``wind`` (air velocity, world) belong to step
    ``first_step + k``. ``log_steps`` (sorted global steps, one per row of ``log``) says which
    states are recorded; ``log_row`` is the first of its entries >= ``first_step``. Returns
    (status, steps completed, index of the offending body) where status is OK or a divergence
    code.
    """
    n_steps = desired_velocity.shape[0]
    row = log_row
    for k in range(n_steps):
        step = first_step + k
        v_des = (desired_velocity[k, 0], desired_velocity[k, 1], desired_velocity[k, 2])
        a_des = (desired_acceleration[k, 0], desired_acceleration[k, 1], desired_acceleration[k, 2])
        geometric_control(
            x,
            model,
            gains,
            allocated_force,
            v_des,
            a_des,
            attitude_integral,
            dt_s,
            scratch.rotor_command,
        )
        if row < log_steps.shape[0] and log_steps[row] == step:
            record_sample(x, p, disturbance[k], wind[k], log, row, scratch)
            row += 1
        rk4_step(x, p, scratch.rotor_command, disturbance[k], wind[k], dt_s, scratch.work)
        status, body = check_divergence(x, p, limits)
        if status != OK:
            return status, k + 1, body
    return OK, n_steps, -1
