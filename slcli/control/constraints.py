"""The eq. 22 constraint rows of the allocation, h(F) <= 0, and their Jacobians (report §3.2).

At F = F_LN + N c (eq. 21): separation of the predicted quadrotor positions P_i
(:func:`slcli.control.reach.predicted_position`) for every pair, no crossing of each pair's
attachment order, taut cables, the force limit and the cone polygon (see
:mod:`slcli.control.allocation`). :func:`constraint_rows` computes them, dh/dF and dh/dc in one
compiled call, once or more per SQP iteration of every allocation period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from slcli.control.reach import predicted_positions_into


@dataclass(frozen=True)
class ConstraintLimits:
    safety_distance_m: float
    min_tension_N: float
    max_force_N: float
    cone_normals: np.ndarray  # (m, 3): rows a with a . F <= 0 inside the cone polygon


def cone_polygon(max_angle_deg: float, faces: int) -> np.ndarray:
    """Faces of a regular polygon inscribed in the cone of half-angle alpha about +z."""
    angles = 2 * np.pi * (np.arange(faces) + 0.5) / faces
    slope = math.tan(math.radians(max_angle_deg)) * math.cos(math.pi / faces)
    return np.stack([np.cos(angles), np.sin(angles), np.full(faces, -slope)], axis=1)


def constraint_count(n: int, faces: int) -> int:
    pairs = n * (n - 1) // 2
    return 2 * pairs + 2 * n + faces * n


@njit(cache=True)
def constraint_rows(
    f_ln: np.ndarray,
    c: np.ndarray,
    null_basis: np.ndarray,
    rho: np.ndarray,
    offsets: np.ndarray,
    cable_length: np.ndarray,
    stiffness: float,
    pairs: np.ndarray,
    order_directions: np.ndarray,
    safety_distance: float,
    min_tension: float,
    max_force: float,
    cone_normals: np.ndarray,
    values: np.ndarray,
    jacobian: np.ndarray,
    nullspace_jacobian: np.ndarray,
) -> float:
    """h(F) <= 0 at F = F_LN + N c (eq. 21, flat (3n,)) into ``values``, dh/dF into ``jacobian``
    and dh/dc = dh/dF N into ``nullspace_jacobian``; returns max h (NaN if anything is not finite).

    Row order: separation (pairs), no crossing (pairs), taut (n), force limit (n), cone (n x m).
    """
    n = rho.shape[0]
    forces = f_ln.copy()
    for r in range(forces.size):
        for k in range(c.size):
            forces[r] += null_basis[r, k] * c[k]
    positions = np.empty((n, 3))
    reach_jac = np.empty((n, 3, 3))  # dP_i/dF_i = l (I - f f^T) / |F| + I / K
    unit = np.empty((n, 3))
    magnitude = np.empty(n)
    predicted_positions_into(
        forces, rho, offsets, cable_length, stiffness, positions, unit, magnitude
    )
    for i in range(n):
        mag = magnitude[i]
        for a in range(3):
            for b in range(3):
                eye = 1.0 if a == b else 0.0
                reach_jac[i, a, b] = cable_length[i] * (eye - unit[i, a] * unit[i, b]) / mag + (
                    eye / stiffness
                )
    jacobian[:, :] = 0.0
    row = 0
    n_pairs = pairs.shape[0]
    for k in range(n_pairs):  # separation: d_s - |P_i - P_j| <= 0
        i, j = pairs[k, 0], pairs[k, 1]
        d = positions[i] - positions[j]
        dist = max(math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), 1e-9)
        values[row] = safety_distance - dist
        for b in range(3):
            s = 0.0
            for a in range(3):
                s += d[a] / dist * reach_jac[i, a, b]
            jacobian[row, 3 * i + b] = -s
            s = 0.0
            for a in range(3):
                s += d[a] / dist * reach_jac[j, a, b]
            jacobian[row, 3 * j + b] = s
        row += 1
    for k in range(n_pairs):  # no crossing: -e_ij . (P_i - P_j) <= 0
        i, j = pairs[k, 0], pairs[k, 1]
        e = order_directions[k]
        if e[0] == 0.0 and e[1] == 0.0:
            values[row] = -1.0  # attachment points above each other: no order to keep
        else:
            values[row] = -(e[0] * (positions[i, 0] - positions[j, 0])) - e[1] * (
                positions[i, 1] - positions[j, 1]
            )
            for b in range(3):
                s_i = e[0] * reach_jac[i, 0, b] + e[1] * reach_jac[i, 1, b]
                s_j = e[0] * reach_jac[j, 0, b] + e[1] * reach_jac[j, 1, b]
                jacobian[row, 3 * i + b] = -s_i
                jacobian[row, 3 * j + b] = s_j
        row += 1
    for i in range(n):  # taut: T_min - |F_i| <= 0
        values[row] = min_tension - magnitude[i]
        for b in range(3):
            jacobian[row, 3 * i + b] = -unit[i, b]
        row += 1
    for i in range(n):  # force limit: |F_i| - F_max <= 0
        values[row] = magnitude[i] - max_force
        for b in range(3):
            jacobian[row, 3 * i + b] = unit[i, b]
        row += 1
    for i in range(n):  # cone polygon: a . F_i <= 0
        for m in range(cone_normals.shape[0]):
            s = 0.0
            for b in range(3):
                s += cone_normals[m, b] * forces[3 * i + b]
                jacobian[row, 3 * i + b] = cone_normals[m, b]
            values[row] = s
            row += 1
    worst = -math.inf
    finite = True
    for row in range(values.size):
        worst = max(worst, values[row])
        finite &= math.isfinite(values[row])
        for k in range(c.size):
            s = 0.0
            for col in range(forces.size):
                s += jacobian[row, col] * null_basis[col, k]
            nullspace_jacobian[row, k] = s
            finite &= math.isfinite(s)
    return worst if finite else math.nan
