"""The compiled inner loop: physics steps with quadrotor control between allocation updates.

The Python driver (slcli.sim.loop) calls :func:`advance` once per allocation period T_opt;
inside it, every physics step runs the geometric controller of each quadrotor (eq. 23-34) on the
held allocation, then one RK4 step of the plant (eq. 1-11), checks for divergence and records
log samples. Nothing here allocates memory: all buffers come in from the driver.

The controller sees ``model``, the plant it was designed for; the physics runs ``p``, the plant
as it is. They are the same object unless a study draws the plant's parameters.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba.core.dispatcher import Dispatcher

from slcli.control.geometric import FEEDFORWARD_LOAD, GeometricGains, geometric_control
from slcli.model.dynamics import cable_state_oriented, cable_stretch_oriented, rk4_step
from slcli.model.faults import FaultFlags
from slcli.model.params import PlantParams
from slcli.model.quadrotor import degraded_rotor_wrench
from slcli.model.rotation import kernel_jit, quat_to_matrix
from slcli.model.state import OMEGA, POS, QUAT, VEL, quad_base, quat, rotor_speeds

OK = 0
NONFINITE = 1
QUAD_TILT = 2
LOAD_TILT = 3
BELOW_GROUND = 4
CABLE_OVERSTRETCH = 5
DIVERGENCE_REASONS = {
    NONFINITE: "non-finite state",
    QUAD_TILT: "quadrotor tilt beyond limit",
    LOAD_TILT: "load tilt beyond limit",
    BELOW_GROUND: "body below the ground",
    CABLE_OVERSTRETCH: "cable stretch beyond limit",
}


class DivergenceLimits(NamedTuple):
    max_quad_tilt_cos: float  # cos of the largest allowed angle between body z and world z
    max_load_tilt_cos: float
    ground_height_m: float
    max_cable_stretch_m: float


class LogBuffers(NamedTuple):
    """Log samples, one row per entry of the run's ``log_steps`` (see slcli.sim.loop)."""

    state: np.ndarray  # (N, state size)
    cable: np.ndarray  # (N, n, 5): force on load xyz (world), tension, stretch
    thrust_N: np.ndarray  # (N, n)
    load_accel: np.ndarray  # (N, 3)


class Scratch(NamedTuple):
    work: np.ndarray  # (6, state size) RK4 slopes k1..k4 and the stage state
    rotor_command: np.ndarray  # (n, 4)


@kernel_jit
def record_sample(
    x: np.ndarray, p: PlantParams, log: LogBuffers, row: int, faults: FaultFlags
) -> None:
    """Store state, cable forces and rotor thrusts in log row ``row``; the load acceleration
    comes from the next RK4 step's first slope (:func:`record_acceleration`)."""
    for j in range(x.size):
        log.state[row, j] = x[j]
    load_rot = quat_to_matrix(quat(x, QUAT))
    for i in range(p.load_attachment_m.shape[0]):
        b = quad_base(i)
        quad_rot = quat_to_matrix(quat(x, b + QUAT))
        force, tension, stretch = cable_state_oriented(x, p, i, load_rot, quad_rot)
        attached = faults.cable_attached[i]
        log.cable[row, i, 0] = attached * force[0]
        log.cable[row, i, 1] = attached * force[1]
        log.cable[row, i, 2] = attached * force[2]
        log.cable[row, i, 3] = attached * tension
        log.cable[row, i, 4] = stretch
        e = faults.rotor_efficiency
        efficiency = (e[i, 0], e[i, 1], e[i, 2], e[i, 3])
        log.thrust_N[row, i] = degraded_rotor_wrench(p.mixer, rotor_speeds(x, b), efficiency)[3]


@kernel_jit
def record_acceleration(log: LogBuffers, row: int, scratch: Scratch) -> None:
    """The load acceleration of log row ``row`` after an RK4 step from its state: the step's
    first slope k1 (``scratch.work[0]``) is eq. 1-11 at that state, exactly what a second
    evaluation would give (one inlined copy of system_rhs fewer to compile: ~6 s)."""
    for k in range(3):
        log.load_accel[row, k] = scratch.work[0, VEL + k]


def record_final_sample(
    x: np.ndarray,
    p: PlantParams,
    disturbance: np.ndarray,
    wind: np.ndarray,
    log: LogBuffers,
    row: int,
    scratch: Scratch,
    faults: FaultFlags,
    dt_s: float,
) -> None:
    """The log row of the run's last state: as in :func:`advance`, the acceleration from the
    first slope of an RK4 step from it (taken on a copy of the state)."""
    record_sample(x, p, log, row, faults)
    rk4_step(x.copy(), p, scratch.rotor_command, disturbance, wind, faults, dt_s, scratch.work)
    record_acceleration(log, row, scratch)


