"""The closed loop over one allocation period T_opt as a map z_{k+1} = Phi(z_k).

Load controller (eq. 12-16), allocation (eq. 17-22) held over the period, geometric controllers
(eq. 23-34) and plant (eq. 1-11) at every physics step: the map that
:func:`slcli.sim.period.control_period` and :func:`slcli.sim.kernel.advance` compute, and that
``slcli analyze`` differentiates by central finite differences of exactly that code
(:func:`jacobian`). For a moving trim (constant reference velocity v, e.g. the steady flight of
§5.3 with its settled disturbance) the positions are taken relative to the reference, which moves
by v T_opt per period; the plant is invariant under that translation, so the map is
time-invariant.

Eq. 11 damps a cable only while it stretches, so the plant is not differentiable where the stretch
rate is zero — at every trim. The linearisation therefore differentiates the plant with that
damper replaced by its describing function for a small oscillation, a two-sided damper of C_d / 2
(:func:`smooth_plant`); the kick validation (:mod:`slcli.analysis.kick_validation`) runs the real
eq. 11 plant.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from slcli.analysis.state_layout import StateLayout
from slcli.control.allocation import AllocationGeometry, AllocationResult
from slcli.control.capabilities import Capability, declares
from slcli.control.geometric import GeometricGains
from slcli.control.interfaces import LoadController, ReferencePreview
from slcli.errors import ConfigError
from slcli.model.cable import DAMPING_STRETCHING_ONLY, DAMPING_WHILE_TAUT
from slcli.model.faults import no_faults
from slcli.model.params import PlantParams
from slcli.scenario.trajectory import ReferencePoint
from slcli.sim.kernel import DIVERGENCE_REASONS, OK, KernelInputs, LogBuffers, Scratch, advance
from slcli.sim.period import KernelCall, control_period
from slcli.sim.system import System


class AnalysisError(RuntimeError):
    """The loop has no trim here, or it cannot be analysed as it is built (one line)."""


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
        code, _, body = advance(*KernelCall(tables)(0, self.steps, 0, forces_world))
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
