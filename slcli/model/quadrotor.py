"""Quadrotor airframe: rotor mixing (eq. 4, X configuration of Fig. 1) and rigid-body dynamics
with the cable force as an external load (eq. 6, 7) and first-order motors (eq. 5)."""

from __future__ import annotations

import math

import numpy as np

from slcli.model.rotation import (
    Mat3,
    Vec3,
    add,
    cross,
    inline_jit,
    matTvec,
    matvec,
    mul,
    scale,
    sub,
)


def motor_coefficients(lift_constant: float, drag_constant: float, arm_m: float) -> np.ndarray:
    """The report's matrix M_C (eq. 4): row vector {tau, T} M_C = {omega_1^2 ... omega_4^2}.

    Rotors of the X configuration: 1 front-left (+x, +y), 2 front-right (+x, -y),
    3 rear-right (-x, -y), 4 rear-left (-x, +y); rotors 2 and 4 give positive yaw drag torque.
    """
    a = 1.0 / (4.0 * lift_constant * arm_m * math.cos(math.radians(45.0)))
    b = 1.0 / (4.0 * drag_constant)
    k = 1.0 / (4.0 * lift_constant)
    return np.array(
        [
            [a, -a, -a, a],
            [-a, -a, a, a],
            [-b, b, -b, b],
            [k, k, k, k],
        ]
    )


def mixer_matrices(
    lift_constant: float, drag_constant: float, arm_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(mixer, mixer_inverse): (tau, T) = mixer @ omega^2, omega^2 = mixer_inverse @ (tau, T).

    With column vectors eq. 4 reads omega^2 = M_C^T (tau, T), so mixer_inverse = M_C^T.
    """
    mixer_inverse = motor_coefficients(lift_constant, drag_constant, arm_m).T
    return np.linalg.inv(mixer_inverse), mixer_inverse


@inline_jit
def rotor_wrench(
    mixer: np.ndarray, w1: float, w2: float, w3: float, w4: float
) -> tuple[float, float, float, float]:
    """(tau_phi, tau_theta, tau_psi, T) of rotor speeds, eq. 4."""
    return degraded_rotor_wrench(mixer, (w1, w2, w3, w4), (1.0, 1.0, 1.0, 1.0))


@inline_jit
def degraded_rotor_wrench(
    mixer: np.ndarray,
    speeds: tuple[float, float, float, float],
    efficiency: tuple[float, float, float, float],
) -> tuple[float, float, float, float]:
    """Eq. 4 with rotor j's lift constant k scaled by ``efficiency[j]`` (a damaged rotor, fault
    kind ``motor_degradation``): the roll, pitch and thrust rows scale, the yaw row (drag
    constant b) does not."""
    w1, w2, w3, w4 = speeds
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    l1, l2, l3, l4 = s1 * efficiency[0], s2 * efficiency[1], s3 * efficiency[2], s4 * efficiency[3]
    return (
        mixer[0, 0] * l1 + mixer[0, 1] * l2 + mixer[0, 2] * l3 + mixer[0, 3] * l4,
        mixer[1, 0] * l1 + mixer[1, 1] * l2 + mixer[1, 2] * l3 + mixer[1, 3] * l4,
        mixer[2, 0] * s1 + mixer[2, 1] * s2 + mixer[2, 2] * s3 + mixer[2, 3] * s4,
        mixer[3, 0] * l1 + mixer[3, 1] * l2 + mixer[3, 2] * l3 + mixer[3, 3] * l4,
    )


@inline_jit
def rotor_speed_command(
    mixer_inverse: np.ndarray,
    moment: Vec3,
    thrust_N: float,
    speed_max: float,
    i: int,
    out: np.ndarray,
) -> None:
    """Eq. 4 inverted: rotor speeds for a commanded (moment, thrust), clipped to [0, speed_max]."""
    for j in range(4):
        w2 = (
            mixer_inverse[j, 0] * moment[0]
            + mixer_inverse[j, 1] * moment[1]
            + mixer_inverse[j, 2] * moment[2]
            + mixer_inverse[j, 3] * thrust_N
        )
        out[i, j] = math.sqrt(min(max(w2, 0.0), speed_max * speed_max))


@inline_jit
def quad_accelerations(
    gravity: float,
    mass: float,
    inertia: Vec3,
    drag: Vec3,
    attitude: Mat3,
    airspeed: Vec3,
    omega: Vec3,
    thrust_N: float,
    moment: Vec3,
    cable_force_on_load: Vec3,
    attachment: Vec3,
) -> tuple[Vec3, Vec3]:
    """Eq. 6 (world translational acceleration) and eq. 7 (body angular acceleration).

    ``cable_force_on_load`` is F_i of the report (world frame); the quadrotor feels -F_i at R_q.
    ``airspeed`` is the velocity relative to the air, v - wind (the report's v in still air).
    """
    thrust_world = scale(thrust_N, (attitude[0][2], attitude[1][2], attitude[2][2]))
    force = sub(sub(thrust_world, mul(drag, airspeed)), cable_force_on_load)
    accel = add(scale(1.0 / mass, force), (0.0, 0.0, -gravity))
    cable_body = matTvec(attitude, cable_force_on_load)
    gyro = cross(omega, mul(inertia, omega))
    torque = sub(sub(moment, gyro), cross(attachment, cable_body))
    alpha = (torque[0] / inertia[0], torque[1] / inertia[1], torque[2] / inertia[2])
    return accel, alpha


@inline_jit
def attachment_point(position: Vec3, attitude: Mat3, offset_body: Vec3) -> Vec3:
    """World position of a body-fixed point."""
    return add(position, matvec(attitude, offset_body))


@inline_jit
def attachment_velocity(velocity: Vec3, attitude: Mat3, omega: Vec3, offset_body: Vec3) -> Vec3:
    """World velocity of a body-fixed point: v + R (omega x r)."""
    return add(velocity, matvec(attitude, cross(omega, offset_body)))
