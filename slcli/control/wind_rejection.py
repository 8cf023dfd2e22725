"""A load controller that flies in a wind it is not told about (docs/wind.md §3-4).

The report's design feeds drag forward on the *ground* velocity (eq. 16, 23), so in wind each
quadrotor's drag A w ends in its cable and the load feels (A_l + n A) w through a proportional
attitude loop and a slow position integral. :class:`DisturbanceRejectingLqr` is the LQR of
eq. 12-16 plus a :class:`~slcli.control.disturbance_observer.DisturbanceObserver` updated once
per allocation period from the measured state, whose estimate enters

* the load wrench: F_CG - d_l (world) and M - tau_l (load body frame), d_l and tau_l the force
  and moment on the load that the allocated cable forces, gravity and the ground-speed drag do
  not explain;
* each quadrotor's force command: the kernel receives F_i - d_i as the held force, so eq. 23's
  F_des = F_i + A v_des + m g e_z + m a_des - d_i and the cable carries the allocated F_i, which
  also keeps the allocation's predicted positions (eq. 22, along F_i) where the quadrotors are.

Every row takes the cable forces computed from the state (eq. 10-11), not the allocated ones.
With the allocated forces a quadrotor's residual would be its own estimate (any split of the
team's drag between quadrotor and load rows a fixed point), and the load's rows would read the
cables' lag behind the allocation (the quadrotors swinging to a new cable direction) as an
external force and feed it back into the wrench: measured at 2 m/s in hover, d_l grew to 3 N
against the A_l w = 0.6 N of the wind, and the allocation relaxed its cone rows within 1 s.
With the cable forces the rows read A_l w, 0 and A w in a steady wind.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, ClassVar

import numpy as np

from slcli.control.disturbance_observer import DisturbanceObserver, DisturbanceObserverState
from slcli.control.interfaces import Capability, LoadState, ReferencePreview
from slcli.control.lqr import LqrLoadController
from slcli.model.dynamics import cable_state
from slcli.model.params import PlantParams
from slcli.model.rotation import quaternions_to_matrices
from slcli.model.state import LOAD_SIZE, OMEGA, QUAD_SIZE, QUAT, ROTORS, VEL
from slcli.rules import POSITIVE

LOAD_FORCE, LOAD_MOMENT, FIRST_QUAD = 0, 1, 2  # the observer's rows


@dataclass
class DisturbanceRejectingLqr(LqrLoadController):
    """The LQR wrench of eq. 12-16 with the external force and moment on every body estimated
    (first-order observer, time constant ``observer_time_constant_s``) and rejected in the load
    wrench (``reject_load``) and in the quadrotors' force commands (``reject_quadrotors``).

    Declares :data:`Capability.DISTURBANCE_ESTIMATE`: the loop calls :meth:`observe` with the
    state at the start of every allocation period after the first and holds
    :meth:`held_forces` in the kernel. Its state (:meth:`get_state`) is the position-error
    integral, then the observer's estimate and last velocity, (2 + n) x 3 each, row order
    load force, load moment, quadrotor 0 ... n-1 (NaN velocities before the first sample).
    """

    capabilities: ClassVar[frozenset[Capability]] = frozenset(
        {Capability.LINEAR_GAIN, Capability.INTEGRAL_STATE, Capability.DISTURBANCE_ESTIMATE}
    )

    observer_time_constant_s: Annotated[float, POSITIVE] = 0.5
    reject_load: bool = True
    reject_quadrotors: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        self._plant: PlantParams | None = None
        self._observer: DisturbanceObserver | None = None
        self._pending: DisturbanceObserverState | None = None  # set before the first sample

    def reset(self, plant: PlantParams) -> None:
        super().reset(plant)
        self._plant = plant
        self._observer = None  # built at the first observe, when the period is known
        self._pending = None

    def observer(self, dt_s: float) -> DisturbanceObserver:
        """The observer for sample period ``dt_s`` (made at the first call after reset)."""
        if self._observer is None:
            p = self.plant
            n = p.n_quadrotors
            inertia = np.empty((2 + n, 3))
            inertia[LOAD_FORCE] = p.load_mass_kg
            inertia[LOAD_MOMENT] = p.load_inertia_kgm2
            inertia[FIRST_QUAD:] = p.quad_mass_kg
            self._observer = DisturbanceObserver(inertia, self.observer_time_constant_s, dt_s)
            if self._pending is not None:
                self._observer.state, self._pending = self._pending, None
        return self._observer

    @property
    def plant(self) -> PlantParams:
        if self._plant is None:
            raise RuntimeError("DisturbanceRejectingLqr: reset(plant) before use")
        return self._plant

    @property
    def estimate(self) -> np.ndarray:
        """d (2 + n, 3): load force [N] (world), load moment [N m] (body), quadrotor forces [N]
        (world); zeros before the first period."""
        if self._observer is not None:
            return self._observer.estimate
        if self._pending is not None:
            return self._pending.estimate.copy()
        return np.zeros((2 + self.plant.n_quadrotors, 3))

    def observe(self, x: np.ndarray, dt_s: float) -> None:
        """One observer sample at state ``x``, ``dt_s`` after the previous one."""
        velocity, known = known_forces(self.plant, x)
        self.observer(dt_s).update(velocity, known)

    def held_forces(self, forces_world_N: np.ndarray) -> np.ndarray:
        """The force each quadrotor's eq. 23 receives: F_i - d_i (a fresh (n, 3) array)."""
        if not self.reject_quadrotors:
            return np.array(forces_world_N)  # the kernel overwrites a held quadrotor's row
        return np.ascontiguousarray(forces_world_N - self.estimate[FIRST_QUAD:])

    def wrench(self, state: LoadState, preview: ReferencePreview, dt_s: float) -> np.ndarray:
        wrench = super().wrench(state, preview, dt_s)
        if self.reject_load:
            d = self.estimate
            wrench[:3] -= d[LOAD_FORCE]
            wrench[3:] -= d[LOAD_MOMENT]
        return wrench

    def get_state(self) -> np.ndarray:
        """int e_p (3,), then the observer's estimate and last velocity, flat."""
        n_rows = 2 + self.plant.n_quadrotors if self._plant is not None else 0
        kept = self._observer.state if self._observer is not None else self._pending
        if kept is None:
            observer = np.concatenate([np.zeros(n_rows * 3), np.full(n_rows * 3, np.nan)])
        else:
            observer = np.concatenate([kept.estimate.ravel(), kept.last_velocity.ravel()])
        return np.concatenate([super().get_state(), observer])

    def set_state(self, value: np.ndarray) -> None:
        value = np.asarray(value, dtype=float)
        super().set_state(value[:3])
        if value.size == 3:
            return
        rows = (value.size - 3) // 6
        estimate, velocity = value[3 : 3 + 3 * rows], value[3 + 3 * rows :]
        kept = DisturbanceObserverState(estimate.reshape(rows, 3), velocity.reshape(rows, 3))
        if self._observer is None:
            self._pending = kept
        else:
            self._observer.state = kept


