"""The coupled system: n quadrotors, one load, n cables; right-hand side and fixed-step RK4.

State layout: see slcli.model.state. Rotor speed commands, the disturbance wrench and the wind
are held constant over one step (zero-order hold), as a digital controller does.
"""

from __future__ import annotations

import math

import numpy as np

from slcli.model.cable import cable_force_on_load, cable_stretch
from slcli.model.faults import FaultFlags
from slcli.model.load import load_accelerations
from slcli.model.params import PlantParams
from slcli.model.quadrotor import (
    attachment_point,
    attachment_velocity,
    degraded_rotor_wrench,
    quad_accelerations,
)
from slcli.model.rotation import (
    Mat3,
    Vec3,
    add,
    cross,
    inline_jit,
    kernel_jit,
    matTvec,
    quat_derivative,
    quat_to_matrix,
    scale,
    sub,
)
from slcli.model.state import (
    LOAD_SIZE,
    OMEGA,
    POS,
    QUAD_SIZE,
    QUAT,
    ROTORS,
    VEL,
    put3,
    put4,
    quad_base,
    quat,
    rotor_speeds,
    vec3,
)


@inline_jit
def cable_state(x: np.ndarray, p: PlantParams, i: int) -> tuple[Vec3, float, float]:
    """Force on the load (world), tension and stretch of cable i in state x (eq. 10, 11)."""
    load_rot = quat_to_matrix(quat(x, QUAT))
    quad_rot = quat_to_matrix(quat(x, quad_base(i) + QUAT))
    return cable_state_oriented(x, p, i, load_rot, quad_rot)


@inline_jit
def cable_state_oriented(
    x: np.ndarray, p: PlantParams, i: int, load_rot: Mat3, quad_rot: Mat3
) -> tuple[Vec3, float, float]:
    """:func:`cable_state` given the rotation matrices D of the load and of quadrotor i.

    The callers in the step loop compute each body's matrix once and pass it to every use.
    """
    rho = (p.load_attachment_m[i, 0], p.load_attachment_m[i, 1], p.load_attachment_m[i, 2])
    offset = (p.quad_attachment_m[i, 0], p.quad_attachment_m[i, 1], p.quad_attachment_m[i, 2])
    b = quad_base(i)
    load_pos, load_vel, load_omega = vec3(x, POS), vec3(x, VEL), vec3(x, OMEGA)
    quad_pos, quad_vel, quad_omega = vec3(x, b + POS), vec3(x, b + VEL), vec3(x, b + OMEGA)
    return cable_force_on_load(
        p.cable_model,
        p.cable_stiffness_Npm,
        p.cable_damping_Nspm,
        p.cable_length_m[i],
        attachment_point(load_pos, load_rot, rho),
        attachment_velocity(load_vel, load_rot, load_omega, rho),
        attachment_point(quad_pos, quad_rot, offset),
        attachment_velocity(quad_vel, quad_rot, quad_omega, offset),
    )


@inline_jit
def cable_stretch_oriented(
    x: np.ndarray, p: PlantParams, i: int, load_rot: Mat3, quad_rot: Mat3
) -> float:
    """The stretch of :func:`cable_state_oriented` from the positions alone (eq. 10)."""
    rho = (p.load_attachment_m[i, 0], p.load_attachment_m[i, 1], p.load_attachment_m[i, 2])
    offset = (p.quad_attachment_m[i, 0], p.quad_attachment_m[i, 1], p.quad_attachment_m[i, 2])
    return cable_stretch(
        p.cable_length_m[i],
        attachment_point(vec3(x, POS), load_rot, rho),
        attachment_point(vec3(x, quad_base(i) + POS), quad_rot, offset),
    )


