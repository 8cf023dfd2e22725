"""Hover trim: the equilibrium that starts every run (report §5).

Given the load pose (at rest) and the allocated cable forces, each quadrotor sits at the end of
its cable, stretched by |F_i| / K_s along F_i, with its body z axis along F_des (eq. 23, 26),
thrust |F_des|, and rotor speeds producing the moment that balances its cable offset (eq. 7).
"""

from __future__ import annotations

import numpy as np

from slcli.control.geometric import GeometricGains, desired_attitude
from slcli.control.reach import predicted_position
from slcli.model.params import PlantParams
from slcli.model.rotation import matrix_to_quaternion, quaternions_to_matrices
from slcli.model.state import LOAD_SIZE, POS, QUAD_SIZE, QUAT, ROTORS, VEL, state_size


def hover_trim(
    p: PlantParams,
    gains: GeometricGains,
    load_position_m: np.ndarray,
    load_quaternion_wxyz: np.ndarray,
    cable_forces_world_N: np.ndarray,
    model_offsets: bool = True,
    trim_integral: bool = True,
    velocity_mps: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(state x0, attitude-error integral e_RI of every quadrotor) of the hover equilibrium.

    The integral is trimmed so that eq. 34 produces the cable-offset moment at zero attitude
    error; with K_RI = 0 or ``trim_integral`` false it starts at zero (as the report states) and
    an offset quadrotor starts with a small transient. ``model_offsets`` false places each
    quadrotor as if its cable were attached at its c.g. (no offset, no offset moment), as the
    report's allocation did: the real attachment point is then off the cable's trimmed end.
    ``velocity_mps``: the whole team translating at this constant velocity instead (the steady
    flight of §5.3): every body moves with it and each thrust also balances its drag A v (eq. 6).
    """
    n = p.n_quadrotors
    x = np.zeros(state_size(n))
    x[POS : POS + 3] = load_position_m
    x[QUAT : QUAT + 4] = load_quaternion_wxyz
    load_rot = quaternions_to_matrices(np.asarray(load_quaternion_wxyz, dtype=float))
    integral = np.zeros((n, 3))
    weight = np.array([0.0, 0.0, p.quad_mass_kg * p.gravity_mps2])
    velocity = np.zeros(3) if velocity_mps is None else np.asarray(velocity_mps, dtype=float)
    x[VEL : VEL + 3] = velocity
    offsets = p.quad_attachment_m if model_offsets else np.zeros_like(p.quad_attachment_m)
    for i in range(n):
        force, offset = cable_forces_world_N[i], offsets[i]
        force_des = force + weight + p.quad_drag_Nspm * velocity
        attitude = np.array(desired_attitude(tuple(force_des), tuple(gains.reference_x)))
        position, _, _ = predicted_position(
            tuple(load_position_m + load_rot @ p.load_attachment_m[i]),
            tuple(force),
            tuple(attitude @ offset),
            p.cable_length_m[i],
            p.cable_stiffness_Npm,
        )
        b = LOAD_SIZE + QUAD_SIZE * i
        x[b + POS : b + POS + 3] = position
        x[b + QUAT : b + QUAT + 4] = matrix_to_quaternion(attitude)
        x[b + VEL : b + VEL + 3] = velocity
        moment = np.cross(offset, attitude.T @ force)
        if gains.integral_gain > 0 and trim_integral:
            integral[i] = -moment / gains.integral_gain
        thrust = float(np.linalg.norm(force_des))
        speeds_sq = p.mixer_inverse @ np.concatenate([moment, [thrust]])
        x[b + ROTORS : b + ROTORS + 4] = np.sqrt(np.clip(speeds_sq, 0.0, None))
    return x, integral
