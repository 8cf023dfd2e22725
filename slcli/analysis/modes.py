"""Closed-loop modes: the sampled-data loop linearised about a trim (``slcli analyze``, issue 14).

The report leaves stability unproven (§3.3: "more work is needed in order to prove stability").
Here the whole loop of one allocation period T_opt — load controller (eq. 12-16), allocation
(eq. 17-22) held over the period, geometric controllers (eq. 23-34) and plant (eq. 1-11) at every
physics step — is the map z_{k+1} = Phi(z_k) that :func:`slcli.sim.period.control_period` and
:func:`slcli.sim.kernel.advance` compute, and it is linearised by central finite differences of
exactly that code about its fixed point z* (the trim).

State z (minimal coordinates, relative to the trim): every body's position, velocity, rotation
(3 numbers: the body-frame rotation vector of R*^T R, so q = q* (x) exp(delta / 2)) and body rate,
each rotor speed (eq. 5), the load controller's position-error integral (eq. 16) and each
quadrotor's attitude-error integral e_RI (eq. 34): 12 + 16 n + 3 + 3 n numbers. For a moving trim
(constant reference velocity v, e.g. the steady flight of §5.3 with its settled disturbance) the
positions are taken relative to the reference, which moves by v T_opt per period; the plant is
invariant under that translation, so the map is time-invariant.

The allocation is linearised with its active set frozen (:class:`FrozenActiveSetAllocator`): the
rows binding at the trim are held as equalities and the allocation is the exact solution map of
"min |c|^2 s.t. h_A(F_LN(w) + N c) = 0", solved by Newton's method to machine precision. Finite
differences through the warm-started interior-point solver instead would carry its tolerance
(~1e-8) into derivatives taken with 1e-6 steps; the frozen map has no such noise and is what the
solver converges to while the active set does not change. That it does converge to it is checked
at the trim (the real allocator, warm-started, reproduces the frozen forces).

Eigenvalues mu of the period map give continuous-equivalent eigenvalues lambda = ln(mu) / T_opt:
frequency |Im lambda| / 2 pi, damping ratio -Re lambda / |lambda|. The dominant states of a mode are
those of largest participation factor |v_i w_i| (right and left eigenvectors; unit-free).

Eq. 11 damps a cable only while it stretches, so the plant is not differentiable where the stretch
rate is zero — at every trim. The linearisation therefore differentiates the plant with that
damper replaced by its describing function for a small oscillation, a two-sided damper of C_d / 2
(:func:`smooth_plant`); the kick validation (:func:`validate_kick`) runs the real eq. 11 plant and
the real warm-started allocation and checks the dominant mode against it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from slcli.analysis.mode_records import KickValidation, Mode
from slcli.control.allocation import (
    AllocationGeometry,
    AllocationResult,
    ExtraRows,
    SolveStatus,
)
from slcli.control.capabilities import Capability, declares
from slcli.control.geometric import GeometricGains
from slcli.control.interfaces import (
    ConstrainedAllocator,
    LoadController,
    ReferencePreview,
)
from slcli.errors import ConfigError
from slcli.files import write_json_atomic, write_text_atomic
from slcli.model.cable import DAMPING_STRETCHING_ONLY, DAMPING_WHILE_TAUT
from slcli.model.faults import no_faults
from slcli.model.frames import load_frame
from slcli.model.params import PlantParams
from slcli.model.rotation import (
    matrix_to_quaternion,
    quaternion_exp,
    quaternion_log,
    quaternion_product,
)
from slcli.model.state import LOAD_SIZE, OMEGA, POS, QUAD_SIZE, QUAT, ROTORS, quad_base
from slcli.scenario.trajectory import ReferencePoint
from slcli.sim.kernel import DIVERGENCE_REASONS, OK, KernelInputs, LogBuffers, Scratch, advance
from slcli.sim.loop import linear_gain
from slcli.sim.period import allocate_world, control_period, kernel_call, load_state
from slcli.sim.system import System
from slcli.sim.trim import hover_trim

#: Rows of h(F) <= 0 within this of zero at the trim bind (m for separation, N for forces).
ACTIVE_TOLERANCE = 1e-6


class AnalysisError(RuntimeError):
    """The loop has no trim here, or it cannot be analysed as it is built (one line)."""


# ---------------------------------------------------------------------------------------------
# State layout: full vector <-> minimal coordinates
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StateLayout:
    """The closed-loop state: full vector [plant x | LQR integral | e_RI (n x 3)] and its
    minimal coordinates (3 per rotation)."""

    n_quadrotors: int
    n_integral: int  # the load controller's state (its get_state vector)
    #: names of the load controller's state entries; None: the eq. 16 integral (int e_p x, y, z)
    controller_names: tuple[str, ...] | None = None

    @property
    def plant_size(self) -> int:
        return LOAD_SIZE + QUAD_SIZE * self.n_quadrotors

    @property
    def full_size(self) -> int:
        return self.plant_size + self.n_integral + 3 * self.n_quadrotors

    @property
    def size(self) -> int:
        return self.full_size - 1 - self.n_quadrotors  # one fewer number per quaternion

    def bodies(self) -> list[tuple[str, int]]:
        return [("load", 0)] + [(f"quad{i}", quad_base(i)) for i in range(self.n_quadrotors)]

    def segments(self) -> list[tuple[int, int, bool]]:
        """(full start, full length, is a quaternion) in order; minimal sizes 3 per quaternion."""
        out: list[tuple[int, int, bool]] = []
        for body, base in self.bodies():
            out += [(base + POS, 6, False), (base + QUAT, 4, True), (base + OMEGA, 3, False)]
            if body != "load":
                out.append((base + ROTORS, 4, False))
        out.append((self.plant_size, self.n_integral + 3 * self.n_quadrotors, False))
        return out

    def names(self) -> list[str]:
        names: list[str] = []
        for body, _ in self.bodies():
            names += [
                f"{body}.{q}_{a}_{u}" for q, u in (("pos", "m"), ("vel", "mps")) for a in "xyz"
            ]
            names += [f"{body}.rot_{a}_rad" for a in "xyz"]
            names += [f"{body}.rate_{a}_radps" for a in "xyz"]
            if body != "load":
                names += [f"{body}.rotor{k}_radps" for k in range(4)]
        if self.controller_names is None:
            names += [f"lqr.int_pos_{a}_ms" for a in "xyz"[: self.n_integral]]
        else:
            names += list(self.controller_names)
        for i in range(self.n_quadrotors):
            names += [f"quad{i}.e_RI_{a}_rads" for a in "xyz"]
        return names

    def retract(self, base: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """The full state at minimal coordinates ``delta`` from ``base``."""
        full, k = base.copy(), 0
        for start, length, is_quat in self.segments():
            if is_quat:
                full[start : start + 4] = quaternion_product(
                    base[start : start + 4], quaternion_exp(delta[k : k + 3])
                )
                k += 3
            else:
                full[start : start + length] += delta[k : k + length]
                k += length
        return full

    def local(self, base: np.ndarray, full: np.ndarray) -> np.ndarray:
        """Minimal coordinates of ``full`` relative to ``base`` (inverse of :meth:`retract`)."""
        out, k = np.empty(self.size), 0
        for start, length, is_quat in self.segments():
            if is_quat:
                conj = base[start : start + 4] * np.array([1.0, -1.0, -1.0, -1.0])
                out[k : k + 3] = quaternion_log(quaternion_product(conj, full[start : start + 4]))
                k += 3
            else:
                out[k : k + length] = full[start : start + length] - base[start : start + length]
                k += length
        return out

    def shift(self, full: np.ndarray, offset_m: np.ndarray) -> np.ndarray:
        """Every body moved by ``offset_m`` (the plant is translation invariant)."""
        out = full.copy()
        for _, base in self.bodies():
            out[base + POS : base + POS + 3] += offset_m
        return out

    def step_sizes(self, base: np.ndarray, relative_step: float) -> np.ndarray:
        """Finite-difference steps: ``relative_step`` x max(1, |value|) (1 for rotations)."""
        steps, k = np.empty(self.size), 0
        for start, length, is_quat in self.segments():
            if is_quat:
                steps[k : k + 3] = relative_step
                k += 3
            else:
                values = np.abs(base[start : start + length])
                steps[k : k + length] = relative_step * np.maximum(values, 1.0)
                k += length
        return steps


# ---------------------------------------------------------------------------------------------
# The allocation with its active set frozen
# ---------------------------------------------------------------------------------------------


class FrozenActiveSetAllocator:
    """Eq. 22 with the rows ``active`` held as equalities and the others dropped: the solution
    map of the QP sequence while its active set does not change (an :class:`Allocator`)."""

    def __init__(self, allocator: ConstrainedAllocator, active: np.ndarray, start: np.ndarray):
        self._allocator = allocator
        self.active = np.asarray(active, dtype=np.int64)
        self._start = start.copy()
        self.multipliers = np.zeros(self.active.size)

    def reset(self, geometry: AllocationGeometry) -> None:  # the geometry is the allocator's
        pass

    def solve(self, f_ln: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """c with h_A(F_LN + N c) = 0 and 2 c + J_A^T lambda = 0 (KKT), by Newton's method."""
        c = self._start.copy()
        m = self.active.size
        if m == 0:
            return np.zeros_like(c)
        for _ in range(60):
            values, jacobian = self._allocator.constraint_values(f_ln, c, offsets)
            h, j = values[self.active], jacobian[self.active]
            kkt = np.block([[2.0 * np.eye(c.size), j.T], [j, np.zeros((m, m))]])
            rhs = np.concatenate([np.zeros(c.size), j @ c - h])
            solution = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
            step = solution[: c.size] - c
            c, self.multipliers = solution[: c.size], solution[c.size :]
            if float(np.max(np.abs(step))) < 1e-14 * max(1.0, float(np.max(np.abs(c)))):
                break
        return c

    def allocate(
        self,
        wrench_body: np.ndarray,
        quad_offsets_body: np.ndarray,
        extra: ExtraRows | None = None,
    ) -> AllocationResult:
        f_ln = self._allocator.geometry.least_norm(wrench_body)
        c = self.solve(f_ln, quad_offsets_body)
        return AllocationResult(self._allocator.forces_from(f_ln, c).reshape(-1, 3))


