"""The run's terrain and margins, and the per-period "body below the terrain" check."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from slcli.control.clearance import ClearanceRows
from slcli.model.frames import box_offsets
from slcli.model.rotation import quat_to_matrix
from slcli.model.state import LOAD_SIZE, POS, QUAD_SIZE, QUAT
from slcli.scenario.terrain.surfaces import Terrain

FloatArray = NDArray[np.float64]


@dataclass
class TerrainSetup:
    """A run's terrain and its clearance margins (built from the ``terrain`` config node)."""

    surface: Terrain
    quad_margin_m: float
    load_margin_m: float
    binding_tolerance_m: float
    load_size_m: FloatArray

    def clearance_rows(
        self, load_position_m: FloatArray, load_rotation: FloatArray, n: int
    ) -> ClearanceRows:
        return ClearanceRows(
            self.surface,
            np.asarray(load_position_m, dtype=float),
            np.asarray(load_rotation, dtype=float),
            self.quad_margin_m,
            self.binding_tolerance_m,
            n,
        )

    def __post_init__(self) -> None:
        self._half_box = box_offsets(self.load_size_m)  # (8, 3)

    def violation(self, x: FloatArray, n: int) -> str:
        """'' or which body is below the terrain (load: its lowest box corner; quadrotor: c.g.)."""
        points = np.empty((8 + n, 3))
        _body_points(x, self._half_box, n, points)
        clearance = points[:, 2] - self.surface.height(points[:, 0], points[:, 1])
        if clearance[:8].min() < 0.0:
            return f"load below the terrain (clearance {clearance[:8].min():.3g} m)"
        if clearance[8:].min() < 0.0:
            i = int(np.argmin(clearance[8:]))
            return f"quadrotor {i} below the terrain (clearance {clearance[8 + i]:.3g} m)"
        return ""


@njit(cache=True)
def _body_points(x: np.ndarray, half_box: np.ndarray, n: int, out: np.ndarray) -> None:
    """The load's 8 box corners, then the n quadrotor c.g. positions (world) from state x."""
    w, qx, qy, qz = x[QUAT], x[QUAT + 1], x[QUAT + 2], x[QUAT + 3]
    norm = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
    r = quat_to_matrix((w / norm, qx / norm, qy / norm, qz / norm))
    for k in range(8):
        for a in range(3):
            s = x[POS + a]
            for b in range(3):
                s += r[a][b] * half_box[k, b]
            out[k, a] = s
    for i in range(n):
        base = LOAD_SIZE + QUAD_SIZE * i + POS
        for a in range(3):
            out[8 + i, a] = x[base + a]