@inline_jit
def system_rhs(
    x: np.ndarray,
    p: PlantParams,
    rotor_command: np.ndarray,
    disturbance: np.ndarray,
    wind: np.ndarray,
    faults: FaultFlags,
    dx: np.ndarray,
) -> None:
    """dx/dt of the full system (eq. 1-11). ``disturbance`` = (F world, M world) on the load;
    ``wind`` = the air velocity (world): the drag of eq. 1/6 and eq. 8 acts on the airspeed
    v - wind (in still air, wind = 0, it is the ground speed v of the report, bit for bit);
    ``faults`` (slcli.model.faults) scale cable forces and rotor lift, and freeze landed bodies.

    Compiled inline into its callers (:func:`rk4_step`, the logger), which then stay free of
    calls to other compiled functions (see ``kernel_jit``); it can still be called from Python.
    """
    n = p.load_attachment_m.shape[0]
    load_rot = quat_to_matrix(quat(x, QUAT))
    total_force = (disturbance[0], disturbance[1], disturbance[2])
    total_moment = matTvec(load_rot, (disturbance[3], disturbance[4], disturbance[5]))
    g = p.gravity_mps2
    inertia_q = (p.quad_inertia_kgm2[0], p.quad_inertia_kgm2[1], p.quad_inertia_kgm2[2])
    drag_q = (p.quad_drag_Nspm[0], p.quad_drag_Nspm[1], p.quad_drag_Nspm[2])
    air = (wind[0], wind[1], wind[2])
    for i in range(n):
        b = quad_base(i)
        if faults.landed[i]:  # a released quadrotor resting on the ground
            for j in range(b, b + QUAD_SIZE):
                dx[j] = 0.0
            continue
        q = quat(x, b + QUAT)
        quad_rot = quat_to_matrix(q)
        force = scale(
            faults.cable_attached[i], cable_state_oriented(x, p, i, load_rot, quad_rot)[0]
        )
        rho = (p.load_attachment_m[i, 0], p.load_attachment_m[i, 1], p.load_attachment_m[i, 2])
        total_force = add(total_force, force)
        total_moment = add(total_moment, cross(rho, matTvec(load_rot, force)))
        omega = vec3(x, b + OMEGA)
        w = rotor_speeds(x, b)
        e = faults.rotor_efficiency
        tau_phi, tau_theta, tau_psi, thrust = degraded_rotor_wrench(
            p.mixer, w, (e[i, 0], e[i, 1], e[i, 2], e[i, 3])
        )
        offset = (p.quad_attachment_m[i, 0], p.quad_attachment_m[i, 1], p.quad_attachment_m[i, 2])
        accel, alpha = quad_accelerations(
            g,
            p.quad_mass_kg,
            inertia_q,
            drag_q,
            quad_rot,
            sub(vec3(x, b + VEL), air),
            omega,
            thrust,
            (tau_phi, tau_theta, tau_psi),
            force,
            offset,
        )
        put3(dx, b + POS, vec3(x, b + VEL))
        put3(dx, b + VEL, accel)
        put4(dx, b + QUAT, quat_derivative(q, omega))
        put3(dx, b + OMEGA, alpha)
        for j in range(4):
            dx[b + ROTORS + j] = (rotor_command[i, j] - w[j]) / p.motor_time_constant_s
    inertia_l = (p.load_inertia_kgm2[0], p.load_inertia_kgm2[1], p.load_inertia_kgm2[2])
    drag_l = (p.load_drag_Nspm[0], p.load_drag_Nspm[1], p.load_drag_Nspm[2])
    omega_l = vec3(x, OMEGA)
    accel, alpha = load_accelerations(
        g,
        p.load_mass_kg,
        inertia_l,
        drag_l,
        sub(vec3(x, VEL), air),
        omega_l,
        total_force,
        total_moment,
    )
    put3(dx, POS, vec3(x, VEL))
    put3(dx, VEL, accel)
    put4(dx, QUAT, quat_derivative(quat(x, QUAT), omega_l))
    put3(dx, OMEGA, alpha)


@inline_jit
def _normalize_quaternion(x: np.ndarray, start: int) -> None:
    s = 1.0 / math.sqrt(x[start] ** 2 + x[start + 1] ** 2 + x[start + 2] ** 2 + x[start + 3] ** 2)
    for k in range(4):
        x[start + k] *= s


@kernel_jit
def rk4_step(
    x: np.ndarray,
    p: PlantParams,
    rotor_command: np.ndarray,
    disturbance: np.ndarray,
    wind: np.ndarray,
    faults: FaultFlags,
    dt_s: float,
    work: np.ndarray,
) -> None:
    """One classical Runge-Kutta step in place; ``work`` is a (6, len(x)) scratch array.

    Rows 0-3 of ``work`` take the slopes k1..k4 and row 4 the state each one is evaluated at:
    k1 at x, k2 at x + dt/2 k1, k3 at x + dt/2 k2, k4 at x + dt k3. Looping over the four stages
    keeps a single inlined copy of system_rhs (four copies would double the compile time).
    """
    stage = work[4]
    for j in range(x.size):
        stage[j] = x[j]
    for s in range(4):
        slope = work[s]
        system_rhs(stage, p, rotor_command, disturbance, wind, faults, slope)
        if s < 3:
            h = (0.5 * dt_s, 0.5 * dt_s, dt_s)[s]
            for j in range(x.size):
                stage[j] = x[j] + h * slope[j]
    k1, k2, k3, k4 = work[0], work[1], work[2], work[3]
    for j in range(x.size):
        x[j] = x[j] + dt_s / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    _normalize_quaternion(x, QUAT)
    for i in range(p.load_attachment_m.shape[0]):
        _normalize_quaternion(x, quad_base(i) + QUAT)


__all__ = [
    "LOAD_SIZE",
    "cable_state",
    "cable_state_oriented",
    "cable_stretch_oriented",
    "rk4_step",
    "system_rhs",
]