# ---------------------------------------------------------------------------------------------
# The period map
# ---------------------------------------------------------------------------------------------


@dataclass
class SteadyReference:
    """The reference and disturbance of a steady trim: constant velocity, no acceleration."""

    time_s: float
    point: ReferencePoint
    preview: ReferencePreview  # the steady reference over the load controller's horizon
    disturbance: np.ndarray  # (6,) F, M world
    wind_mps: np.ndarray  # (3,) air velocity, world


def steady_reference(system: System, time_s: float) -> SteadyReference:
    """The reference at ``time_s``, checked to be steady over the next second, or over the load
    controller's preview if it is longer (else an error)."""
    s = system.settings
    steps = system.load_controller.preview_steps
    horizon_s = max(1.0, (steps - 1) * s.allocation_period_s)
    window = time_s + np.arange(0.0, horizon_s + 1e-12, s.allocation_period_s)
    ref = system.trajectory.sample(window)
    disturbance = system.disturbance.sample(window)
    ground = None if system.terrain is None else system.terrain.surface.height
    wind = system.wind.sample(window, ref.position_m, ref.velocity_mps, ground)
    moving = np.abs(ref.velocity_mps - ref.velocity_mps[0]).max()
    accel = max(np.abs(ref.acceleration_mps2).max(), np.abs(ref.body_rate_radps).max())
    gust = max(np.abs(disturbance - disturbance[0]).max(), np.abs(wind - wind[0]).max())
    if max(moving, accel) > 1e-9 or gust > 1e-9:
        raise ConfigError(
            f"analyze.time_s={time_s:g}: the reference or the disturbance is not steady there "
            f"(velocity change {moving:.3g} m/s, acceleration/rate {accel:.3g}, disturbance change "
            f"or wind {gust:.3g} over the next {horizon_s:g} s); choose a time of constant velocity"
        )
    preview = ReferencePreview(ref, 0, steps)
    return SteadyReference(time_s, ref.at(0), preview, disturbance[0].copy(), wind[0].copy())


