"""The multi-rate fixed-step loop: plant -> load controller -> allocation -> quadrotor control.

Every allocation period T_opt the driver reads the load state, asks the load controller for the
wrench F_CG (eq. 12-16), splits it between the cables (eq. 17-22) and holds the result while the
compiled kernel runs the physics steps with the geometric controllers (eq. 23-34): one
:mod:`slcli.sim.period`. The run starts from the hover trim of one allocation (report §5) and
ends at the scenario duration or at the first :class:`~slcli.sim.period.Ending` (divergence, an
allocation that stays infeasible, a team a fault left unable to carry the load, an interrupt).
"""

from __future__ import annotations

import bisect
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from tqdm import tqdm

from slcli.control.allocation import AllocationResult
from slcli.control.capabilities import Capability, declares
from slcli.control.interfaces import (
    DisturbanceEstimator,
    HorizonSolver,
    LinearGain,
    LoadController,
    ReferencePreview,
)
from slcli.model.rotation import matrices_to_euler, quaternions_to_matrices, rotation_angle
from slcli.model.state import LOAD_SIZE, OMEGA, POS, QUAD_SIZE, QUAT, ROTORS, VEL, state_size
from slcli.scenario.trajectory import Reference
from slcli.scenario.wind import NoWind
from slcli.sim.compile_ahead import CompileAhead
from slcli.sim.faults import FaultRuntime
from slcli.sim.kernel import (
    COMPILE_ESTIMATE_S,
    OK,
    KernelInputs,
    LogBuffers,
    Scratch,
    advance,
    compiled_overload,
    kernel_cached,
    record_final_sample,
)
from slcli.sim.period import (
    Ending,
    EndReason,
    KernelCall,
    allocation_ending,
    control_period,
    failing_since,
    horizon_solver,
    interrupt_ending,
    kernel_ending,
    plans_forces,
    position_ending,
    preview_steps,
    rebuild_team,
    reset_controllers,
    team_ending,
    terrain_ending,
)
from slcli.sim.runlog import RunLog, quadrotor_pairs
from slcli.sim.system import System
from slcli.sim.trim import hover_trim

# tqdm's default lock includes a multiprocessing semaphore in every process that draws a bar; a
# sweep worker stopped at the sweep's end leaks it ("resource_tracker: ... leaked semaphore").
# One process's bars need only a thread lock.
tqdm.set_lock(threading.RLock())


@dataclass
class Outcome:
    """How a run ended, with its history."""

    status: str  # ok | diverged | infeasible | interrupted
    status_reason: str
    log: RunLog
    lqr_gain: np.ndarray | None  # the load controller's linear gain; None: a design without one
    sim_time_s: float
    #: the loop and the log, from the kernel's machine code on: a first run's compile (or a
    #: cache load) is not the simulation's speed, so the real-time factor leaves it out
    wall_time_s: float


def linear_gain(controller: LoadController) -> np.ndarray | None:
    """The gain of a design that declares :data:`Capability.LINEAR_GAIN`, else None."""
    if not declares(controller, Capability.LINEAR_GAIN):
        return None
    return np.asarray(cast(LinearGain, controller).gain)


def ground_height(system: System) -> Callable[[float, float], float]:
    """The ground z(x, y) a falling vehicle lands on: the terrain, or flat ground at z = 0."""
    if system.terrain is None:
        return lambda x_m, y_m: 0.0
    surface = system.terrain.surface
    return lambda x_m, y_m: float(np.asarray(surface.height(np.array([x_m]), np.array([y_m])))[0])


