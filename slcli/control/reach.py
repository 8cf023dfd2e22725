"""The predicted quadrotor position P_i of the allocation (report §3.2, constraints of eq. 22).

Quadrotor i flies at the end of its cable, stretched by |F_i| / K_s along the allocated force:

    P_i = b_i + (l_i + |F_i| / K_s) F_i / |F_i| - o_i

with b_i the cable's load attachment point and o_i the quadrotor's cable offset (R_q,i, rotated),
both in the frame of F_i. The allocation rows use it in the load body frame (b_i = rho_i), the
terrain clearance rows map that body-frame point into the world (x_L + R_L P_i), and the hover
trim places each quadrotor with it in the world frame (b_i = x_L + R_L rho_i). One compiled
inline function serves all three, so they cannot drift apart; :func:`predicted_positions_into`
applies it to a whole team (the allocation and clearance rows).
"""

from __future__ import annotations

import math

import numpy as np

from slcli.model.rotation import Vec3, inline_jit


@inline_jit
def predicted_position(
    base: Vec3, force: Vec3, offset: Vec3, cable_length_m: float, stiffness_Npm: float
) -> tuple[Vec3, Vec3, float]:
    """(P_i, unit force F_i / |F_i|, |F_i|) for one cable; |F_i| is floored at 1e-9 N."""
    magnitude = max(
        math.sqrt(force[0] * force[0] + force[1] * force[1] + force[2] * force[2]), 1e-9
    )
    unit = (force[0] / magnitude, force[1] / magnitude, force[2] / magnitude)
    reach = cable_length_m + magnitude / stiffness_Npm
    position = (
        base[0] + reach * unit[0] - offset[0],
        base[1] + reach * unit[1] - offset[1],
        base[2] + reach * unit[2] - offset[2],
    )
    return position, unit, magnitude


@inline_jit
def predicted_positions_into(
    forces: np.ndarray,
    base: np.ndarray,
    offsets: np.ndarray,
    cable_length_m: np.ndarray,
    stiffness_Npm: float,
    positions: np.ndarray,
    unit: np.ndarray,
    magnitude: np.ndarray,
) -> None:
    """:func:`predicted_position` of every cable i: flat forces (3n,), attachment points
    ``base`` and offsets (n, 3) -> P_i into ``positions`` (n, 3), F_i / |F_i| into ``unit``
    (n, 3) and |F_i| into ``magnitude`` (n,)."""
    for i in range(base.shape[0]):
        position, direction, mag = predicted_position(
            (base[i, 0], base[i, 1], base[i, 2]),
            (forces[3 * i], forces[3 * i + 1], forces[3 * i + 2]),
            (offsets[i, 0], offsets[i, 1], offsets[i, 2]),
            cable_length_m[i],
            stiffness_Npm,
        )
        magnitude[i] = mag
        for a in range(3):
            unit[i, a] = direction[a]
            positions[i, a] = position[a]
