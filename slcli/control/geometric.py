"""Geometric SO(3) quadrotor controller that tracks a desired force (report §3.3, eq. 23-34).

Runs at every physics step inside the compiled loop, so it is written on tuples (no arrays).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, NamedTuple

import numpy as np

from slcli.model.params import PlantParams
from slcli.model.quadrotor import rotor_speed_command
from slcli.model.rotation import (
    Mat3,
    Vec3,
    add,
    cross,
    dot,
    from_columns,
    inline_jit,
    kernel_jit,
    matTmat,
    mul,
    norm,
    quat_to_matrix,
    scale,
    sub,
    vee_skew_part,
)
from slcli.model.state import OMEGA, QUAT, quad_base, quat, vec3
from slcli.rules import NON_NEGATIVE, POSITIVE, OneOf

#: Eq. 23 feed-forward sources.
FEEDFORWARD_LOAD = 0  # the load's desired velocity and acceleration (the report's approximation)
FEEDFORWARD_NONE = 1  # hover feed-forward only (gravity), no motion terms
FEEDFORWARD_MODES = {"load_desired": FEEDFORWARD_LOAD, "none": FEEDFORWARD_NONE}


class GeometricGains(NamedTuple):
    """Table 4 gains and the eq. 27 reference direction, as the compiled loop reads them."""

    attitude_gain: float  # K_R
    rate_gain: float  # K_Omega
    integral_gain: float  # K_RI
    integral_limit: float  # anti-windup bound on each component of e_RI [rad s]
    reference_x: np.ndarray  # (3,) x_arb,des of eq. 27
    feedforward: int


@dataclass(frozen=True)
class GeometricForceController:
    """Quadrotor controller plugin (eq. 23-34) with Table 4 gains.

    ``trim_integral``: the hover trim starts e_RI (eq. 34) at the value that balances the cable
    offset's moment; ``false`` starts it at zero, as the report states.
    ``integral_limit`` clamps each component of e_RI (anti-windup; not in the report).
    """

    attitude_gain: Annotated[float, POSITIVE] = 1.1
    rate_gain: Annotated[float, POSITIVE] = 0.2
    integral_gain: Annotated[float, NON_NEGATIVE] = 0.5
    integral_limit: Annotated[float, NON_NEGATIVE] = 1.0
    reference_x: tuple[float, float, float] = (1.0, 0.0, 0.0)
    feedforward: Annotated[str, OneOf(*FEEDFORWARD_MODES)] = "load_desired"
    trim_integral: bool = True

    def gains(self) -> GeometricGains:
        return GeometricGains(
            float(self.attitude_gain),
            float(self.rate_gain),
            float(self.integral_gain),
            float(self.integral_limit),
            np.asarray(self.reference_x, dtype=float),
            FEEDFORWARD_MODES[self.feedforward],
        )


@inline_jit
def desired_force(
    p: PlantParams, gains: GeometricGains, allocated: Vec3, v_des: Vec3, a_des: Vec3
) -> Vec3:
    """Eq. 23: F_des = F_i + A v_des + m g e_z + m a_des."""
    drag = (p.quad_drag_Nspm[0], p.quad_drag_Nspm[1], p.quad_drag_Nspm[2])
    weight = (0.0, 0.0, p.quad_mass_kg * p.gravity_mps2)
    if gains.feedforward == FEEDFORWARD_NONE:
        return add(allocated, weight)
    return add(add(allocated, mul(drag, v_des)), add(weight, scale(p.quad_mass_kg, a_des)))


@inline_jit
def desired_attitude(force_des: Vec3, reference_x: Vec3) -> Mat3:
    """Eq. 26-29: body z along F_des, body y from z_des x x_arb, body x = y x z."""
    z_des = scale(1.0 / norm(force_des), force_des)
    y_raw = cross(z_des, reference_x)
    y_norm = norm(y_raw)
    if y_norm < 1e-9:  # F_des parallel to x_arb: fall back to the world y axis
        y_raw = cross(z_des, (0.0, 1.0, 0.0))
        y_norm = norm(y_raw)
        y_raw = scale(-1.0, y_raw)
    y_des = scale(1.0 / y_norm, y_raw)
    return from_columns(cross(y_des, z_des), y_des, z_des)


@inline_jit
def attitude_error(attitude: Mat3, attitude_des: Mat3) -> Vec3:
    """Eq. 30: e_R = 1/2 (R_d^T R - R^T R_d)^vee."""
    return scale(0.5, vee_skew_part(matTmat(attitude_des, attitude)))


@kernel_jit
def geometric_control(
    x: np.ndarray,
    p: PlantParams,
    gains: GeometricGains,
    allocated_force: np.ndarray,
    v_des: Vec3,
    a_des: Vec3,
    attitude_integral: np.ndarray,
    dt_s: float,
    rotor_command: np.ndarray,
) -> None:
    """One control step for every quadrotor: rotor speed commands from the held allocation.

    Desired body rates (eq. 32) are taken as zero: the allocation is held piecewise constant,
    so the derivative of D_des is zero between allocation updates and undefined at them.
    ``attitude_integral`` (n, 3) is e_RI of eq. 34, advanced here by forward Euler.
    """
    inertia = (p.quad_inertia_kgm2[0], p.quad_inertia_kgm2[1], p.quad_inertia_kgm2[2])
    ref = (gains.reference_x[0], gains.reference_x[1], gains.reference_x[2])
    lim = gains.integral_limit
    for i in range(p.load_attachment_m.shape[0]):
        b = quad_base(i)
        attitude = quat_to_matrix(quat(x, b + QUAT))
        omega = vec3(x, b + OMEGA)
        allocated = (allocated_force[i, 0], allocated_force[i, 1], allocated_force[i, 2])
        force_des = desired_force(p, gains, allocated, v_des, a_des)
        thrust = dot(force_des, (attitude[0][2], attitude[1][2], attitude[2][2]))  # eq. 24-25
        e_r = attitude_error(attitude, desired_attitude(force_des, ref))
        for k in range(3):
            attitude_integral[i, k] = min(max(attitude_integral[i, k] + e_r[k] * dt_s, -lim), lim)
        e_ri = (attitude_integral[i, 0], attitude_integral[i, 1], attitude_integral[i, 2])
        moment = add(
            sub(scale(-gains.attitude_gain, e_r), scale(gains.rate_gain, omega)),  # eq. 31, 34
            add(scale(-gains.integral_gain, e_ri), cross(omega, mul(inertia, omega))),
        )
        rotor_speed_command(
            p.mixer_inverse, moment, max(thrust, 0.0), p.rotor_speed_max_radps, i, rotor_command
        )
