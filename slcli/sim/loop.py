"""The multi-rate fixed-step loop: plant -> load controller -> allocation -> quadrotor control.

Every allocation period T_opt the driver reads the load state, asks the load controller for the
wrench F_CG (eq. 12-16), splits it between the cables (eq. 17-22) and holds the result while the
compiled kernel runs the physics steps with the geometric controllers (eq. 23-34). The run starts
from the hover trim of one allocation (report §5) and ends at the scenario duration, at the first
sign of divergence, when the allocation stays infeasible, or when it is interrupted.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from slcli.control.allocation import AllocationGeometry, AllocationResult, SolveStatus
from slcli.control.lqr import LoadState
from slcli.model.frames import load_frame
from slcli.model.rotation import matrices_to_euler, quaternions_to_matrices, rotation_angle
from slcli.model.state import LOAD_SIZE, OMEGA, POS, QUAD_SIZE, QUAT, ROTORS, VEL, state_size
from slcli.scenario.trajectory import ReferencePoint
from slcli.scenario.wind import NoWind
from slcli.sim.compile_ahead import CompileAhead
from slcli.sim.faults import FaultRuntime
from slcli.sim.kernel import (
    COMPILE_ESTIMATE_S,
    DIVERGENCE_REASONS,
    OK,
    LogBuffers,
    Scratch,
    advance,
    compiled_overload,
    kernel_cached,
    record_final_sample,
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
    lqr_gain: np.ndarray
    sim_time_s: float
    wall_time_s: float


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
    ref: ReferencePoint,
    dt_s: float,
    team: np.ndarray | None = None,
) -> tuple[LoadState, np.ndarray, AllocationResult, np.ndarray]:
    """One allocation period: load state -> wrench F_CG (eq. 12-16) -> allocation in the load
    frame (eq. 17-22) -> cable forces in the world frame. Returns (state, wrench, result, F).

    ``team``: indices of the cables the allocation may use (all when None; issue 17)."""
    frame = load_frame(x, system.controller_plant.quad_attachment_m)
    state = load_state(x, frame[0])
    wrench = system.load_controller.wrench(state, ref, dt_s)
    result, forces_world = allocate_world(system, x, wrench, frame, team)
    return state, wrench, result, forces_world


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
    else:  # issue 7: quadrotor clearance rows over the terrain (slcli.control.clearance)
        rows = system.terrain.clearance_rows(x[POS : POS + 3], load_rot, members.shape[0])
        result = system.allocator.allocate(wrench_body, members, rows)
    if team is not None:
        forces = np.zeros_like(offsets)
        forces[team] = result.forces_body_N
        result.forces_body_N = forces
    return result, result.forces_body_N @ load_rot.T


def rebuild_team(system: System, x: np.ndarray, team: np.ndarray, forces_world: np.ndarray) -> None:
    """Issue 17: G (eq. 18-19), its null space, the separation pairs and the constraint rows
    for the cables in ``team`` (indices), warm-started from the forces they carry now."""
    p = system.controller_plant  # the allocation knows the design model (issue 16)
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


def ground_height(system: System) -> Callable[[float, float], float]:
    """The ground z(x, y) a falling vehicle lands on: the terrain, or flat ground at z = 0."""
    if system.terrain is None:
        return lambda x_m, y_m: 0.0
    surface = system.terrain.surface
    return lambda x_m, y_m: float(np.asarray(surface.height(np.array([x_m]), np.array([y_m])))[0])


def simulate(
    system: System,
    should_stop: Callable[[], bool] = lambda: False,
) -> Outcome:
    """Run the scenario of ``system`` and return its outcome (never raises on divergence)."""
    wall_start = time.perf_counter()
    p, s = system.plant, system.settings
    n = p.n_quadrotors
    model = system.controller_plant  # the controllers' nominal design (issue 16)
    gains = system.quad_controller.gains()
    with CompileAhead(p, model, gains, s.limits) as ahead:  # forks a compile child if cold
        steps_per_period = round(s.allocation_period_s / s.dt_s)
        n_steps = round(s.duration_s / s.dt_s)
        n_periods = -(-n_steps // steps_per_period)  # the last period may be cut short
        step_times = np.arange(n_steps) * s.dt_s
        # the quadrotor controllers read the load's desired motion every step (eq. 23), the load
        # controller its full reference at the start of each period
        step_reference = system.trajectory.sample(step_times)
        desired_velocity = np.ascontiguousarray(step_reference.velocity_mps)
        desired_acceleration = np.ascontiguousarray(step_reference.acceleration_mps2)
        reference = system.trajectory.sample(step_times[::steps_per_period])
        disturbance = np.ascontiguousarray(system.disturbance.sample(step_times))
        ground = None if system.terrain is None else system.terrain.surface.height
        wind = np.ascontiguousarray(
            system.wind.sample(
                step_times, step_reference.position_m, step_reference.velocity_mps, ground
            )
        )

        system.load_controller.reset(model)
        extra_rows = 0 if system.terrain is None else n  # terrain clearance, one row per quadrotor
        system.allocator.reset(
            AllocationGeometry(
                model.load_attachment_m, model.cable_length_m, model.cable_stiffness_Npm, extra_rows
            )
        )

        # Hover trim from one allocation at the initial pose (report §5).
        x = np.zeros(state_size(n))
        x[POS : POS + 3] = system.initial_position_m
        x[QUAT : QUAT + 4] = system.initial_quaternion_wxyz
        # the cable offsets depend on the trimmed attitudes: allocate, trim, again
        for _ in range(3):
            _, wrench, result, forces_world = control_period(system, x, reference.at(0), 0.0)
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
        scratch = Scratch(np.zeros((6, x.size)), np.zeros((n, 4)))
        runtime = FaultRuntime(system.faults, n, s.dt_s, ground_height(system))
        faults = runtime.flags
        # the cable indices the allocation uses; None: all (no fault yet)
        team: np.ndarray | None = None
        wrenches = np.zeros((n_periods, 6))
        allocated = np.zeros((n_periods, n, 3))
        alloc_results: list[AllocationResult] = []
        status, reason, end_step = "ok", "", n_steps
        failing_since: float | None = None

        if not kernel_cached() and s.progress:
            print(
                "slcli: compiling the simulation kernels "
                f"(first run only, ~{COMPILE_ESTIMATE_S} s)",
                file=sys.stderr,
                flush=True,
            )
        # with an empty cache: this process's share of the compile, then the forked child's
        ahead.finish(
            should_stop, x, p, model, gains, forces_world, log, scratch, faults,
        )  # fmt: skip
        # zero steps: compiles (or loads) the kernel before the progress bar's clock starts
        warm_up = (
            x, p, model, gains, s.limits, forces_world, attitude_integral, desired_velocity[:0],
            desired_acceleration[:0], disturbance[:0], wind[:0], s.dt_s, 0, log_steps, 0, log,
            scratch, faults,
        )  # fmt: skip
        advance(*warm_up)
        # every period passes the same objects, or arrays made the same way (the held forces: a
        # fresh C-ordered float64 (n, 3) product; rows of C-ordered tables): the same types
        physics = compiled_overload(advance, warm_up)
    bar = tqdm(
        total=n_periods,
        desc=system.scenario,
        unit="period",
        delay=2.0,
        leave=False,
        disable=not s.progress,
    )
    for period in range(n_periods):
        first = period * steps_per_period
        t_s = first * s.dt_s
        detected = runtime.detect(t_s, x)
        if detected:  # issue 17: the allocation learns which cables are gone
            reason = runtime.team_reason(model.load_attachment_m, detected)
            if reason:
                status, reason, end_step = "infeasible", f"{reason} at t={t_s:.3f} s", first
                break
            team = np.flatnonzero(runtime.team)
            rebuild_team(system, x, team, forces_world)
        if period > 0:
            state, wrench, result, candidate = control_period(
                system, x, reference.at(period), s.allocation_period_s, team
            )
            if not result.failed:
                forces_world = candidate
            error = float(np.linalg.norm(reference.position_m[period] - state.position_m))
            if error > s.max_position_error_m:
                status, reason, end_step = (
                    "diverged",
                    f"position error {error:.3g} m beyond {s.max_position_error_m} m "
                    f"at t={t_s:.3f} s",
                    first,
                )
                break
        if not (result.failed or result.status == SolveStatus.RELAXED):
            failing_since = None
        elif failing_since is None:
            failing_since = t_s
        alloc_results.append(result)
        wrenches[period] = wrench
        allocated[period] = forces_world
        if failing_since is not None and t_s - failing_since >= s.infeasible_after_s:
            status = "infeasible"
            reason = (
                f"allocation failed or relaxed its constraints continuously since "
                f"t={failing_since:.3f} s"
            )
            end_step = first
            break
        if should_stop():
            status, reason, end_step = "interrupted", f"interrupted at t={t_s:.3f} s", first
            break
        last = min(first + steps_per_period, n_steps)
        for start, stop in runtime.segments(first, last):  # split at fault onsets (issue 17)
            runtime.begin(start, x)
            code, done, body = physics(
                x, p, model, gains, s.limits, forces_world, attitude_integral,
                desired_velocity[start:stop], desired_acceleration[start:stop],
                disturbance[start:stop], wind[start:stop], s.dt_s, start, log_steps,
                int(np.searchsorted(log_steps, start)), log, scratch, faults,
            )  # fmt: skip
            if code != OK:
                break
        runtime.update_landing(x)
        bar.update(1)
        if code != OK:
            end_step = start + done
            who = "load" if body < 0 else f"quadrotor {body}"
            status = "diverged"
            reason = f"{DIVERGENCE_REASONS[code]} ({who}) at t={end_step * s.dt_s:.3f} s"
            break
        below = "" if system.terrain is None else system.terrain.violation(x, n)
        if below:  # issue 7: a body under the terrain, checked once per allocation period
            status, reason, end_step = "diverged", f"{below} at t={last * s.dt_s:.3f} s", last
            break
    bar.close()
    # Final sample: the state at end_step closes the log (rows before it are on the log grid;
    # log_steps ends with n_steps >= end_step, so the row exists).
    final_row = int(np.searchsorted(log_steps, end_step))
    last_step = min(end_step, n_steps - 1)
    record_final_sample(
        x, p, disturbance[last_step], wind[last_step], log, final_row, scratch, faults, s.dt_s
    )
    sample_steps = log_steps[: final_row + 1].copy()
    sample_steps[-1] = end_step
    still_air = isinstance(system.wind, NoWind)
    runlog = build_runlog(
        system, log, final_row + 1, sample_steps, steps_per_period, wrenches, allocated,
        alloc_results, None if still_air else wind[np.minimum(sample_steps, n_steps - 1)],
    )  # fmt: skip
    runlog.faults, runlog.reconfigured_time_s = runtime.events, runtime.reconfigured_time_s
    return Outcome(
        status,
        reason,
        runlog,
        np.asarray(system.load_controller.gain),
        float(end_step * s.dt_s),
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