def known_forces(p: PlantParams, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The observer's (velocity, known force) rows for state ``x`` with the design model ``p``,
    F_c,i the cable forces on the load from the state (eq. 10-11):

    * load force: sum F_c,i - m_l g e_z - A_l v_l (eq. 8 with w = 0), with v_l;
    * load moment: sum rho_i x R^T F_c,i - omega x I omega (eq. 9), with the body rate omega;
    * quadrotor i: T_i R_i e_3 - m g e_z - A v_i - F_c,i (eq. 6 with w = 0; T_i from the rotor
      speeds, eq. 4), with v_i.
    """
    n = p.n_quadrotors
    g = p.gravity_mps2
    velocity = np.empty((2 + n, 3))
    known = np.empty((2 + n, 3))
    cables = np.array([cable_state(x, p, i)[0] for i in range(n)])
    load_rot = quaternions_to_matrices(x[QUAT : QUAT + 4][None])[0]
    omega = x[OMEGA : OMEGA + 3]
    velocity[LOAD_FORCE] = x[VEL : VEL + 3]
    known[LOAD_FORCE] = cables.sum(axis=0) - p.load_drag_Nspm * velocity[LOAD_FORCE]
    known[LOAD_FORCE, 2] -= p.load_mass_kg * g
    velocity[LOAD_MOMENT] = omega
    known[LOAD_MOMENT] = np.cross(p.load_attachment_m, cables @ load_rot).sum(axis=0) - np.cross(
        omega, p.load_inertia_kgm2 * omega
    )
    bases = LOAD_SIZE + QUAD_SIZE * np.arange(n)
    quad_rot = quaternions_to_matrices(np.stack([x[b + QUAT : b + QUAT + 4] for b in bases]))
    for i, b in enumerate(bases):
        thrust = float(p.mixer[3] @ x[b + ROTORS : b + ROTORS + 4] ** 2)
        v = x[b + VEL : b + VEL + 3]
        velocity[FIRST_QUAD + i] = v
        known[FIRST_QUAD + i] = thrust * quad_rot[i][:, 2] - p.quad_drag_Nspm * v - cables[i]
        known[FIRST_QUAD + i, 2] -= p.quad_mass_kg * g
    return velocity, known
