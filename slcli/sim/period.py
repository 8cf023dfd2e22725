"""One allocation period T_opt of the control stack, and the ways a run ends.

Each period: the load state -> the load controller's wrench F_CG (eq. 12-16) -> the allocation
in the load frame (eq. 17-22) -> cable forces in the world frame, held while one call of the
compiled kernel (:func:`slcli.sim.kernel.advance`) runs the period's physics steps with the
quadrotor controllers (eq. 23-34). :func:`slcli.sim.loop.simulate` and the closed-loop analysis
(:class:`slcli.analysis.period_map.PeriodMap`) both step through :func:`control_period` and
:class:`KernelCall`.

A run ends at the scenario's end or at the first :class:`Ending` one of the checks below
returns; each names its :class:`EndReason`.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from slcli.control.allocation import AllocationGeometry, AllocationResult, SolveStatus
from slcli.control.capabilities import Capability, declares
from slcli.control.interfaces import ForcePlanner, HorizonSolver, LoadState, ReferencePreview
from slcli.model.frames import load_frame
from slcli.model.state import OMEGA, POS, QUAT, VEL
from slcli.scenario.faults import FaultEvent
from slcli.sim.faults import FaultRuntime
from slcli.sim.kernel import DIVERGENCE_REASONS, OK, KernelInputs
from slcli.sim.system import System


def load_state(x: np.ndarray, rotation: np.ndarray) -> LoadState:
    return LoadState(
        x[POS : POS + 3].copy(),
        x[VEL : VEL + 3].copy(),
        x[QUAT : QUAT + 4].copy(),
        x[OMEGA : OMEGA + 3].copy(),
        rotation,
    )


def control_period(
    system: System,
    x: np.ndarray,
    preview: ReferencePreview,
    dt_s: float,
    team: np.ndarray | None = None,
    *,
    plans: bool | None = None,
) -> tuple[LoadState, np.ndarray, AllocationResult, np.ndarray]:
    """One allocation period: load state -> wrench F_CG (eq. 12-16) -> allocation in the load
    frame (eq. 17-22) -> cable forces in the world frame. Returns (state, wrench, result, F).

    ``team``: indices of the cables the allocation may use (all when None). ``plans``:
    :func:`plans_forces` of ``system`` (None: asked here), for a caller that steps many periods
    of one system and knows it already."""
    frame = load_frame(x, system.controller_plant.quad_attachment_m)
    state = load_state(x, frame[0])
    if plans_forces(system) if plans is None else plans:  # team rebuilds are refused up front
        planner = cast(ForcePlanner, system.allocator)
        result = planner.plan(state, preview, dt_s, frame[1])
        return state, planner.wrench_command.copy(), result, result.forces_body_N @ frame[0].T
    wrench = system.load_controller.wrench(state, preview, dt_s)
    result, forces_world = allocate_world(system, x, wrench, frame, team)
    return state, wrench, result, forces_world


def plans_forces(system: System) -> bool:
    """Whether the allocator plans the forces itself (:data:`Capability.FORCE_PLAN`), so that
    the load controller is not used."""
    return declares(system.allocator, Capability.FORCE_PLAN)


def horizon_solver(system: System) -> HorizonSolver | None:
    """The plugin of the period that solves an MPC (:data:`Capability.HORIZON_SOLVE`): the
    force planner, else the load controller; None when neither does."""
    controller = system.allocator if plans_forces(system) else system.load_controller
    if not declares(controller, Capability.HORIZON_SOLVE):
        return None
    return cast(HorizonSolver, controller)


def preview_steps(system: System) -> int:
    """How many reference samples the period's controller reads."""
    if plans_forces(system):
        return cast(ForcePlanner, system.allocator).preview_steps
    return system.load_controller.preview_steps


def reset_controllers(system: System) -> None:
    """Load controller (or force planner) on the design plant, allocation on the whole team."""
    system.load_controller.reset(system.controller_plant)
    if plans_forces(system):
        cast(ForcePlanner, system.allocator).reset_model(system.controller_plant)
    system.allocator.reset(team_geometry(system))


