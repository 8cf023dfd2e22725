"""Disturbance observer: the external force (or moment) on a body that the model does not know,
such as the drag of an unknown wind, estimated from its measured velocity and the known forces.

For a body with inertia M (mass, or principal moments of inertia) the model is

    M (v_{k+1} - v_k) / T = u_k + d,

u_k the known force over the step (cables, thrust, gravity, drag on the ground velocity as in
eq. 1, 8 of the report with w = 0) and d the unknown external force (A (w - v) + A v = A w for a
steady wind w: the drag on the airspeed minus the drag the model already has). The observer
low-passes the residual with time constant tau,

    d_{k+1} = d_k + alpha (M (v_{k+1} - v_k) / T - u_k - d_k),   alpha = 1 - exp(-T / tau),

so for a constant d its error decays exactly as exp(-k T / tau). It holds one row per body
(the load, each quadrotor), each row a 3-vector (force, or moment in the body frame with the
gyroscopic term in u). Its whole memory is (estimate, last velocity): :attr:`state` reads and
sets it (the closed-loop analysis, a restart).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class DisturbanceObserverState:
    estimate: np.ndarray  # (bodies, 3) the external force estimate d [N or N m]
    last_velocity: np.ndarray  # (bodies, 3) v_k [m/s or rad/s]; NaN before the first sample


@dataclass
class DisturbanceObserver:
    """First-order discrete disturbance observer for several bodies (rows)."""

    inertia: np.ndarray  # (bodies, 3) or (bodies, 1): mass [kg] or principal moments [kg m^2]
    time_constant_s: float
    dt_s: float  # the sample period T at which :meth:`update` is called
    _state: DisturbanceObserverState = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (self.time_constant_s > 0 and self.dt_s > 0):
            raise ValueError("time_constant_s and dt_s must be > 0")
        self.inertia = np.asarray(self.inertia, dtype=float)
        if self.inertia.ndim == 1:
            self.inertia = self.inertia[:, None]
        self.gain = 1.0 - math.exp(-self.dt_s / self.time_constant_s)
        bodies = self.inertia.shape[0]
        self._state = DisturbanceObserverState(np.zeros((bodies, 3)), np.full((bodies, 3), np.nan))

    @property
    def state(self) -> DisturbanceObserverState:
        """A copy of the observer's memory."""
        return DisturbanceObserverState(
            self._state.estimate.copy(), self._state.last_velocity.copy()
        )

    @state.setter
    def state(self, value: DisturbanceObserverState) -> None:
        self._state = DisturbanceObserverState(
            np.array(value.estimate, dtype=float), np.array(value.last_velocity, dtype=float)
        )

    @property
    def estimate(self) -> np.ndarray:
        """d, (bodies, 3)."""
        return self._state.estimate.copy()

    def update(self, velocity: np.ndarray, known_force: np.ndarray) -> np.ndarray:
        """One sample: ``velocity`` v_{k+1} (bodies, 3) now, ``known_force`` u_k (bodies, 3) the
        model's force over the step that ended now. Returns the new estimate. The first call
        only records the velocity."""
        velocity = np.asarray(velocity, dtype=float)
        state = self._state
        if np.all(np.isfinite(state.last_velocity)):
            residual = self.inertia * (velocity - state.last_velocity) / self.dt_s - known_force
            state.estimate += self.gain * (residual - state.estimate)
        state.last_velocity = velocity.copy()
        return state.estimate.copy()


def wind_from_drag_force(external_force_N: np.ndarray, drag_Nspm: np.ndarray) -> np.ndarray:
    """The steady wind w that the external force d = A w of a body at drag A means."""
    return np.asarray(external_force_N, dtype=float) / np.asarray(drag_Nspm, dtype=float)


def steady_cable_force_N(
    load_mass_kg: float, gravity_mps2: float, load_external_N: np.ndarray
) -> np.ndarray:
    """The total cable force F_CG (world) that holds the load at rest once the estimate d_l of
    its external force has converged: m_l g e_z - d_l (eq. 15 with v = a = 0)."""
    force = -np.asarray(load_external_N, dtype=float)
    force[2] += load_mass_kg * gravity_mps2
    return force


def steady_quadrotor_force_N(
    allocated_N: np.ndarray, quad_mass_kg: float, gravity_mps2: float, quad_external_N: np.ndarray
) -> np.ndarray:
    """Eq. 23 at rest with the estimate d_i of each quadrotor's external force: the thrust vector
    F_i + m g e_z - d_i that keeps the cable force at the allocated F_i (rows: quadrotors)."""
    force = np.asarray(allocated_N, dtype=float) - np.asarray(quad_external_N, dtype=float)
    force[..., 2] += quad_mass_kg * gravity_mps2
    return force