class PeriodMap:
    """z_{k+1} = Phi(z_k): one allocation period of the closed loop at a steady reference, by
    the simulation's own control_period and compiled advance (report §5: T_opt held)."""

    def __init__(
        self, system: System, reference: SteadyReference, plant: PlantParams | None = None
    ):
        """``plant``: the plant the physics steps use (default: the system's)."""
        p, s = system.plant, system.settings
        self.system, self.reference = system, reference
        self.plant: PlantParams = p if plant is None else plant
        self.gains: GeometricGains = system.quad_controller.gains()
        self.period_s = s.allocation_period_s
        self.steps = round(s.allocation_period_s / s.dt_s)
        controller = system.load_controller
        missing = [m for m in ("get_state", "set_state") if not hasattr(controller, m)]
        if missing:
            raise ConfigError(
                f"load_controller ({type(controller).__module__}.{type(controller).__name__}): "
                f"the analysis linearises the loop through the controller's state and this "
                f"design has no {' or '.join(missing)} (slcli.control.interfaces.LoadController)"
            )
        if declares(controller, Capability.DISTURBANCE_ESTIMATE):
            raise ConfigError(
                f"load_controller ({type(controller).__module__}.{type(controller).__name__}): "
                "the analysis's period map has no disturbance observer step (it holds the "
                "allocated forces, not the estimate's held forces); allowed: a design without "
                "Capability.DISTURBANCE_ESTIMATE"
            )
        self.controller: LoadController = controller
        self.model: PlantParams = system.controller_plant  # the controllers' design
        controller.reset(self.model)
        system.allocator.reset(
            AllocationGeometry(
                self.model.load_attachment_m,
                self.model.cable_length_m,
                self.model.cable_stiffness_Npm,
            )  # fmt: skip
        )
        n = p.n_quadrotors
        size = int(np.size(controller.get_state()))
        integral = declares(controller, Capability.INTEGRAL_STATE)
        names = None if integral else tuple(f"load_controller.state_{k}" for k in range(size))
        self.layout = StateLayout(n, size, names)
        point = reference.point
        nx = self.layout.plant_size
        self._tables = KernelInputs(
            x=np.zeros(nx),
            p=self.plant,
            model=self.model,
            gains=self.gains,
            limits=s.limits,
            allocated_force=np.zeros((n, 3)),
            attitude_integral=np.zeros((n, 3)),
            desired_velocity=np.ascontiguousarray(np.tile(point.velocity_mps, (self.steps, 1))),
            desired_acceleration=np.ascontiguousarray(
                np.tile(point.acceleration_mps2, (self.steps, 1))
            ),
            disturbance=np.ascontiguousarray(np.tile(reference.disturbance, (self.steps, 1))),
            wind=np.ascontiguousarray(np.tile(reference.wind_mps, (self.steps, 1))),
            dt_s=s.dt_s,
            first_step=0,
            log_steps=np.zeros(0, dtype=np.int64),  # no step is recorded
            log_row=0,
            log=LogBuffers(
                np.zeros((1, nx)), np.zeros((1, n, 5)), np.zeros((1, n)), np.zeros((1, 3))
            ),
            scratch=Scratch(np.zeros((6, nx)), np.zeros((n, 4))),
            faults=no_faults(n),  # the fault-free loop
        )

    def split(self, full: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        nx, ni = self.layout.plant_size, self.layout.n_integral
        x = full[:nx].copy()
        integral = full[nx : nx + ni].copy()
        attitude_integral = full[nx + ni :].reshape(-1, 3).copy()
        return x, integral, attitude_integral

    def join(
        self, x: np.ndarray, integral: np.ndarray, attitude_integral: np.ndarray
    ) -> np.ndarray:
        return np.concatenate([x, integral, attitude_integral.ravel()])

    def forces(self, full: np.ndarray, allocator: Any) -> tuple[np.ndarray, AllocationResult]:
        """Cable forces (world) that ``allocator`` gives at ``full`` (the load controller's
        state advanced)."""
        x, controller_state, _ = self.split(full)
        self.controller.set_state(controller_state)
        system = dataclasses.replace(self.system, allocator=allocator)
        preview = self.reference.preview
        _, _, result, forces_world = control_period(system, x, preview, self.period_s)
        return forces_world, result

    def step(self, full: np.ndarray, allocator: Any) -> tuple[np.ndarray, AllocationResult]:
        """(the full state one period later, positions relative to the moved reference; the
        period's allocation)."""
        x, _, attitude_integral = self.split(full)
        forces_world, result = self.forces(full, allocator)
        if result.failed:
            raise AnalysisError(f"the allocation failed ({result.status.name}) in the analysis")
        tables = self._tables._replace(x=x, attitude_integral=attitude_integral)
        code, _, body = advance(*kernel_call(tables, 0, self.steps, 0, forces_world))
        if code != OK:
            raise AnalysisError(
                f"the loop diverged in the analysis: {DIVERGENCE_REASONS[code]} (body {body})"
            )
        moved = self.join(x, self.controller.get_state(), attitude_integral)
        return self.layout.shift(moved, -self.reference.point.velocity_mps * self.period_s), result

    def __call__(self, full: np.ndarray, allocator: Any) -> np.ndarray:
        return self.step(full, allocator)[0]


def smooth_plant(plant: PlantParams) -> PlantParams:
    """The plant the linearisation differentiates: eq. 11's damper, which acts only while a
    cable stretches, replaced by its describing function for a small oscillation about zero
    stretch rate — a two-sided (Kelvin-Voigt) damper of half the constant, C_d / 2. At the trim
    both give the same forces (no stretch rate); central differences through the one-sided
    damper itself would average two different linear maps and can show modes that do not exist
    (a growing real mode at hover that the nonlinear loop does not have)."""
    if plant.cable_model != DAMPING_STRETCHING_ONLY:
        return plant
    return plant._replace(
        cable_model=DAMPING_WHILE_TAUT, cable_damping_Nspm=0.5 * plant.cable_damping_Nspm
    )


def jacobian(
    phi: PeriodMap, base: np.ndarray, allocator: Any, relative_step: float
) -> tuple[np.ndarray, np.ndarray]:
    """(d local(base, Phi(retract(base, delta))) / d delta at 0 by central differences,
    local(base, Phi(base)))."""
    layout = phi.layout
    steps = layout.step_sizes(base, relative_step)
    columns = np.empty((layout.size, layout.size))
    for k in range(layout.size):
        delta = np.zeros(layout.size)
        delta[k] = steps[k]
        plus = layout.local(base, phi(layout.retract(base, delta), allocator))
        minus = layout.local(base, phi(layout.retract(base, -delta), allocator))
        columns[:, k] = (plus - minus) / (2.0 * steps[k])
    return columns, layout.local(base, phi(base, allocator))


# ---------------------------------------------------------------------------------------------
# Trim
# ---------------------------------------------------------------------------------------------


@dataclass
class Trim:
    state: np.ndarray  # full closed-loop vector z* at the start of a period
    matrix: np.ndarray  # the period map's Jacobian at z* (minimal coordinates)
    allocator: FrozenActiveSetAllocator
    residual: float  # max |local(z*, Phi(z*))| / finite-difference step at the end
    newton_iterations: int
    active_rows: list[int]
    multipliers: list[float]  # of the active rows (> 0: strictly binding)
    allocation_mismatch_N: float  # |real warm-started allocation - frozen| at z*


def _initial_guess(phi: PeriodMap) -> np.ndarray:
    """Trim guess: the load on its reference, the cables carrying its weight, drag and the
    disturbance (hover_trim, moving with the reference), and the LQR integral that makes the
    controller command that wrench."""
    system, point = phi.system, phi.reference.point
    p = system.plant
    quaternion = matrix_to_quaternion(point.rotation)
    disturbance = phi.reference.disturbance
    force_world = p.load_mass_kg * p.gravity_mps2 * np.array([0.0, 0.0, 1.0])
    force_world = force_world + p.load_drag_Nspm * point.velocity_mps - disturbance[:3]
    wrench = np.concatenate([force_world, -point.rotation.T @ disturbance[3:]])
    x = np.zeros(phi.layout.plant_size)
    x[POS : POS + 3], x[QUAT : QUAT + 4] = point.position_m, quaternion
    attitude_integral = np.zeros((p.n_quadrotors, 3))
    for _ in range(3):  # the quadrotor offsets depend on the trimmed attitudes
        for _ in range(20):  # the warm-started SQP, converged on this wrench
            _, forces_world = allocate_world(system, x, wrench)
        x, attitude_integral = hover_trim(
            p, phi.gains, point.position_m, quaternion, forces_world,
            getattr(system.allocator, "model_offsets", True),
            system.quad_controller.trim_integral, velocity_mps=point.velocity_mps,
        )  # fmt: skip
    return phi.join(x, _controller_state_for(phi, x, wrench), attitude_integral)


def _controller_state_for(phi: PeriodMap, x: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """A design with :data:`Capability.INTEGRAL_STATE`: the integral whose command (dt = 0)
    best matches ``wrench`` (affine in it); any other: its state after reset."""
    if not declares(phi.controller, Capability.INTEGRAL_STATE):
        return phi.controller.get_state()
    state = load_state(x, load_frame(x, phi.model.quad_attachment_m)[0])
    size = phi.layout.n_integral

    def command(integral: np.ndarray) -> np.ndarray:
        phi.controller.set_state(integral)
        return phi.controller.wrench(state, phi.reference.preview, 0.0)

    base = command(np.zeros(size))
    columns = np.stack([command(np.eye(size)[k]) - base for k in range(size)], axis=1)
    return np.linalg.lstsq(columns, wrench - base, rcond=None)[0]


def active_rows(phi: PeriodMap, full: np.ndarray) -> np.ndarray:
    """Rows h(F) <= 0 that bind in the real allocator's converged solution at ``full``."""
    allocator: ConstrainedAllocator = phi.system.allocator  # type: ignore[assignment]
    for _ in range(30):  # the warm-started SQP, converged at this state
        _, result = phi.forces(full, allocator)
    x = phi.split(full)[0]
    offsets = load_frame(x, phi.model.quad_attachment_m)[1]
    forces = result.forces_body_N.ravel()
    values, _ = allocator.constraint_values(forces, np.zeros_like(allocator.solution), offsets)
    return np.flatnonzero(values > -ACTIVE_TOLERANCE)


def find_trim(phi: PeriodMap, relative_step: float, max_iterations: int = 8) -> Trim:
    """The fixed point z* = Phi(z*) by Newton's method on the frozen-active-set loop; the active
    set is re-identified at each new trim until it stays the same."""
    allocator = phi.system.allocator
    if not declares(allocator, Capability.CONSTRAINT_ROWS):
        raise ConfigError(
            f"allocation ({type(allocator).__module__}.{type(allocator).__name__}): the analysis "
            "freezes the eq. 22 rows at the trim and this design declares no constraint_rows "
            "capability (use nullspace_qp or slsqp, or see slcli.control.interfaces)"
        )
    real: ConstrainedAllocator = phi.system.allocator  # type: ignore[assignment]
    layout = phi.layout
    base = _initial_guess(phi)
    active = active_rows(phi, base)
    iterations, residual = 0, math.inf
    for _ in range(4):
        frozen = FrozenActiveSetAllocator(real, active, real.solution)
        for _ in range(max_iterations):
            matrix, r0 = jacobian(phi, base, frozen, relative_step)
            residual = float(np.max(np.abs(r0) / layout.step_sizes(base, relative_step)))
            if residual < 1e-3:
                break
            base = layout.retract(base, np.linalg.solve(matrix - np.eye(layout.size), -r0))
            iterations += 1
        new_active = active_rows(phi, base)
        if np.array_equal(new_active, active):
            break
        active = new_active
    frozen = FrozenActiveSetAllocator(real, active, real.solution)
    matrix, r0 = jacobian(phi, base, frozen, relative_step)
    residual = float(np.max(np.abs(r0) / layout.step_sizes(base, relative_step)))
    if residual > 1.0:
        raise AnalysisError(
            f"no trim: Newton's method left a residual of {residual:.3g} finite-difference steps "
            f"after {iterations} iterations"
        )
    forces_frozen, _ = phi.forces(base, frozen)
    forces_real, _ = phi.forces(base, real)
    return Trim(
        base,
        matrix,
        frozen,
        residual,
        iterations,
        [int(a) for a in active],
        [float(m) for m in frozen.multipliers],
        float(np.max(np.abs(forces_frozen - forces_real))),
    )


# ---------------------------------------------------------------------------------------------
# Modes
# ---------------------------------------------------------------------------------------------


def modes_of(matrix: np.ndarray, period_s: float, names: list[str], top: int = 4) -> list[Mode]:
    """One mode per real eigenvalue or complex pair (Im >= 0), least damped first.

    Eigenvalues of modulus < 1e-12 (dead-beat within one period) have no continuous
    equivalent and are left out.
    """
    values, left, right = scipy.linalg.eig(matrix, left=True, right=True)
    modes = []
    for k, mu in enumerate(values):
        if abs(mu) < 1e-12 or mu.imag < -1e-12 * max(1.0, abs(mu)):
            continue
        lam = complex(np.log(complex(mu))) / period_s
        v, w = right[:, k], left[:, k]
        w = w / np.conj(np.vdot(w, v))  # so that w^H v = 1
        participation = np.abs(np.conj(w) * v)
        participation = participation / participation.sum()
        order = np.argsort(participation)[::-1][:top]
        damping = -lam.real / abs(lam) if abs(lam) > 0 else 1.0
        modes.append(
            Mode(
                complex(mu),
                lam,
                abs(lam.imag) / (2 * math.pi),
                abs(lam) / (2 * math.pi),
                float(damping),
                1.0 / -lam.real if lam.real < 0 else math.inf,
                [(names[i], float(participation[i])) for i in order],
                v,
                w,
            )
        )
    return sorted(modes, key=lambda m: (m.damping_ratio, m.frequency_hz))


# ---------------------------------------------------------------------------------------------
# Kick validation
# ---------------------------------------------------------------------------------------------


def fit_mode(signal: np.ndarray, period_s: float, oscillating: bool) -> complex:
    """Continuous eigenvalue of the one mode in ``signal``, model-free by least squares:
    s_{k+1} = a1 s_k + a2 s_{k-1} + b (a damped oscillation, mu the root of z^2 - a1 z - a2 with
    Im > 0) or s_{k+1} = a s_k + b (a real mode, mu = a)."""
    s = np.asarray(signal, dtype=float)
    if oscillating:
        rows = np.stack([s[1:-1], s[:-2], np.ones(s.size - 2)], axis=1)
        (a1, a2, _), *_ = np.linalg.lstsq(rows, s[2:], rcond=None)
        roots = np.roots([1.0, -a1, -a2])
        mu = complex(roots[np.argmax(roots.imag)])
    else:
        rows = np.stack([s[:-1], np.ones(s.size - 1)], axis=1)
        (a, _), *_ = np.linalg.lstsq(rows, s[1:], rcond=None)
        mu = complex(a)
    return complex(np.log(mu)) / period_s


def pose_indices(names: list[str]) -> np.ndarray:
    """Minimal coordinates that are body positions (m) or rotations (rad)."""
    return np.array([k for k, n in enumerate(names) if ".pos_" in n or ".rot_" in n])


def validate_kick(
    phi: PeriodMap, trim: Trim, mode: Mode, kick_size: float, cycles: float
) -> KickValidation:
    """Start the nonlinear loop at z* + a kick along Re(v) of ``mode``, scaled so that the
    largest body position or rotation deviation is ``kick_size`` (m or rad); run it with the
    real warm-started allocator for ``cycles`` periods of the mode (time constants for a real
    mode) and fit the mode back from that coordinate (:func:`fit_mode`)."""
    layout, names = phi.layout, phi.layout.names()
    pose = pose_indices(names)
    index = int(pose[np.argmax(np.abs(mode.right[pose]))])
    direction = np.real(mode.right * np.exp(-1j * np.angle(mode.right[index])))
    direction = direction / direction[index] * kick_size
    oscillating = abs(mode.discrete.imag) > 1e-9
    horizon = cycles / mode.frequency_hz if oscillating else cycles * mode.time_constant_s
    horizon = min(horizon, 120.0) if math.isfinite(horizon) else 60.0
    periods = max(int(round(horizon / phi.period_s)), 8)
    full = layout.retract(trim.state, direction)
    z = direction.copy()
    signal, prediction, relaxed = [direction[index]], [direction[index]], 0
    for _ in range(periods):
        full, result = phi.step(full, phi.system.allocator)  # the warm-started SQP, as in a run
        relaxed += int(result.status == SolveStatus.RELAXED)
        signal.append(layout.local(trim.state, full)[index])
        z = trim.matrix @ z
        prediction.append(z[index])
    series = np.asarray(signal)
    fitted = fit_mode(series, phi.period_s, oscillating)
    nonlinear_frequency = abs(fitted.imag) / (2 * math.pi) if oscillating else 0.0
    return KickValidation(
        names[index],
        kick_size,
        periods * phi.period_s,
        mode.frequency_hz,
        nonlinear_frequency,
        -mode.continuous.real,
        -fitted.real,
        _relative(nonlinear_frequency, mode.frequency_hz),
        _relative(-fitted.real, -mode.continuous.real),
        relaxed,
        np.arange(series.size) * phi.period_s,
        series,
        np.asarray(prediction),
    )


def _relative(measured: float, predicted: float) -> float:
    if predicted == 0:
        return abs(measured)
    return abs(measured - predicted) / abs(predicted)


# ---------------------------------------------------------------------------------------------
# The whole analysis and its files
# ---------------------------------------------------------------------------------------------


@dataclass
class Analysis:
    scenario: str
    time_s: float
    period_s: float
    names: list[str]
    trim: Trim
    modes: list[Mode]
    validation: KickValidation | None
    lqr_gain: np.ndarray | None  # None: a design without a linear gain


def analyze_system(
    system: System,
    time_s: float,
    relative_step: float = 1e-6,
    kick_size: float = 0.01,
    kick_cycles: float = 4.0,
    validate: bool = True,
) -> Analysis:
    """Trim, linearise, decompose and (``validate``) kick the least-damped mode."""
    reference = steady_reference(system, time_s)
    linear = PeriodMap(system, reference, smooth_plant(system.plant))
    exact = PeriodMap(system, reference)  # eq. 11 as simulated, for the kick
    trim = find_trim(linear, relative_step)
    names = linear.layout.names()
    modes = modes_of(trim.matrix, linear.period_s, names)
    validation = validate_kick(exact, trim, modes[0], kick_size, kick_cycles) if validate else None
    return Analysis(
        system.scenario,
        time_s,
        linear.period_s,
        names,
        trim,
        modes,
        validation,
        linear_gain(system.load_controller),
    )


def summary_of(analysis: Analysis) -> dict[str, Any]:
    """Flat summary (summary.json, one row of a sweep table)."""
    least = analysis.modes[0]
    trim = analysis.trim
    summary: dict[str, Any] = {
        "status": "ok",
        "status_reason": "",
        "scenario": analysis.scenario,
        "trim_time_s": analysis.time_s,
        "n_states": len(analysis.names),
        "n_modes": len(analysis.modes),
        "n_unstable": sum(abs(m.discrete) > 1.0 for m in analysis.modes),
        "spectral_radius": max(abs(m.discrete) for m in analysis.modes),
        "least_damped_frequency_hz": least.frequency_hz,
        "least_damped_damping_ratio": least.damping_ratio,
        "least_damped_eigenvalue_re": least.continuous.real,
        "least_damped_eigenvalue_im": least.continuous.imag,
        "least_damped_state": least.dominant_states[0][0],
        "trim_residual": trim.residual,
        "active_rows": " ".join(map(str, trim.active_rows)),
        "allocation_mismatch_N": trim.allocation_mismatch_N,
        "lqr_gain": None if analysis.lqr_gain is None else analysis.lqr_gain.tolist(),
    }
    if analysis.validation is not None:
        v = analysis.validation
        summary.update(
            kick_state=v.state,
            kick_frequency_hz=v.nonlinear_frequency_hz,
            kick_decay_per_s=v.nonlinear_decay_per_s,
            kick_frequency_error=v.frequency_error,
            kick_decay_error=v.decay_error,
        )
    return summary


CSV_COLUMNS = (
    "rank", "frequency_hz", "damping_ratio", "eigenvalue_re", "eigenvalue_im",
    "discrete_re", "discrete_im", "natural_frequency_hz", "time_constant_s", "dominant_states",
)  # fmt: skip


def modes_csv(modes: list[Mode]) -> str:
    lines = [",".join(CSV_COLUMNS)]
    for rank, m in enumerate(modes):
        states = " ".join(f"{s}:{p:.3f}" for s, p in m.dominant_states)
        values = (
            m.frequency_hz, m.damping_ratio, m.continuous.real, m.continuous.imag,
            m.discrete.real, m.discrete.imag, m.natural_frequency_hz, m.time_constant_s,
        )  # fmt: skip
        lines.append(",".join([str(rank), *(f"{v:.9g}" for v in values), states]))
    return "\n".join(lines) + "\n"


def write_analysis(analysis: Analysis, out_dir: Path) -> dict[str, Any]:
    """modes.json, modes.csv, figures (pole map, kick) and summary.json (last) in ``out_dir``."""
    from slcli.analysis.modes_plots import plot_kick, plot_pole_map  # lazy: matplotlib

    out_dir.mkdir(parents=True, exist_ok=True)
    trim = analysis.trim
    document = {
        "scenario": analysis.scenario,
        "trim_time_s": analysis.time_s,
        "period_s": analysis.period_s,
        "states": analysis.names,
        "trim": {
            "residual": trim.residual,
            "newton_iterations": trim.newton_iterations,
            "active_rows": trim.active_rows,
            "multipliers": trim.multipliers,
            "allocation_mismatch_N": trim.allocation_mismatch_N,
        },
        "modes": [m.as_dict() for m in analysis.modes],
        "kick_validation": None if analysis.validation is None else analysis.validation.as_dict(),
    }
    write_json_atomic(out_dir / "modes.json", document)
    write_text_atomic(out_dir / "modes.csv", modes_csv(analysis.modes))
    plot_pole_map(analysis.modes, out_dir / "pole_map.png", title=analysis.scenario)
    if analysis.validation is not None:
        plot_kick(analysis.validation, out_dir / "kick.png")
    summary = summary_of(analysis)
    write_json_atomic(out_dir / "summary.json", summary)
    return summary


def format_modes(analysis: Analysis, count: int = 8) -> str:
    """The least-damped modes as a small text table (what ``slcli analyze`` prints)."""
    lines = [
        f"closed-loop modes of {analysis.scenario} at t={analysis.time_s:g} s "
        f"({len(analysis.names)} states, T_opt={analysis.period_s:g} s; least damped first)",
        f"  {'f [Hz]':>8} {'zeta':>8} {'Re lambda':>10}  dominant states",
    ]
    for m in analysis.modes[:count]:
        states = ", ".join(f"{s} {p:.2f}" for s, p in m.dominant_states[:3])
        lines.append(
            f"  {m.frequency_hz:8.4f} {m.damping_ratio:8.4f} {m.continuous.real:10.4f}  {states}"
        )
    if analysis.validation is not None:
        v = analysis.validation
        lines.append(
            f"kick along the least-damped mode ({v.state} {v.kick_size:g}, {v.duration_s:g} s): "
            f"nonlinear {v.nonlinear_frequency_hz:.4f} Hz, decay {v.nonlinear_decay_per_s:.4f}/s "
            f"(errors {100 * v.frequency_error:.2f} %, {100 * v.decay_error:.2f} %)"
        )
    return "\n".join(lines)
