"""Terrain clearance rows of the allocation: ``margin - (p_z - h(p_x, p_y)) <= 0``.

One row per quadrotor at the position p the allocation predicts for it (P_i of eq. 22's
constraints), linearised with the terrain gradient like the other non-convex rows of the SQP
(see :mod:`slcli.control.allocation`, ``ExtraRows``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from numpy.typing import NDArray

from slcli.control.reach import predicted_positions_into
from slcli.scenario.terrain.surfaces import Terrain, height_gradient

if TYPE_CHECKING:
    from slcli.control.allocation import AllocationGeometry

FloatArray = NDArray[np.float64]


@njit(cache=True)
def _predicted_world(
    forces: np.ndarray,
    rho: np.ndarray,
    offsets: np.ndarray,
    cable_length: np.ndarray,
    stiffness: float,
    load_position: np.ndarray,
    load_rotation: np.ndarray,
    world: np.ndarray,
    unit: np.ndarray,
    magnitude: np.ndarray,
) -> None:
    """p_i = x_L + R_L P_i (P_i of :func:`~slcli.control.reach.predicted_position` in the load
    frame), with unit F_i and |F_i|."""
    predicted_positions_into(forces, rho, offsets, cable_length, stiffness, world, unit, magnitude)
    for i in range(rho.shape[0]):
        body = (world[i, 0], world[i, 1], world[i, 2])
        for a in range(3):
            s = load_position[a]
            for b in range(3):
                s += load_rotation[a, b] * body[b]
            world[i, a] = s


@njit(cache=True)
def _clearance_fill(
    world: np.ndarray,
    unit: np.ndarray,
    magnitude: np.ndarray,
    ground: np.ndarray,
    grad: np.ndarray,
    load_rotation: np.ndarray,
    cable_length: np.ndarray,
    stiffness: float,
    margin: float,
    values: np.ndarray,
    jacobian: np.ndarray,
) -> None:
    """Rows margin - (p_z - h) and their gradient -(R_L^T n)^T dP_i/dF_i, n = (-h_x, -h_y, 1),
    dP_i/dF_i = l (I - u u^T) / |F| + I / K (block diagonal: row i touches F_i only)."""
    jacobian[:, :] = 0.0
    for i in range(world.shape[0]):
        values[i] = margin - (world[i, 2] - ground[i])
        nb = np.empty(3)
        for b in range(3):
            nb[b] = (
                -grad[i, 0] * load_rotation[0, b]
                - grad[i, 1] * load_rotation[1, b]
                + load_rotation[2, b]
            )
        along = nb[0] * unit[i, 0] + nb[1] * unit[i, 1] + nb[2] * unit[i, 2]
        for b in range(3):
            d = cable_length[i] * (nb[b] - along * unit[i, b]) / magnitude[i] + nb[b] / stiffness
            jacobian[i, 3 * i + b] = -d


@dataclass
class ClearanceRows:
    """Allocation rows ``margin - (p_z - h(p_x, p_y)) <= 0``, one per quadrotor (``ExtraRows``).

    p = x_L + R_L P(F) is the quadrotor position the allocation predicts (P of
    :mod:`slcli.control.allocation`, load body frame) with the load pose at the allocation time.
    The row's gradient is -(n^T R_L) dP_i/dF_i with n = (-h_x, -h_y, 1) at p: the terrain is
    linearised about the current iterate like the other non-convex rows of the SQP.
    """

    surface: Terrain
    load_position_m: FloatArray  # (3,) world
    load_rotation: FloatArray  # (3, 3) body -> world
    margin_m: float
    tolerance_m: float
    n_rows: int

    def __post_init__(self) -> None:
        self._world = np.empty((self.n_rows, 3))
        self._unit = np.empty((self.n_rows, 3))
        self._magnitude = np.empty(self.n_rows)

    def positions(
        self, forces: FloatArray, offsets: FloatArray, geometry: AllocationGeometry
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(predicted world positions (n, 3), unit cable directions (n, 3), |F_i| (n,))."""
        _predicted_world(
            forces, geometry.load_attachment_m, offsets, geometry.cable_length_m,
            geometry.cable_stiffness_Npm, self.load_position_m, self.load_rotation,
            self._world, self._unit, self._magnitude,
        )  # fmt: skip
        return self._world, self._unit, self._magnitude

    def evaluate(
        self,
        forces: FloatArray,
        offsets: FloatArray,
        geometry: AllocationGeometry,
        values: FloatArray,
        jacobian: FloatArray,
    ) -> None:
        world, unit, magnitude = self.positions(forces, offsets, geometry)
        ground, grad = height_gradient(self.surface, world[:, 0], world[:, 1])
        _clearance_fill(
            world, unit, magnitude, np.asarray(ground, dtype=float),
            np.ascontiguousarray(grad, dtype=float), self.load_rotation, geometry.cable_length_m,
            geometry.cable_stiffness_Npm, self.margin_m, values, jacobian,
        )  # fmt: skip

    def active(self, values: FloatArray) -> int:
        """How many rows bind (within ``tolerance_m`` of the margin) at ``values``."""
        return int(np.sum(values > -self.tolerance_m))