@dataclass
class Run:
    """One run between its set-up and its log: the tables, the state and what is recorded."""

    system: System
    steps_per_period: int
    n_steps: int
    n_periods: int
    reference: Reference  # one row per period, plus the load controller's preview past the end
    preview_steps: int  # the reference samples the period's controller reads
    plans: bool  # the allocator plans the forces (plans_forces), fixed for the run
    #: the kernel's inputs; per-step rows for the whole run (``allocated_force``: the trim's)
    tables: KernelInputs
    runtime: FaultRuntime
    wrench: np.ndarray  # of the present period (the trim's before the first)
    result: AllocationResult
    held_N: np.ndarray  # (n, 3) world forces the kernel holds over the present period
    team: np.ndarray | None = None  # the cable indices the allocation uses; None: all
    failing_since_s: float | None = None
    #: the load controller when it declares Capability.DISTURBANCE_ESTIMATE, else None
    estimator: DisturbanceEstimator | None = None
    #: the period's MPC (Capability.HORIZON_SOLVE), whose solve time is recorded; None: none
    solver: HorizonSolver | None = None
    wrenches: np.ndarray = field(init=False)
    allocated: np.ndarray = field(init=False)
    alloc_results: list[AllocationResult] = field(default_factory=list)
    #: each control_period's wall time, the first ``n_controlled`` entries (the first period
    #: holds the trim's allocation and has none)
    control_time_us: np.ndarray = field(init=False)
    mpc_solve_time_us: np.ndarray = field(init=False)  # the MPC's share, as control_time_us
    n_controlled: int = 0
    kernel_call: KernelCall = field(init=False)  # the kernel's arguments for a range of steps
    #: ``tables.log_steps`` as a list: bisecting it is a few times cheaper than np.searchsorted
    log_steps: list[int] = field(init=False)

    def __post_init__(self) -> None:
        n = self.system.plant.n_quadrotors
        self.wrenches = np.zeros((self.n_periods, 6))
        self.allocated = np.zeros((self.n_periods, n, 3))
        self.control_time_us = np.zeros(self.n_periods)
        self.mpc_solve_time_us = np.zeros(self.n_periods)
        self.kernel_call = KernelCall(self.tables)
        self.log_steps = self.tables.log_steps.tolist()

    def preview(self, period: int) -> ReferencePreview:
        return ReferencePreview(self.reference, period, self.preview_steps)


