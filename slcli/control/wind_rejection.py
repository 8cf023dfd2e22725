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

A second observer row estimates the external moment on the load (body frame) from its angular
momentum against the moment of the allocated forces, sum rho_i x R^T F_i (eq. 18-19), with the
gyroscopic term: what a c.g. off its design point, the quadrotors' different gusts in turbulence
and the cables' lag put on the load. The load wrench rejects it, M - tau_hat, which gives the
attitude loop of eq. 12-16 the integral action it lacks (a proportional attitude loop holds a
moment of 0.08 N m, a 2-cm c.g. offset, only at 10 degrees of error).

Whatever the split, the cables then put W - d on the load (the quadrotors pass their share
on), so any external force on the team is rejected in sum; the split only decides which
cable carries it. The team's momentum leaves the cable forces out: they are internal, and a
model of them (rest length, stiffness) off by centimetres would read as newtons of disturbance
on each body (a cable 3 cm long at 100 N/m: 3 N). Mass and lift-constant errors read as
external force and are rejected with it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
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
from slcli.model.rotation import quaternion_exp, quaternions_to_matrices
from slcli.model.state import LOAD_SIZE, OMEGA, POS, QUAD_SIZE, QUAT, ROTORS, VEL
from slcli.rules import NON_NEGATIVE, POSITIVE, Range
from slcli.scenario.trajectory import ReferencePoint

LOAD_FORCE, FIRST_QUAD = 0, 1  # rows of :attr:`DisturbanceRejectingLqr.estimate`