@kernel_jit
def check_divergence(
    x: np.ndarray, p: PlantParams, limits: DivergenceLimits, faults: FaultFlags
) -> tuple[int, int]:
    """(reason code, body index; -1 for the load) of the first violated limit, or (OK, -1).

    A quadrotor whose rotors are off or whose cable is gone is no longer held to the
    tilt and cable limits; it cannot go below the ground (it lands, :func:`land_free_falls`).
    """
    finite = True
    for j in range(x.size):
        finite &= math.isfinite(x[j])  # no early exit: this loop vectorises
    if not finite:
        return NONFINITE, -1
    if x[POS + 2] < limits.ground_height_m:
        return BELOW_GROUND, -1
    _qw, qx, qy, _qz = x[QUAT], x[QUAT + 1], x[QUAT + 2], x[QUAT + 3]
    if 1.0 - 2.0 * (qx * qx + qy * qy) < limits.max_load_tilt_cos:
        return LOAD_TILT, -1
    load_rot = quat_to_matrix(quat(x, QUAT))
    for i in range(p.load_attachment_m.shape[0]):
        b = quad_base(i)
        if x[b + POS + 2] < limits.ground_height_m:
            return BELOW_GROUND, i
        if faults.rotors_off[i] or faults.cable_attached[i] == 0.0:
            continue
        qx, qy = x[b + QUAT + 1], x[b + QUAT + 2]
        if 1.0 - 2.0 * (qx * qx + qy * qy) < limits.max_quad_tilt_cos:
            return QUAD_TILT, i
        quad_rot = quat_to_matrix(quat(x, b + QUAT))
        if cable_stretch_oriented(x, p, i, load_rot, quad_rot) > limits.max_cable_stretch_m:
            return CABLE_OVERSTRETCH, i
    return OK, -1


@kernel_jit
def hold_forces(
    x: np.ndarray,
    p: PlantParams,
    gains: GeometricGains,
    faults: FaultFlags,
    v_des: tuple[float, float, float],
    a_des: tuple[float, float, float],
    allocated_force: np.ndarray,
) -> None:
    """Force command of each held quadrotor (cable broken): K_p (p_hold - p) - K_d v,
    less the load-motion feed-forward that eq. 23 adds, so that F_des = m g e_z + PD."""
    kp, kd = faults.hold_gains[0], faults.hold_gains[1]
    feedforward = 1.0 if gains.feedforward == FEEDFORWARD_LOAD else 0.0
    for i in range(faults.hold.size):
        if not faults.hold[i]:
            continue
        b = quad_base(i)
        for a in range(3):
            allocated_force[i, a] = (
                kp * (faults.hold_position_m[i, a] - x[b + POS + a])
                - kd * x[b + VEL + a]
                - feedforward * (p.quad_drag_Nspm[a] * v_des[a] + p.quad_mass_kg * a_des[a])
            )


@kernel_jit
def land_free_falls(x: np.ndarray, faults: FaultFlags) -> None:
    """A released quadrotor with its rotors off that reaches its landing height stops there."""
    for i in range(faults.landed.size):
        if faults.landed[i] or not faults.rotors_off[i] or faults.cable_attached[i] != 0.0:
            continue
        b = quad_base(i)
        if x[b + POS + 2] <= faults.landing_height_m[i]:
            faults.landed[i] = 1
            x[b + POS + 2] = faults.landing_height_m[i]
            for a in range(3):
                x[b + VEL + a] = 0.0
                x[b + OMEGA + a] = 0.0


class KernelInputs(NamedTuple):
    """Everything :func:`advance` reads, one field per argument in its order: ``advance(*inputs)``.

    The driver (slcli.sim.period) fills it once per run and replaces the per-period fields
    (:class:`slcli.sim.period.KernelCall`); a new kernel input is one field here and one
    parameter of :func:`advance` (a test checks that the two agree).
    """

    x: np.ndarray  # the closed-loop plant state (slcli.model.state), advanced in place
    p: PlantParams  # the plant as it is
    model: PlantParams  # the plant the quadrotor controllers were designed for
    gains: GeometricGains
    limits: DivergenceLimits
    allocated_force: np.ndarray  # (n, 3) [N] world frame, held over the period
    attitude_integral: np.ndarray  # (n, 3) [rad s] e_RI of eq. 34, advanced in place
    desired_velocity: np.ndarray  # (steps, 3) [m/s] the load's, eq. 23
    desired_acceleration: np.ndarray  # (steps, 3) [m/s^2]
    disturbance: np.ndarray  # (steps, 6) [N, N m] F, M world
    wind: np.ndarray  # (steps, 3) [m/s] air velocity, world
    dt_s: float
    first_step: int  # the global step of row 0 of the tables
    log_steps: np.ndarray  # sorted global steps, one per row of ``log``
    log_row: int  # the first entry of ``log_steps`` >= ``first_step``
    log: LogBuffers
    scratch: Scratch
    faults: FaultFlags


