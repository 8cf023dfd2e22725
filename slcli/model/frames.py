"""Frames: the load frame of the controllers, the load box's corners and the cables' ends.

:func:`load_frame` and :func:`rotation_log` are compiled helpers for the once-per-period controller
work (load controller, allocation): as single compiled calls they replace a few dozen small numpy
operations (each ~1 us of overhead) with one. :func:`box_offsets` is the one definition of the
load box's (Table 2) corners; :func:`box_corners` places them in the world (figures, terrain
clearance) and :func:`cable_ends` the cables' attachment points (figures, Foxglove scene).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from slcli.model.rotation import matTvec, matvec, quat_to_matrix, rotate
from slcli.model.state import QUAT, quad_base, quat

FloatArray = NDArray[np.float64]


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


# The load box (Table 2: L x W x H), in the load body frame.
# Box corners are indexed 4*ix + 2*iy + iz with i* = 0 for the -half and 1 for the +half side.
BOX_SIGNS = np.array(
    [[sx, sy, sz] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0) for sz in (-1.0, 1.0)]
)
BOX_EDGES: tuple[tuple[int, int], ...] = tuple(
    (i, i | bit) for bit in (4, 2, 1) for i in range(8) if not i & bit
)
"""The 12 edges of the box as corner index pairs; the first 4 run along the body x axis."""
BOX_FACES: tuple[tuple[int, int, int, int], ...] = (
    (0, 1, 3, 2),  # -x
    (4, 5, 7, 6),  # +x
    (0, 1, 5, 4),  # -y
    (2, 3, 7, 6),  # +y
    (0, 2, 6, 4),  # -z
    (1, 3, 7, 5),  # +z
)


def box_offsets(size_m: ArrayLike) -> FloatArray:
    """Body-frame offsets (8, 3) of the corners of a box of edge lengths ``size_m`` from its
    centre: corner ``k`` at ``BOX_SIGNS[k] * size_m / 2`` (index 4*ix + 2*iy + iz)."""
    return np.asarray(0.5 * BOX_SIGNS * np.asarray(size_m, dtype=float), dtype=float)


def box_corners(position_m: ArrayLike, q_wxyz: ArrayLike, size_m: ArrayLike) -> FloatArray:
    """World-frame corners (..., 8, 3) of a box of edge lengths ``size_m`` at the given pose.

    ``position_m`` (..., 3) is the box centre, ``q_wxyz`` (..., 4) its body -> world attitude;
    the corners are :func:`box_offsets` rotated by it.
    """
    return np.asarray(position_m, dtype=float)[..., None, :] + rotate(q_wxyz, box_offsets(size_m))


def cable_ends(
    load_position_m: ArrayLike,
    load_q_wxyz: ArrayLike,
    quad_position_m: ArrayLike,
    quad_q_wxyz: ArrayLike,
    load_attachment_m: ArrayLike,
    quad_attachment_m: ArrayLike,
) -> FloatArray:
    """World-frame ends (..., n, 2, 3) of the n cables: the load attachment p_L + R_L rho_i, then
    the quadrotor attachment p_q,i + R_q,i r_i (eq. 10-11 geometry, offsets as in eq. 37).

    Load pose (..., 3) and (..., 4), quadrotor poses (..., n, 3) and (..., n, 4), attachment
    points (n, 3) in the load and quadrotor body frames.
    """
    load_end = np.asarray(load_position_m, dtype=float)[..., None, :] + rotate(
        load_q_wxyz, load_attachment_m
    )
    offsets = rotate(quad_q_wxyz, np.asarray(quad_attachment_m, dtype=float)[:, None, :])
    quad_end = np.asarray(quad_position_m, dtype=float) + offsets[..., 0, :]
    return np.stack([load_end, quad_end], axis=-2)