@dataclass
class DisturbanceRejectingLqr(LqrLoadController):
    """The LQR wrench of eq. 12-16 with the external force on the team estimated (first-order
    observer of its momentum, time constant ``observer_time_constant_s``), split by the drag
    model and rejected in the load wrench (``reject_load``) and in the quadrotors' force
    commands (``reject_quadrotors``).

    The load's external moment is estimated likewise (time constant
    ``moment_observer_time_constant_s``) and rejected in the wrench's moment rows
    (``reject_load_moment``). Each quadrotor's held force also gets
    :func:`cable_direction_correction` (gains ``cable_direction_gain_Npm``,
    ``cable_direction_damping_Nspm``; both 0: off).

    The attitude governor leans the reference towards the wrench's force F_CG when F_CG is
    more than beta = ``lean_limit_deg`` - ``lean_margin`` x (RMS attitude error over
    ``lean_spread_time_constant_s``) off the reference's z axis, by at most ``lean_max_deg``
    (:func:`leaned_reference`; ``lean_limit_deg`` 90: off). The tighter limit in turbulence
    leaves room for the attitude excursions that would push the cables out of the allocation's
    cone (eq. 22); in a steady wind the error is small and the load keeps its reference. The
    cap keeps a load that would follow every gust's F_CG from swinging.

    Declares :data:`Capability.DISTURBANCE_ESTIMATE`: the loop calls :meth:`observe` with the
    state at the start of every allocation period after the first and holds
    :meth:`held_forces` in the kernel. Its state (:meth:`get_state`) is the position-error
    integral, the force observer's estimate and last momentum, the moment observer's estimate
    and last body rate, and the known moment of the held forces (3 each; NaN before the first
    sample), then the governor's mean square attitude error.
    """

    capabilities: ClassVar[frozenset[Capability]] = frozenset(
        {Capability.LINEAR_GAIN, Capability.INTEGRAL_STATE, Capability.DISTURBANCE_ESTIMATE}
    )

    observer_time_constant_s: Annotated[float, POSITIVE] = 0.135
    moment_observer_time_constant_s: Annotated[float, POSITIVE] = 0.398
    reject_load: bool = True
    reject_load_moment: bool = True
    reject_quadrotors: bool = True
    cable_direction_gain_Npm: Annotated[float, NON_NEGATIVE] = 1.75
    cable_direction_damping_Nspm: Annotated[float, NON_NEGATIVE] = 1.37
    lean_limit_deg: Annotated[float, Range(0.0, 90.0)] = 35.0
    lean_margin: Annotated[float, NON_NEGATIVE] = 2.0
    lean_spread_time_constant_s: Annotated[float, POSITIVE] = 3.0
    lean_max_deg: Annotated[float, Range(0.0, 180.0)] = 20.0

    def __post_init__(self) -> None:
        super().__post_init__()
        self._plant: PlantParams | None = None
        self._observer: DisturbanceObserver | None = None
        self._pending: DisturbanceObserverState | None = None  # set before the first sample
        self._moment_observer: DisturbanceObserver | None = None
        self._moment_pending: DisturbanceObserverState | None = None
        self._rotation = np.full((3, 3), np.nan)  # body -> world at the last observe
        self._body_rate = np.full(3, np.nan)  # [rad/s] at the last observe
        self._known_moment = np.full(3, np.nan)  # [N m] body, of the forces held since then
        self._state: np.ndarray | None = None  # the state at the last observe
        self._attitude_spread_rad2 = 0.0  # mean square attitude error [rad^2], exponential window

    def reset(self, plant: PlantParams) -> None:
        super().reset(plant)
        self._plant = plant
        self._observer = None  # built at the first observe, when the period is known
        self._pending = None
        self._moment_observer = None
        self._moment_pending = None
        self._rotation = np.full((3, 3), np.nan)
        self._body_rate = np.full(3, np.nan)
        self._known_moment = np.full(3, np.nan)
        self._state = None  # a run starts with no spring: the last run's state is not this one's
        self._attitude_spread_rad2 = 0.0

    def observer(self, dt_s: float) -> DisturbanceObserver:
        """The observer for sample period ``dt_s`` (made at the first call after reset)."""
        if self._observer is None:
            # one row, the team's momentum: unit inertia
            self._observer = DisturbanceObserver(np.ones(1), self.observer_time_constant_s, dt_s)
            if self._pending is not None:
                self._observer.state, self._pending = self._pending, None
        return self._observer

    def moment_observer(self, dt_s: float) -> DisturbanceObserver:
        """The load-moment observer for sample period ``dt_s`` (made at the first call)."""
        if self._moment_observer is None:
            inertia = np.asarray(self.plant.load_inertia_kgm2, dtype=float)[None]
            tau_s = self.moment_observer_time_constant_s
            self._moment_observer = DisturbanceObserver(inertia, tau_s, dt_s)
            if self._moment_pending is not None:
                self._moment_observer.state, self._moment_pending = self._moment_pending, None
        return self._moment_observer

    @property
    def load_moment_Nm(self) -> np.ndarray:
        """tau_hat (3,) [N m], load body frame: the external moment on the load."""
        return _estimate(self._moment_observer, self._moment_pending)

    @property
    def plant(self) -> PlantParams:
        if self._plant is None:
            raise RuntimeError("DisturbanceRejectingLqr: reset(plant) before use")
        return self._plant

    @property
    def team_force_N(self) -> np.ndarray:
        """d (3,) [N], world: the external force on the team; zeros before the first period."""
        return _estimate(self._observer, self._pending)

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
        body_rate = x[OMEGA : OMEGA + 3]
        moments = self.moment_observer(dt_s)
        if np.all(np.isfinite(self._known_moment)):
            moments.update(body_rate[None], self._known_moment[None])
        else:  # no held forces since the last sample: start the estimate's differences here
            moments.state = DisturbanceObserverState(moments.estimate, body_rate[None].copy())
        self._rotation = quaternions_to_matrices(x[None, QUAT : QUAT + 4])[0]
        self._body_rate = body_rate.copy()
        self._state = np.array(x)

    def held_forces(self, forces_world_N: np.ndarray) -> np.ndarray:
        """The force each quadrotor's eq. 23 receives: F_i - A w_hat (a fresh (n, 3) array).
        Records the moment these forces put on the load until the next :meth:`observe`."""
        self._known_moment = load_moment_of_forces(
            self.plant, self._rotation, self._body_rate, forces_world_N
        )
        held = np.array(forces_world_N, dtype=float)  # the kernel overwrites a held quadrotor's row
        if self.reject_quadrotors:
            held -= self.estimate[FIRST_QUAD:]
        if self._state is not None and (
            self.cable_direction_gain_Npm > 0 or self.cable_direction_damping_Nspm > 0
        ):
            held += cable_direction_correction(
                self.plant, self._state, forces_world_N,
                self.cable_direction_gain_Npm, self.cable_direction_damping_Nspm,
            )  # fmt: skip
        return np.ascontiguousarray(held)

    def wrench(self, state: LoadState, preview: ReferencePreview, dt_s: float) -> np.ndarray:
        wrench = super().wrench(state, preview, dt_s)
        if self.reject_load:
            wrench[:3] -= self.estimate[LOAD_FORCE]
        if self.lean_limit_deg < 90.0:
            self._lean(state, preview.at(0), wrench, dt_s)
        if self.reject_load_moment:
            wrench[3:] -= self.load_moment_Nm
        return wrench

    def _lean(self, state: LoadState, ref: ReferencePoint, wrench: np.ndarray, dt_s: float) -> None:
        """The attitude governor: the moment rows of ``wrench`` for the reference leaned towards
        its force (:func:`leaned_reference`), within a limit tightened by the spread of the
        attitude error, which ``dt_s`` > 0 advances."""
        spread_rad = float(np.sqrt(self._attitude_spread_rad2))
        limit_rad = np.radians(self.lean_limit_deg) - self.lean_margin * spread_rad
        leaned = leaned_reference(
            ref.rotation, wrench[:3], max(limit_rad, 0.0), np.radians(self.lean_max_deg)
        )
        error = self.error_vector(state, ref if leaned is None else replace(ref, rotation=leaned))
        if leaned is not None:  # eq. 15 is linear in the error: add the moment of the lean
            wrench[3:] += self.gain[3:6, :12] @ (error - self.error_vector(state, ref))
        if dt_s > 0.0:
            weight = 1.0 - np.exp(-dt_s / self.lean_spread_time_constant_s)
            squared = float(error[3:6] @ error[3:6])
            self._attitude_spread_rad2 += weight * (squared - self._attitude_spread_rad2)

    def get_state(self) -> np.ndarray:
        """int e_p (3,); the force observer's estimate and last momentum (3 each); the moment
        observer's estimate and last body rate (3 each); the held forces' known moment (3,);
        the governor's mean square attitude error [rad^2] (1,)."""
        rows = [super().get_state()]
        for observer, pending in (
            (self._observer, self._pending),
            (self._moment_observer, self._moment_pending),
        ):
            kept = observer.state if observer is not None else pending
            if kept is None:
                rows += [np.zeros(3), np.full(3, np.nan)]
            else:
                rows += [kept.estimate.ravel(), kept.last_velocity.ravel()]
        return np.concatenate([*rows, self._known_moment, [self._attitude_spread_rad2]])

    def set_state(self, value: np.ndarray) -> None:
        value = np.asarray(value, dtype=float)
        super().set_state(value[:3])
        if value.size == 3:
            return
        force = DisturbanceObserverState(value[3:6].reshape(1, 3), value[6:9].reshape(1, 3))
        moment = DisturbanceObserverState(value[9:12].reshape(1, 3), value[12:15].reshape(1, 3))
        if self._observer is None:
            self._pending = force
        else:
            self._observer.state = force
        if self._moment_observer is None:
            self._moment_pending = moment
        else:
            self._moment_observer.state = moment
        self._known_moment = value[15:18].copy()
        self._attitude_spread_rad2 = float(value[18])