def set_up(system: System) -> Run:
    """The run's tables (reference, disturbance, wind at every step), the controllers reset, the
    hover trim of one allocation at the initial pose (report §5) and the log buffers."""
    p, s = system.plant, system.settings
    n = p.n_quadrotors
    model = system.controller_plant  # the controllers' nominal design
    gains = system.quad_controller.gains()
    steps_per_period = round(s.allocation_period_s / s.dt_s)
    n_steps = round(s.duration_s / s.dt_s)
    n_periods = -(-n_steps // steps_per_period)  # the last period may be cut short
    step_times = np.arange(n_steps) * s.dt_s
    # the quadrotor controllers read the load's desired motion every step (eq. 23), the load
    # controller its reference preview at the start of each period
    step_reference = system.trajectory.sample(step_times)
    samples, plans = preview_steps(system), plans_forces(system)
    period_times = np.arange(n_periods + samples - 1) * steps_per_period * s.dt_s
    reference = system.trajectory.sample(period_times)
    ground = None if system.terrain is None else system.terrain.surface.height
    wind = system.wind.sample(
        step_times, step_reference.position_m, step_reference.velocity_mps, ground
    )
    reset_controllers(system)

    x = np.zeros(state_size(n))
    x[POS : POS + 3] = system.initial_position_m
    x[QUAT : QUAT + 4] = system.initial_quaternion_wxyz
    preview = ReferencePreview(reference, 0, samples)
    for _ in range(3):  # the cable offsets depend on the trimmed attitudes: allocate, trim, again
        _, wrench, result, forces_world = control_period(system, x, preview, 0.0, plans=plans)
        x, attitude_integral = hover_trim(
            p, gains, system.initial_position_m, system.initial_quaternion_wxyz, forces_world,
            system.allocator.model_offsets, system.quad_controller.trim_integral,
        )  # fmt: skip

    log_steps = log_sample_steps(n_steps, s.dt_s, s.log_rate_hz)
    n_samples = log_steps.size
    log = LogBuffers(
        np.zeros((n_samples, x.size)),
        np.zeros((n_samples, n, 5)),
        np.zeros((n_samples, n)),
        np.zeros((n_samples, 3)),
    )
    runtime = FaultRuntime(system.faults, n, s.dt_s, ground_height(system))
    tables = KernelInputs(
        x=x,
        p=p,
        model=model,
        gains=gains,
        limits=s.limits,
        allocated_force=forces_world,
        attitude_integral=attitude_integral,
        desired_velocity=np.ascontiguousarray(step_reference.velocity_mps),
        desired_acceleration=np.ascontiguousarray(step_reference.acceleration_mps2),
        disturbance=np.ascontiguousarray(system.disturbance.sample(step_times)),
        wind=np.ascontiguousarray(wind),
        dt_s=s.dt_s,
        first_step=0,
        log_steps=log_steps,
        log_row=0,
        log=log,
        scratch=Scratch(np.zeros((6, x.size)), np.zeros((n, 4))),
        faults=runtime.flags,
    )
    estimator = (
        cast(DisturbanceEstimator, system.load_controller)
        if declares(system.load_controller, Capability.DISTURBANCE_ESTIMATE)
        else None
    )
    return Run(
        system, steps_per_period, n_steps, n_periods, reference, samples, plans, tables, runtime,
        wrench, result, forces_world, estimator=estimator, solver=horizon_solver(system),
    )  # fmt: skip


def bind_kernel(run: Run, ahead: CompileAhead, should_stop: Callable[[], bool]) -> Any:
    """The kernel's machine code for this run's argument types (compiled or loaded first)."""
    if not kernel_cached() and run.system.settings.progress:
        print(
            f"slcli: compiling the simulation kernels (first run only, ~{COMPILE_ESTIMATE_S} s)",
            file=sys.stderr,
            flush=True,
        )
    # with an empty cache: this process's share of the compile, then the forked child's
    ahead.finish(should_stop, run.tables)
    # zero steps: compiles (or loads) the kernel before the progress bar's clock starts
    warm_up = tuple(run.kernel_call(0, 0, 0, run.tables.allocated_force))
    advance(*warm_up)
    # every period passes the same objects, or arrays made the same way (the held forces: a
    # fresh C-ordered float64 (n, 3) product; rows of C-ordered tables): the same types
    return compiled_overload(advance, warm_up)


def begin_period(run: Run, period: int, should_stop: Callable[[], bool]) -> Ending | None:
    """The control side of period ``period``: faults detected, the control period (eq. 12-22)
    and its records; the first ending found, if any."""
    system, runtime, s = run.system, run.runtime, run.system.settings
    x, forces_world = run.tables.x, run.held_N
    if run.estimator is not None and period > 0:  # the kernel holds F_i - d_i, not F_i
        forces_world = run.allocated[period - 1]
        run.estimator.observe(x, s.allocation_period_s)
    first = period * run.steps_per_period
    t_s = first * s.dt_s
    detected = runtime.detect(t_s, x)
    if detected:  # the allocation learns which cables are gone
        if ending := team_ending(runtime, system, detected, t_s, first):
            return ending
        run.team = np.flatnonzero(runtime.team)
        rebuild_team(system, x, run.team, forces_world)
    if period > 0:
        start = time.perf_counter()
        state, run.wrench, run.result, candidate = control_period(
            system, x, run.preview(period), s.allocation_period_s, run.team, plans=run.plans
        )
        run.control_time_us[run.n_controlled] = (time.perf_counter() - start) * 1e6
        if run.solver is not None:
            run.mpc_solve_time_us[run.n_controlled] = run.solver.solve_time_us
        run.n_controlled += 1
        if not run.result.failed:
            forces_world = candidate
        reference_m = run.reference.position_m[period]
        limit_m = s.max_position_error_m
        if ending := position_ending(reference_m, state.position_m, limit_m, t_s, first):
            return ending
    run.failing_since_s = failing_since(run.result, run.failing_since_s, t_s)
    run.alloc_results.append(run.result)
    run.wrenches[period] = run.wrench
    run.allocated[period] = forces_world
    if run.estimator is not None:
        forces_world = run.estimator.held_forces(forces_world)
    run.held_N = forces_world
    if ending := allocation_ending(run.failing_since_s, t_s, s.infeasible_after_s, first):
        return ending
    return interrupt_ending(should_stop, t_s, first)


def physics_period(run: Run, physics: Any, period: int) -> Ending | None:
    """The physics steps of period ``period`` with the held forces (eq. 1-11, 23-34), split at
    fault onsets; a divergence or a body under the terrain ends the run."""
    tables, runtime = run.tables, run.runtime
    first = period * run.steps_per_period
    last = min(first + run.steps_per_period, run.n_steps)
    for start, stop in runtime.segments(first, last):
        runtime.begin(start, tables.x)
        log_row = bisect.bisect_left(run.log_steps, start)  # the first sample at or after start
        code, done, body = physics(*run.kernel_call(start, stop, log_row, run.held_N))
        if code != OK:
            break
    runtime.update_landing(tables.x)
    return kernel_ending(code, start + done, body, tables.dt_s) or terrain_ending(
        run.system, tables.x, last
    )


def run_periods(run: Run, physics: Any, should_stop: Callable[[], bool]) -> Ending:
    """Every period in turn, to the scenario's end or the first ending."""
    bar = tqdm(
        total=run.n_periods,
        desc=run.system.scenario,
        unit="period",
        delay=2.0,
        leave=False,
        disable=not run.system.settings.progress,
    )
    try:
        for period in range(run.n_periods):
            if ending := begin_period(run, period, should_stop):
                return ending
            ending = physics_period(run, physics, period)
            bar.update(1)
            if ending:
                return ending
    finally:
        bar.close()
    return Ending(EndReason.SCENARIO_END, "", run.n_steps)


def close_log(run: Run, ending: Ending) -> RunLog:
    """The final sample (the state at the ending's step closes the log; the rows before it are
    on the log grid, and ``log_steps`` ends with n_steps >= end_step, so the row exists) and
    the run's history."""
    system, tables = run.system, run.tables
    log_steps, end_step = tables.log_steps, ending.end_step
    final_row = int(np.searchsorted(log_steps, end_step))
    last_step = min(end_step, run.n_steps - 1)
    record_final_sample(
        tables.x, tables.p, tables.disturbance[last_step], tables.wind[last_step], tables.log,
        final_row, tables.scratch, tables.faults, tables.dt_s,
    )  # fmt: skip
    sample_steps = log_steps[: final_row + 1].copy()
    sample_steps[-1] = end_step
    still_air = isinstance(system.wind, NoWind)
    runlog = build_runlog(
        system, tables.log, final_row + 1, sample_steps, run.steps_per_period, run.wrenches,
        run.allocated, run.alloc_results,
        None if still_air else tables.wind[np.minimum(sample_steps, run.n_steps - 1)],
    )  # fmt: skip
    runlog.faults, runlog.reconfigured_time_s = run.runtime.events, run.runtime.reconfigured_time_s
    runlog.control_time_us = run.control_time_us[: run.n_controlled].copy()
    if run.solver is not None:
        runlog.mpc_solve_time_us = run.mpc_solve_time_us[: run.n_controlled].copy()
    return runlog


def simulate(
    system: System,
    should_stop: Callable[[], bool] = lambda: False,
) -> Outcome:
    """Run the scenario of ``system`` and return its outcome (never raises on divergence)."""
    p, s, gains = system.plant, system.settings, system.quad_controller.gains()
    with CompileAhead(p, system.controller_plant, gains, s.limits) as ahead:
        run = set_up(system)  # the compile child (a cold cache) runs meanwhile
        physics = bind_kernel(run, ahead, should_stop)
    wall_start = time.perf_counter()
    ending = run_periods(run, physics, should_stop)
    log = close_log(run, ending)
    return Outcome(
        ending.status,
        ending.message,
        log,
        None if run.plans else linear_gain(system.load_controller),
        float(ending.end_step * s.dt_s),
        time.perf_counter() - wall_start,
    )


def log_sample_steps(n_steps: int, dt_s: float, rate_hz: float) -> np.ndarray:
    """The physics steps whose states are logged: the step nearest to each tick k / ``rate_hz``
    (k = 0, 1, ... up to the run's end), then the last step ``n_steps`` if it is not a tick.

    The log keeps exactly ``rate_hz`` on average: a rate that does not divide the physics rate
    1/``dt_s`` (60 Hz at 1 kHz) logs at steps 0, 17, 33, 50, ... (each within dt/2 of its tick)
    instead of at a rounded rate. Requires ``rate_hz`` <= 1/``dt_s`` (one sample per step at most).
    """
    steps_per_sample = 1.0 / (rate_hz * dt_s)
    if abs(steps_per_sample - round(steps_per_sample)) < 1e-9 * steps_per_sample:
        steps_per_sample = float(round(steps_per_sample))  # a divisor: an exact integer stride
    n_ticks = int(np.floor(n_steps / steps_per_sample + 1e-9)) + 1
    ticks = np.floor(np.arange(n_ticks) * steps_per_sample + 0.5).astype(np.int64)
    ticks = ticks[ticks <= n_steps]
    return ticks if ticks[-1] == n_steps else np.append(ticks, np.int64(n_steps))


def build_runlog(
    system: System,
    log: LogBuffers,
    n_rows: int,
    sample_steps: np.ndarray,
    steps_per_period: int,
    wrenches: np.ndarray,
    allocated: np.ndarray,
    alloc_results: list[AllocationResult],
    wind_mps: np.ndarray | None = None,
) -> RunLog:
    """Turn the kernel's raw log rows into a RunLog with derived quantities (``wind_mps``: the
    air velocity at the log samples, None in still air)."""
    p, dt = system.plant, system.settings.dt_s
    n = p.n_quadrotors
    t = sample_steps * dt
    state = log.state[:n_rows]
    quads = np.stack(
        [state[:, LOAD_SIZE + QUAD_SIZE * i : LOAD_SIZE + QUAD_SIZE * (i + 1)] for i in range(n)],
        axis=1,
    )
    load_q = state[:, QUAT : QUAT + 4]
    load_rot = quaternions_to_matrices(load_q)
    ref = system.trajectory.sample(t)
    attitude_error = rotation_angle(np.matmul(load_rot.transpose(0, 2, 1), ref.rotation))
    quad_pos = quads[:, :, POS : POS + 3]
    pairs = quadrotor_pairs(n)
    separation = np.stack(
        [np.linalg.norm(quad_pos[:, i] - quad_pos[:, j], axis=1) for i, j in pairs], axis=1
    )
    n_events = len(alloc_results)
    alloc_times: np.ndarray = np.arange(n_events) * (steps_per_period * dt)
    period_of_sample = np.minimum(sample_steps // steps_per_period, max(n_events - 1, 0))
    runlog = RunLog(
        t_s=t,
        load_position_m=state[:, POS : POS + 3].copy(),
        load_velocity_mps=state[:, VEL : VEL + 3].copy(),
        load_quaternion_wxyz=load_q.copy(),
        load_angular_velocity_radps=state[:, OMEGA : OMEGA + 3].copy(),
        load_acceleration_mps2=log.load_accel[:n_rows].copy(),
        load_euler_rad=matrices_to_euler(load_rot),
        desired_position_m=ref.position_m,
        desired_velocity_mps=ref.velocity_mps,
        desired_acceleration_mps2=ref.acceleration_mps2,
        desired_euler_rad=ref.euler_rad,
        position_error_m=ref.position_m - state[:, POS : POS + 3],
        attitude_error_rad=attitude_error,
        quad_position_m=quad_pos.copy(),
        quad_velocity_mps=quads[:, :, VEL : VEL + 3].copy(),
        quad_quaternion_wxyz=quads[:, :, QUAT : QUAT + 4].copy(),
        quad_angular_velocity_radps=quads[:, :, OMEGA : OMEGA + 3].copy(),
        rotor_speed_radps=quads[:, :, ROTORS : ROTORS + 4].copy(),
        thrust_N=log.thrust_N[:n_rows].copy(),
        cable_tension_N=log.cable[:n_rows, :, 3].copy(),
        cable_stretch_m=log.cable[:n_rows, :, 4].copy(),
        cable_force_on_load_N=log.cable[:n_rows, :, 0:3].copy(),
        wrench_command=wrenches[period_of_sample],
        allocated_force_N=allocated[period_of_sample],
        separation_m=separation,
        alloc_t_s=alloc_times,
        qp_status=np.array([int(r.status) for r in alloc_results], dtype=np.int64),
        qp_iterations=np.array([r.iterations for r in alloc_results], dtype=np.int64),
        qp_solve_time_us=np.array([r.solve_time_us for r in alloc_results], dtype=float),
        qp_failed=np.array([r.failed for r in alloc_results], dtype=bool),
        load_size_m=system.load_size_m,
        load_attachment_m=p.load_attachment_m,
        quad_attachment_m=p.quad_attachment_m,
        cable_length_m=p.cable_length_m,
        rotor_arm_m=system.rotor_arm_m,
        safety_distance_m=float(system.allocator.safety_distance_m),
        scenario=system.scenario,
        terrain=system.terrain,
        height_agl_m=system.trajectory.height_agl_m,
        clearance_binding=np.array([r.extra_active for r in alloc_results], dtype=np.int64),
        wind_velocity_mps=wind_mps,
    )
    return runlog