@kernel_jit
def advance(
    x: np.ndarray,
    p: PlantParams,
    model: PlantParams,
    gains: GeometricGains,
    limits: DivergenceLimits,
    allocated_force: np.ndarray,
    attitude_integral: np.ndarray,
    desired_velocity: np.ndarray,
    desired_acceleration: np.ndarray,
    disturbance: np.ndarray,
    wind: np.ndarray,
    dt_s: float,
    first_step: int,
    log_steps: np.ndarray,
    log_row: int,
    log: LogBuffers,
    scratch: Scratch,
    faults: FaultFlags,
) -> tuple[int, int, int]:
    """Run ``len(desired_velocity)`` physics steps from global step ``first_step``.

    Rows k of ``desired_velocity``, ``desired_acceleration`` (the load's, eq. 23),
    ``disturbance`` (F, M world) and ``wind`` (air velocity, world) belong to step
    ``first_step + k``. ``log_steps`` (sorted global steps, one per row of ``log``) says which
    states are recorded; ``log_row`` is the first of its entries >= ``first_step``. Returns
    (status, steps completed, index of the offending body) where status is OK or a divergence
    code.
    ``faults`` (slcli.model.faults) are read every step; a held quadrotor's row of
    ``allocated_force`` is overwritten by its position-hold force.
    """
    n_steps = desired_velocity.shape[0]
    row = log_row
    for k in range(n_steps):
        step = first_step + k
        v_des = (desired_velocity[k, 0], desired_velocity[k, 1], desired_velocity[k, 2])
        a_des = (desired_acceleration[k, 0], desired_acceleration[k, 1], desired_acceleration[k, 2])
        hold_forces(x, model, gains, faults, v_des, a_des, allocated_force)
        geometric_control(
            x,
            model,
            gains,
            allocated_force,
            v_des,
            a_des,
            attitude_integral,
            dt_s,
            scratch.rotor_command,
        )
        for i in range(faults.rotors_off.size):
            if faults.rotors_off[i]:
                for j in range(4):
                    scratch.rotor_command[i, j] = 0.0
        recording = row < log_steps.shape[0] and log_steps[row] == step
        if recording:
            record_sample(x, p, log, row, faults)
        rk4_step(x, p, scratch.rotor_command, disturbance[k], wind[k], faults, dt_s, scratch.work)
        if recording:
            record_acceleration(log, row, scratch)
            row += 1
        land_free_falls(x, faults)
        status, body = check_divergence(x, p, limits, faults)
        if status != OK:
            return status, k + 1, body
    return OK, n_steps, -1


#: Compiling the kernel and the compiled helpers it reaches into an empty numba cache: ~6 s on
#: the 2-core reference machine, shared with a forked child (slcli.sim.compile_ahead; ~13 s on
#: one core): a cold run 8.2 s whole process, a warm one 2.1 s (docs/developer/performance.md);
#: later runs load the machine code from the cache.
COMPILE_ESTIMATE_S = 10


def compiled_overload(dispatcher: Any, args: tuple[Any, ...]) -> Any:
    """The machine code ``dispatcher`` runs for exactly the types of ``args``, callable without
    numba's per-call type dispatch (for :func:`advance`'s 18 arguments, seven of them named
    tuples: ~11 -> ~3 us a call, once per allocation period); ``dispatcher`` itself if it has no
    overload of these exact types or is no numba dispatcher (JIT off, a wrapper). Every later
    call must pass arguments of the same types: the machine code does not check them."""
    if not isinstance(dispatcher, Dispatcher):
        return dispatcher
    compiled: Any = dispatcher.overloads.get(tuple(dispatcher.typeof_pyval(v) for v in args))
    return dispatcher if compiled is None else compiled.entry_point


def kernel_cached() -> bool:
    """Whether numba's on-disk cache holds machine code of :func:`advance` for its current
    source (False: the first call compiles). Reads numba's cache index through its private API;
    when that is not as expected the answer is True (no message rather than a wrong one)."""
    if advance.overloads:  # compiled (or loaded) in this process already
        return True
    try:
        cache: Any = getattr(advance, "_cache")  # noqa: B009  (numba's private FunctionCache)
        return bool(cache._cache_file._load_index())  # {} when missing or stale
    except Exception:
        return True
