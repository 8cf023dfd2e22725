"""A load controller that flies in a wind it is not told about (docs/wind.md §5).

The report's design feeds drag forward on the *ground* velocity (eq. 16, 23), so in wind each
quadrotor's drag A w ends in its cable and the load feels (A_l + n A) w through a proportional
attitude loop and a slow position integral. :class:`DisturbanceRejectingLqr` is the LQR of
eq. 12-16 plus a :class:`~slcli.control.disturbance_observer.DisturbanceObserver` of the whole
team's momentum, updated once per allocation period from the measured state. The external
force on the team d (what thrust, gravity and the ground-speed drag do not explain) is split
between the bodies by the drag model, as the drag of one wind w_hat = d / (A_l + n A) on each:

* the load wrench: F_CG - A_l w_hat (world);
* each quadrotor's force command: the kernel receives F_i - A w_hat as the held force, so
  eq. 23's F_des = F_i + A v_des + m g e_z + m a_des - A w_hat and the cable carries the
  allocated F_i, which also keeps the allocation's predicted positions (eq. 22, along F_i) where
  the quadrotors are.

Whatever the split, the cables then put W - d on the load (the quadrotors pass their share
on), so any external force on the team is rejected in sum; the split only decides which
cable carries it. The team's momentum leaves the cable forces out: they are internal, and a
model of them (rest length, stiffness) off by centimetres would read as newtons of disturbance
on each body (a cable 3 cm long at 100 N/m: 3 N). Mass and lift-constant errors read as
external force and are rejected with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, ClassVar

import numpy as np

from slcli.control.disturbance_observer import (
    DisturbanceObserver,
    DisturbanceObserverState,
    wind_from_drag_force,
)
from slcli.control.interfaces import Capability, LoadState, ReferencePreview
from slcli.control.lqr import LqrLoadController
from slcli.model.params import PlantParams
from slcli.model.rotation import quaternions_to_matrices
from slcli.model.state import LOAD_SIZE, QUAD_SIZE, QUAT, ROTORS, VEL
from slcli.rules import POSITIVE

LOAD_FORCE, FIRST_QUAD = 0, 1  # rows of :attr:`DisturbanceRejectingLqr.estimate`


@dataclass
class DisturbanceRejectingLqr(LqrLoadController):
    """The LQR wrench of eq. 12-16 with the external force on the team estimated (first-order
    observer of its momentum, time constant ``observer_time_constant_s``), split by the drag
    model and rejected in the load wrench (``reject_load``) and in the quadrotors' force
    commands (``reject_quadrotors``).

    Declares :data:`Capability.DISTURBANCE_ESTIMATE`: the loop calls :meth:`observe` with the
    state at the start of every allocation period after the first and holds
    :meth:`held_forces` in the kernel. Its state (:meth:`get_state`) is the position-error
    integral, then the observer's estimate and last momentum (3 each; NaN momentum before the
    first sample).
    """

    capabilities: ClassVar[frozenset[Capability]] = frozenset(
        {Capability.LINEAR_GAIN, Capability.INTEGRAL_STATE, Capability.DISTURBANCE_ESTIMATE}
    )

    observer_time_constant_s: Annotated[float, POSITIVE] = 0.2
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
            # one row, the team's momentum: unit inertia
            self._observer = DisturbanceObserver(np.ones(1), self.observer_time_constant_s, dt_s)
            if self._pending is not None:
                self._observer.state, self._pending = self._pending, None
        return self._observer

    @property
    def plant(self) -> PlantParams:
        if self._plant is None:
            raise RuntimeError("DisturbanceRejectingLqr: reset(plant) before use")
        return self._plant

    @property
    def team_force_N(self) -> np.ndarray:
        """d (3,) [N], world: the external force on the team; zeros before the first period."""
        if self._observer is not None:
            return self._observer.estimate[0]
        if self._pending is not None:
            return self._pending.estimate[0].copy()
        return np.zeros(3)

    @property
    def estimate(self) -> np.ndarray:
        """(1 + n, 3) [N], world: the load's share A_l w_hat, then each quadrotor's A w_hat."""
        p = self.plant
        wind = wind_from_drag_force(self.team_force_N, team_drag_Nspm(p))
        rows = np.empty((1 + p.n_quadrotors, 3))
        rows[LOAD_FORCE] = p.load_drag_Nspm * wind
        rows[FIRST_QUAD:] = p.quad_drag_Nspm * wind
        return rows

    def observe(self, x: np.ndarray, dt_s: float) -> None:
        """One observer sample at state ``x``, ``dt_s`` after the previous one."""
        momentum, known = team_momentum_and_force(self.plant, x)
        self.observer(dt_s).update(momentum[None], known[None])

    def held_forces(self, forces_world_N: np.ndarray) -> np.ndarray:
        """The force each quadrotor's eq. 23 receives: F_i - A w_hat (a fresh (n, 3) array)."""
        if not self.reject_quadrotors:
            return np.array(forces_world_N)  # the kernel overwrites a held quadrotor's row
        return np.ascontiguousarray(forces_world_N - self.estimate[FIRST_QUAD:])

    def wrench(self, state: LoadState, preview: ReferencePreview, dt_s: float) -> np.ndarray:
        wrench = super().wrench(state, preview, dt_s)
        if self.reject_load:
            wrench[:3] -= self.estimate[LOAD_FORCE]
        return wrench

    def get_state(self) -> np.ndarray:
        """int e_p (3,), then the observer's estimate (3,) and last momentum (3,)."""
        kept = self._observer.state if self._observer is not None else self._pending
        if kept is None:
            observer = np.concatenate([np.zeros(3), np.full(3, np.nan)])
        else:
            observer = np.concatenate([kept.estimate.ravel(), kept.last_velocity.ravel()])
        return np.concatenate([super().get_state(), observer])

    def set_state(self, value: np.ndarray) -> None:
        value = np.asarray(value, dtype=float)
        super().set_state(value[:3])
        if value.size == 3:
            return
        kept = DisturbanceObserverState(value[3:6].reshape(1, 3), value[6:9].reshape(1, 3))
        if self._observer is None:
            self._pending = kept
        else:
            self._observer.state = kept


