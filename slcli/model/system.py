"""The coupled system: n quadrotors, one load, n cables; right-hand side and fixed-step RK4.

State layout: see slcli.model.state. Rotor speed commands and the disturbance wrench are held
constant over one step (zero-order hold), as a digital controller does.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from slcli.model.cable import cable_force_on_load
from slcli.model.load import load_accelerations
from slcli.model.params import PlantParams
from slcli.model.quadrotor import (
    attachment_point,
    attachment_velocity,
    quad_accelerations,
    rotor_wrench,
)
from slcli.model.rotation import (
    Vec3,
    add,
    cross,
    inline_jit,
    matTvec,
    quat_derivative,
    quat_to_matrix,
)
from slcli.model.state import (
    LOAD_SIZE,
    OMEGA,
    POS,
    QUAT,
    ROTORS,
    VEL,
    put3,
    put4,
    quad_base,
    quat,
    vec3,
)


@inline_jit
def cable_state(x: np.ndarray, p: PlantParams, i: int) -> tuple[Vec3, float, float]:
    """Force on the load (world), tension and stretch of cable i in state x."""
    load_rot = quat_to_matrix(quat(x, QUAT))
    rho = (p.load_attachment_m[i, 0], p.load_attachment_m[i, 1], p.load_attachment_m[i, 2])
    b = quad_base(i)
    quad_rot = quat_to_matrix(quat(x, b + QUAT))
    offset = (p.quad_attachment_m[i, 0], p.quad_attachment_m[i, 1], p.quad_attachment_m[i, 2])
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


@njit(cache=True)
def system_rhs(
    x: np.ndarray,
    p: PlantParams,
    rotor_command: np.ndarray,
    disturbance: np.ndarray,
    dx: np.ndarray,
) -> None:
    """dx/dt of the full system (eq. 1-11). ``disturbance`` = (F world, M world) on the load."""
    n = p.load_attachment_m.shape[0]
    load_rot = quat_to_matrix(quat(x, QUAT))
    total_force = (disturbance[0], disturbance[1], disturbance[2])
    total_moment = matTvec(load_rot, (disturbance[3], disturbance[4], disturbance[5]))
    g = p.gravity_mps2
    inertia_q = (p.quad_inertia_kgm2[0], p.quad_inertia_kgm2[1], p.quad_inertia_kgm2[2])
    drag_q = (p.quad_drag_Nspm[0], p.quad_drag_Nspm[1], p.quad_drag_Nspm[2])
    for i in range(n):
        force, _, _ = cable_state(x, p, i)
        rho = (p.load_attachment_m[i, 0], p.load_attachment_m[i, 1], p.load_attachment_m[i, 2])
        total_force = add(total_force, force)
        total_moment = add(total_moment, cross(rho, matTvec(load_rot, force)))
        b = quad_base(i)
        q = quat(x, b + QUAT)
        omega = vec3(x, b + OMEGA)
        w = x[b + ROTORS : b + ROTORS + 4]
        tau_phi, tau_theta, tau_psi, thrust = rotor_wrench(p.mixer, w[0], w[1], w[2], w[3])
        offset = (p.quad_attachment_m[i, 0], p.quad_attachment_m[i, 1], p.quad_attachment_m[i, 2])
        accel, alpha = quad_accelerations(
            g,
            p.quad_mass_kg,
            inertia_q,
            drag_q,
            quat_to_matrix(q),
            vec3(x, b + VEL),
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
        g, p.load_mass_kg, inertia_l, drag_l, vec3(x, VEL), omega_l, total_force, total_moment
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


@njit(cache=True)
def rk4_step(
    x: np.ndarray,
    p: PlantParams,
    rotor_command: np.ndarray,
    disturbance: np.ndarray,
    dt_s: float,
    work: np.ndarray,
) -> None:
    """One classical Runge-Kutta step in place; ``work`` is a (6, len(x)) scratch array."""
    k1, k2, k3, k4, tmp, x0 = work[0], work[1], work[2], work[3], work[4], work[5]
    x0[:] = x
    system_rhs(x0, p, rotor_command, disturbance, k1)
    for j in range(x.size):
        tmp[j] = x0[j] + 0.5 * dt_s * k1[j]
    system_rhs(tmp, p, rotor_command, disturbance, k2)
    for j in range(x.size):
        tmp[j] = x0[j] + 0.5 * dt_s * k2[j]
    system_rhs(tmp, p, rotor_command, disturbance, k3)
    for j in range(x.size):
        tmp[j] = x0[j] + dt_s * k3[j]
    system_rhs(tmp, p, rotor_command, disturbance, k4)
    for j in range(x.size):
        x[j] = x0[j] + dt_s / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    _normalize_quaternion(x, QUAT)
    for i in range(p.load_attachment_m.shape[0]):
        _normalize_quaternion(x, quad_base(i) + QUAT)


__all__ = ["LOAD_SIZE", "cable_state", "rk4_step", "system_rhs"]