def leaned_reference(
    rotation_ref: np.ndarray, force_world_N: np.ndarray, limit_rad: float, max_turn_rad: float
) -> np.ndarray | None:
    """The reference attitude turned towards the force the cables must carry, by as much as
    puts the reference body z axis within ``limit_rad`` of it, at most ``max_turn_rad`` (None:
    already within).

    Every cable must stay within the allocation's cone about the load's z axis (eq. 22), and
    in wind F_CG leans upwind (A_l w against m_l g): held at a maneuver's tilt the other way,
    the cables reach the cone's edge in gusts. Turning the reference about e_z,ref x F_CG keeps
    the force near the cone's axis, at the cost of the attitude tracking."""
    axis_ref = rotation_ref[:, 2]
    magnitude = float(np.linalg.norm(force_world_N))
    if magnitude == 0.0:
        return None
    unit = force_world_N / magnitude
    angle = float(np.arccos(np.clip(axis_ref @ unit, -1.0, 1.0)))
    if angle <= limit_rad:
        return None
    axis = np.cross(axis_ref, unit)
    if not np.linalg.norm(axis) > 0.0:  # a force opposite the z axis: no axis to lean about
        return None
    turn = min(angle - limit_rad, max_turn_rad)
    lean = quaternion_exp(turn * axis / np.linalg.norm(axis))
    return quaternions_to_matrices(lean[None])[0] @ rotation_ref


