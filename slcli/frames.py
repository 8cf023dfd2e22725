"""Compiled frame helpers for the once-per-period controller work (load controller, allocation).

The driver calls these every allocation period; as single compiled calls they replace a few
dozen small numpy operations (each ~1 us of overhead) with one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from slcli.model.rotation import matTvec, matvec, quat_to_matrix
from slcli.model.state import QUAT, quad_base, quat


@njit(cache=True)
def _to_array(m: tuple) -> np.ndarray:
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = m[i][j]
    return out


@njit(cache=True)
def load_frame(x: np.ndarray, quad_attachment_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R_L, o): the load's rotation matrix and each cable's quadrotor offset in the load frame,
    o_i = R_L^T R_q,i R_q-offset_i (the allocation's prediction of eq. 22 subtracts it)."""
    load_rot = quat_to_matrix(quat(x, QUAT))
    n = quad_attachment_m.shape[0]
    offsets = np.empty((n, 3))
    for i in range(n):
        quad_rot = quat_to_matrix(quat(x, quad_base(i) + QUAT))
        r = (quad_attachment_m[i, 0], quad_attachment_m[i, 1], quad_attachment_m[i, 2])
        o = matTvec(load_rot, matvec(quad_rot, r))
        offsets[i, 0], offsets[i, 1], offsets[i, 2] = o[0], o[1], o[2]
    return _to_array(load_rot), offsets


@njit(cache=True)
def rotation_log(m: np.ndarray) -> np.ndarray:
    """Log map of SO(3): the rotation vector (axis * angle) of a rotation matrix."""
    cos_angle = min(max((m[0, 0] + m[1, 1] + m[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    angle = math.acos(cos_angle)
    sin_angle = math.sin(angle)
    factor = 0.5 if sin_angle < 1e-9 else angle / (2.0 * sin_angle)
    out = np.empty(3)
    out[0] = factor * (m[2, 1] - m[1, 2])
    out[1] = factor * (m[0, 2] - m[2, 0])
    out[2] = factor * (m[1, 0] - m[0, 1])
    return out
