"""The trim of the closed loop: the fixed point z* = Phi(z*) of the period map.

Newton's method on the loop with the allocation's active set frozen
(:class:`slcli.analysis.frozen_allocation.FrozenActiveSetAllocator`), the active set re-identified
at each new trim until it stays the same. That the real allocator converges to the frozen map is
checked at the trim (the real allocator, warm-started, reproduces the frozen forces).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slcli.analysis.frozen_allocation import FrozenActiveSetAllocator
from slcli.analysis.period_map import AnalysisError, PeriodMap, jacobian
from slcli.control.capabilities import Capability, declares
from slcli.control.interfaces import ConstrainedAllocator
from slcli.errors import ConfigError
from slcli.model.frames import load_frame
from slcli.model.rotation import matrix_to_quaternion
from slcli.model.state import POS, QUAT
from slcli.sim.period import allocate_world, load_state
from slcli.sim.trim import hover_trim

#: Rows of h(F) <= 0 within this of zero at the trim bind (m for separation, N for forces).
ACTIVE_TOLERANCE = 1e-6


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
        start = (
            ""
            if declares(phi.controller, Capability.INTEGRAL_STATE)
            else " (from the load controller's state after reset: it declares no integral_state)"
        )
        raise AnalysisError(
            f"no trim: Newton's method left a residual of {residual:.3g} finite-difference steps "
            f"after {iterations} iterations{start}"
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