def team_drag_Nspm(p: PlantParams) -> np.ndarray:
    """A_l + n A (3,): the drag of the whole team in one wind."""
    return np.asarray(p.load_drag_Nspm) + p.n_quadrotors * np.asarray(p.quad_drag_Nspm)


def _estimate(
    observer: DisturbanceObserver | None, pending: DisturbanceObserverState | None
) -> np.ndarray:
    """An observer's one row (3,): its estimate, a state set before it was made, or zeros."""
    if observer is not None:
        return observer.estimate[0]
    if pending is not None:
        return pending.estimate[0].copy()
    return np.zeros(3)


def load_moment_of_forces(
    p: PlantParams, rotation: np.ndarray, body_rate_radps: np.ndarray, forces_world_N: np.ndarray
) -> np.ndarray:
    """The model's moment on the load (body frame) while ``forces_world_N`` are held, at the
    load's attitude ``rotation`` and body rate: sum rho_i x R^T F_i (eq. 18-19) - omega x J omega
    (eq. 9). NaN before the first attitude is known."""
    forces_body = np.asarray(forces_world_N, dtype=float) @ rotation
    moment = np.cross(p.load_attachment_m, forces_body).sum(axis=0)
    inertia = np.asarray(p.load_inertia_kgm2, dtype=float)
    return moment - np.cross(body_rate_radps, inertia * body_rate_radps)


def cable_direction_correction(
    p: PlantParams, x: np.ndarray, forces_world_N: np.ndarray, gain_Npm: float, damping_Nspm: float
) -> np.ndarray:
    """(n, 3) [N] world: a spring-damper pulling each quadrotor towards its predicted position
    P_i (eq. 22: the attachment point plus the stretched cable along F_i) across the cable,
    K (P_i - p_i)_perp + D (v_attach,i - v_i)_perp, perpendicular to F_i so that it leaves the
    tension alone. A force-controlled quadrotor is held across its cable only by the pendulum's
    T / l (0.4 N/m at 1.3 N over 3 m): a 0.1 N gust it does not feed forward moves it 0.25 m."""
    n = p.n_quadrotors
    rotation = quaternions_to_matrices(x[None, QUAT : QUAT + 4])[0]
    body_rate = x[OMEGA : OMEGA + 3]
    bases = LOAD_SIZE + QUAD_SIZE * np.arange(n)
    quad_rotations = quaternions_to_matrices(np.stack([x[b + QUAT : b + QUAT + 4] for b in bases]))
    correction = np.zeros((n, 3))
    for i, b in enumerate(bases):
        force = np.asarray(forces_world_N[i], dtype=float)
        magnitude = max(float(np.linalg.norm(force)), 1e-9)
        unit = force / magnitude
        arm = rotation @ p.load_attachment_m[i]
        reach = p.cable_length_m[i] + magnitude / p.cable_stiffness_Npm
        offset = quad_rotations[i] @ p.quad_attachment_m[i]
        predicted = x[POS : POS + 3] + arm + reach * unit - offset
        attach_velocity = x[VEL : VEL + 3] + rotation @ np.cross(body_rate, p.load_attachment_m[i])
        error = gain_Npm * (predicted - x[b + POS : b + POS + 3])
        error += damping_Nspm * (attach_velocity - x[b + VEL : b + VEL + 3])
        correction[i] = error - unit * (unit @ error)
    return correction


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