def allocate_world(
    system: System,
    x: np.ndarray,
    wrench: np.ndarray,
    frame: tuple[np.ndarray, np.ndarray] | None = None,
    team: np.ndarray | None = None,
) -> tuple[AllocationResult, np.ndarray]:
    """Load wrench (F world, M body) -> allocation in the load frame -> forces in world frame.

    ``frame`` is ``load_frame(x, ...)`` when the caller has it already. With ``team`` (cable
    indices) only those cables are allocated; the others get zero force.
    """
    load_rot, offsets = (
        frame if frame is not None else load_frame(x, system.controller_plant.quad_attachment_m)
    )
    wrench_body = np.concatenate([load_rot.T @ wrench[:3], wrench[3:]])
    members = offsets if team is None else offsets[team]
    if system.terrain is None:
        result = system.allocator.allocate(wrench_body, members)
    else:  # quadrotor clearance rows over the terrain (slcli.control.clearance)
        rows = system.terrain.clearance_rows(x[POS : POS + 3], load_rot, members.shape[0])
        result = system.allocator.allocate(wrench_body, members, rows)
    if team is not None:
        forces = np.zeros_like(offsets)
        forces[team] = result.forces_body_N
        result.forces_body_N = forces
    return result, result.forces_body_N @ load_rot.T


def team_geometry(system: System) -> AllocationGeometry:
    """The allocation's geometry of the whole team, from the design model (with one terrain
    clearance row per quadrotor when there is terrain)."""
    model = system.controller_plant
    extra_rows = 0 if system.terrain is None else model.n_quadrotors
    return AllocationGeometry(
        model.load_attachment_m, model.cable_length_m, model.cable_stiffness_Npm, extra_rows
    )


def rebuild_team(system: System, x: np.ndarray, team: np.ndarray, forces_world: np.ndarray) -> None:
    """G (eq. 18-19), its null space, the separation pairs and the constraint rows for the
    cables in ``team`` (indices), warm-started from the forces they carry now."""
    p = system.controller_plant  # the allocation knows the design model
    extra_rows = 0 if system.terrain is None else team.size
    system.allocator.reset(
        AllocationGeometry(
            p.load_attachment_m[team],
            p.cable_length_m[team],
            p.cable_stiffness_Npm,
            extra_rows,
            None if system.faults is None else system.faults.min_tension_after_N,
        )
    )
    load_rot = load_frame(x, p.quad_attachment_m)[0]
    system.allocator.warm_start(forces_world[team] @ load_rot)


class KernelCall:
    """The arguments of :func:`~slcli.sim.kernel.advance` for a range of steps of ``tables``
    (whose per-step rows begin at step 0) with the held forces:
    ``advance(*call(start, stop, log_row, allocated_force))``.

    One argument list per run whose per-period entries are rewritten in place: a new record
    each period (``tables._replace``) costs more than the period's slices. The list returned is
    the same object every call, valid until the next."""

    def __init__(self, tables: KernelInputs) -> None:
        self.tables = tables
        self._args: list[Any] = list(tables)

    def __call__(
        self, start: int, stop: int, log_row: int, allocated_force: np.ndarray
    ) -> list[Any]:
        tables, args = self.tables, self._args
        args[_ALLOCATED_FORCE] = allocated_force
        args[_DESIRED_VELOCITY] = tables.desired_velocity[start:stop]
        args[_DESIRED_ACCELERATION] = tables.desired_acceleration[start:stop]
        args[_DISTURBANCE] = tables.disturbance[start:stop]
        args[_WIND] = tables.wind[start:stop]
        args[_FIRST_STEP] = start
        args[_LOG_ROW] = log_row
        return args


(
    _ALLOCATED_FORCE, _DESIRED_VELOCITY, _DESIRED_ACCELERATION, _DISTURBANCE, _WIND,
    _FIRST_STEP, _LOG_ROW,
) = (
    KernelInputs._fields.index(name)
    for name in (
        "allocated_force", "desired_velocity", "desired_acceleration", "disturbance", "wind",
        "first_step", "log_row",
    )
)  # fmt: skip


