"""Hover trim: the equilibrium that starts every run (report §5).

Given the load pose (at rest) and the allocated cable forces, each quadrotor sits at the end of
its cable, stretched by |F_i| / K_s along F_i, with its body z axis along F_des (eq. 23, 26),
thrust |F_des|, and rotor speeds producing the moment that balances its cable offset (eq. 7).
"""

from __future__ import annotations

import numpy as np

from slcli.control.geometric import GeometricGains, desired_attitude
from slcli.model.params import PlantParams
from slcli.model.rotation import matrix_to_quaternion, quaternions_to_matrices
from slcli.model.state import LOAD_SIZE, POS, QUAD_SIZE, QUAT, ROTORS, state_size


def hover_trim(
    p: PlantParams,
    gains: GeometricGains,
    load_position_m: np.ndarray,
    load_quaternion_wxyz: np.ndarray,
    cable_forces_world_N: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(state x0, attitude-error integral e_RI of every quadrotor) of the hover equilibrium.

    The integral is trimmed so that eq. 34 produces the cable-offset moment at zero attitude
    error; with K_RI = 0 it stays zero and an offset quadrotor starts with a small transient.
    """
    n = p.n_quadrotors
    x = np.zeros(state_size(n))
    x[POS : POS + 3] = load_position_m
    x[QUAT : QUAT + 4] = load_quaternion_wxyz
    load_rot = quaternions_to_matrices(np.asarray(load_quaternion_wxyz, dtype=float))
    integral = np.zeros((n, 3))
    weight = np.array([0.0, 0.0, p.quad_mass_kg * p.gravity_mps2])
    for i in range(n):
        force = cable_forces_world_N[i]
        tension = float(np.linalg.norm(force))
        force_des = force + weight
        attitude = np.array(desired_attitude(tuple(force_des), tuple(gains.reference_x)))
        cable_end = (
            load_position_m
            + load_rot @ p.load_attachment_m[i]
            + (p.cable_length_m[i] + tension / p.cable_stiffness_Npm) * force / tension
        )
        b = LOAD_SIZE + QUAD_SIZE * i
        x[b + POS : b + POS + 3] = cable_end - attitude @ p.quad_attachment_m[i]
        x[b + QUAT : b + QUAT + 4] = matrix_to_quaternion(attitude)
        moment = np.cross(p.quad_attachment_m[i], attitude.T @ force)
        if gains.integral_gain > 0:
            integral[i] = -moment / gains.integral_gain
        thrust = float(np.linalg.norm(force_des))
        speeds_sq = p.mixer_inverse @ np.concatenate([moment, [thrust]])
        x[b + ROTORS : b + ROTORS + 4] = np.sqrt(np.clip(speeds_sq, 0.0, None))
    return x, integral