def team_drag_Nspm(p: PlantParams) -> np.ndarray:
    """A_l + n A (3,): the drag of the whole team in one wind."""
    return np.asarray(p.load_drag_Nspm) + p.n_quadrotors * np.asarray(p.quad_drag_Nspm)


def team_momentum_and_force(p: PlantParams, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The team's momentum m_l v_l + sum m v_i and the model's external force on it at state
    ``x`` (eq. 6 and 8 summed, w = 0; the cable forces cancel): sum T_i R_i e_3 (T_i from the
    rotor speeds, eq. 4) - (m_l + n m) g e_z - A_l v_l - sum A v_i."""
    n = p.n_quadrotors
    load_velocity = x[VEL : VEL + 3]
    momentum = p.load_mass_kg * load_velocity
    force = -np.asarray(p.load_drag_Nspm) * load_velocity
    bases = LOAD_SIZE + QUAD_SIZE * np.arange(n)
    rotations = quaternions_to_matrices(np.stack([x[b + QUAT : b + QUAT + 4] for b in bases]))
    for i, b in enumerate(bases):
        v = x[b + VEL : b + VEL + 3]
        thrust = float(p.mixer[3] @ x[b + ROTORS : b + ROTORS + 4] ** 2)
        momentum = momentum + p.quad_mass_kg * v
        force = force + thrust * rotations[i][:, 2] - np.asarray(p.quad_drag_Nspm) * v
    force[2] -= (p.load_mass_kg + n * p.quad_mass_kg) * p.gravity_mps2
    return momentum, force