class EndReason(enum.Enum):
    """Why a run ended; :attr:`status` is the summary's ``status``."""

    SCENARIO_END = "scenario_end"
    POSITION_ERROR = "position_error"
    KERNEL_LIMIT = "kernel_limit"  # a divergence limit of the compiled kernel (tilt, ground, ...)
    BELOW_TERRAIN = "below_terrain"
    TEAM_LOST = "team_lost"  # a fault left cables that cannot carry the load
    ALLOCATION_FAILING = "allocation_failing"
    INTERRUPTED = "interrupted"

    @property
    def status(self) -> str:
        return _STATUS[self]


_STATUS = {
    EndReason.SCENARIO_END: "ok",
    EndReason.POSITION_ERROR: "diverged",
    EndReason.KERNEL_LIMIT: "diverged",
    EndReason.BELOW_TERRAIN: "diverged",
    EndReason.TEAM_LOST: "infeasible",
    EndReason.ALLOCATION_FAILING: "infeasible",
    EndReason.INTERRUPTED: "interrupted",
}


@dataclass(frozen=True)
class Ending:
    reason: EndReason
    message: str  # the summary's ``status_reason``
    end_step: int  # the physics step the run's state belongs to

    @property
    def status(self) -> str:
        return self.reason.status


def team_ending(
    runtime: FaultRuntime, system: System, detected: list[FaultEvent], t_s: float, step: int
) -> Ending | None:
    """A fault detected this period leaves a team that cannot carry the load."""
    reason = runtime.team_reason(system.controller_plant.load_attachment_m, detected)
    if not reason:
        return None
    return Ending(EndReason.TEAM_LOST, f"{reason} at t={t_s:.3f} s", step)


def position_ending(
    reference_m: np.ndarray, position_m: np.ndarray, limit_m: float, t_s: float, step: int
) -> Ending | None:
    """The load farther than ``limit_m`` from its reference."""
    offset = reference_m - position_m
    error = math.sqrt(offset @ offset)  # np.linalg.norm's own sum for a vector, without its checks
    if error <= limit_m:
        return None
    message = f"position error {error:.3g} m beyond {limit_m} m at t={t_s:.3f} s"
    return Ending(EndReason.POSITION_ERROR, message, step)


def failing_since(result: AllocationResult, since_s: float | None, t_s: float) -> float | None:
    """When the allocation began to fail or relax its constraints without a break (None: it
    solves now)."""
    if not (result.failed or result.status == SolveStatus.RELAXED):
        return None
    return t_s if since_s is None else since_s


def allocation_ending(
    since_s: float | None, t_s: float, limit_s: float, step: int
) -> Ending | None:
    """The allocation failing or relaxed for ``limit_s`` without a break."""
    if since_s is None or t_s - since_s < limit_s:
        return None
    message = f"allocation failed or relaxed its constraints continuously since t={since_s:.3f} s"
    return Ending(EndReason.ALLOCATION_FAILING, message, step)


def interrupt_ending(should_stop: Callable[[], bool], t_s: float, step: int) -> Ending | None:
    """A stop was asked for (SIGINT/SIGTERM)."""
    if not should_stop():
        return None
    return Ending(EndReason.INTERRUPTED, f"interrupted at t={t_s:.3f} s", step)


def kernel_ending(code: int, end_step: int, body: int, dt_s: float) -> Ending | None:
    """A divergence limit the kernel found at ``end_step`` (``body`` -1: the load)."""
    if code == OK:
        return None
    who = "load" if body < 0 else f"quadrotor {body}"
    message = f"{DIVERGENCE_REASONS[code]} ({who}) at t={end_step * dt_s:.3f} s"
    return Ending(EndReason.KERNEL_LIMIT, message, end_step)


def terrain_ending(system: System, x: np.ndarray, step: int) -> Ending | None:
    """A body under the terrain (checked once per allocation period)."""
    below = "" if system.terrain is None else system.terrain.violation(x, system.plant.n_quadrotors)
    if not below:
        return None
    message = f"{below} at t={step * system.settings.dt_s:.3f} s"
    return Ending(EndReason.BELOW_TERRAIN, message, step)
