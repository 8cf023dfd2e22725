"""Measurements on one run log for the report's claims (§5): windows, separation violation,
errors, settling, decay, cable angles, the §5.3 force change, and the ideal point-mass load
(eq. 38) the notes compare the §5.3 excursion with."""

from __future__ import annotations

import math

import numpy as np
import scipy.signal

from slcli.analysis.report_evidence import DISTURBANCE_TIME_S
from slcli.control.reach import predicted_position
from slcli.model.rotation import quaternions_to_matrices
from slcli.outputs.metrics import separation_violation_pct, settling_time
from slcli.sim.runlog import RunLog


def window(log: RunLog, start_s: float = -math.inf, end_s: float = math.inf) -> np.ndarray:
    return (log.t_s >= start_s) & (log.t_s < end_s)


def violation_pct(log: RunLog, start_s: float = -math.inf, end_s: float = math.inf) -> float:
    """Largest separation violation 100 max(0, d_s - d_ij) / d_s in the window [%]."""
    mask = window(log, start_s, end_s)
    if not mask.any():
        return math.nan
    return float(separation_violation_pct(log.separation_m[mask], log.safety_distance_m).max())


def rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if values.size else math.nan


def attitude_error_deg(log: RunLog) -> np.ndarray:
    return np.degrees(log.attitude_error_rad)


def position_error_m(log: RunLog) -> np.ndarray:
    return np.linalg.norm(log.position_error_m, axis=1)


def acceleration_mps2(log: RunLog) -> np.ndarray:
    return np.linalg.norm(log.load_acceleration_mps2, axis=1)


def settle_time_s(log: RunLog) -> float:
    """First time after which the load stays within 1 cm and 0.5° of its reference (inf when
    the run ends outside either)."""
    t_pos = settling_time(log.t_s, position_error_m(log), 0.01)
    t_att = settling_time(log.t_s, attitude_error_deg(log), 0.5)
    return math.inf if t_pos is None or t_att is None else max(t_pos, t_att)


def decay_ratio(series: np.ndarray, log: RunLog, start_s: float, tail_s: float = 5.0) -> float:
    """RMS over the last ``tail_s`` seconds over the peak after ``start_s``."""
    peak = float(series[window(log, start_s)].max())
    tail = rms(series[window(log, log.t_s[-1] - tail_s)])
    return tail / peak if peak > 0 else 0.0


def cable_angle_deg(log: RunLog, forces_world: np.ndarray) -> np.ndarray:
    """(N, n) angle of each force from the load's z axis."""
    w, x, y, z = log.load_quaternion_wxyz.T
    axis = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)
    magnitude = np.maximum(np.linalg.norm(forces_world, axis=2), 1e-12)
    cosine = np.einsum("nij,nj->ni", forces_world, axis) / magnitude
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


def steady_wrench_change_N(log: RunLog) -> tuple[np.ndarray, float]:
    """(mean commanded force over the last 5 s minus that of the 5 s before the step, the
    largest standard deviation of the commanded force over the last 5 s)."""
    force = log.wrench_command[:, :3]
    before = force[window(log, DISTURBANCE_TIME_S - 5.0, DISTURBANCE_TIME_S)].mean(axis=0)
    tail = force[window(log, log.t_s[-1] - 5.0)]
    return tail.mean(axis=0) - before, float(tail.std(axis=0).max())


def point_mass_peak_m(
    mass_kg: float, drag_Nspm: float, kp: float, kv: float, ki: float, step_N: float
) -> float:
    """Peak excursion of an ideal point-mass load (no cables, instant forces) under
    F = K_p e + K_v de/dt + K_pI int e for a step ``step_N`` smoothed by H_f (eq. 38)."""
    filt = np.array([1.0, 21.0, 225.0])
    loop = np.array([mass_kg, drag_Nspm + kv, kp, ki])  # s X (m s^2 + (A + K_v) s + K_p) + K_pI X
    system = scipy.signal.lti([225.0 * step_N, 0.0], np.polymul(filt, loop))
    t = np.linspace(0.0, 35.0, 7001)
    _, x = scipy.signal.step(system, T=t)
    return float(np.max(np.abs(x)))


def predicted_separation_m(log: RunLog, row: int, stiffness_Npm: float) -> float:
    """Closest pair of the quadrotor positions P_i that the allocation held at log row ``row``
    predicted from its forces (world frame, with the quadrotors' offsets as they were)."""
    load_rot = quaternions_to_matrices(log.load_quaternion_wxyz[row])
    quad_rot = quaternions_to_matrices(log.quad_quaternion_wxyz[row])
    positions = [
        np.asarray(
            predicted_position(
                tuple(log.load_position_m[row] + load_rot @ log.load_attachment_m[i]),
                tuple(log.allocated_force_N[row, i]),
                tuple(quad_rot[i] @ log.quad_attachment_m[i]),
                float(log.cable_length_m[i]),
                stiffness_Npm,
            )[0]
        )
        for i in range(log.n_quadrotors)
    ]
    return min(float(np.linalg.norm(positions[i] - positions[j])) for i, j in log.pairs)
