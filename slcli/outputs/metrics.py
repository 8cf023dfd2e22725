"""Summary metrics of a run: the summary.json contract (docs/reference/metrics.md lists it)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from slcli.control.allocation import SolveStatus
from slcli.outputs.fault_metrics import fault_metrics
from slcli.outputs.terrain_track import terrain_metrics
from slcli.sim.runlog import RunLog


def separation_violation_pct(separation_m: ArrayLike, safety_distance_m: float) -> np.ndarray:
    """100 max(0, d_s - d) / d_s for each distance d: how far a pair is inside the safety
    distance, in percent of it (``separation_violation_max_pct`` is the largest)."""
    shortfall = np.maximum(0.0, safety_distance_m - np.asarray(separation_m, dtype=float))
    return 100.0 * shortfall / max(safety_distance_m, 1e-12)


def settling_time(t_s: np.ndarray, error_m: np.ndarray, tolerance_m: float) -> float | None:
    """Earliest time after which the error stays within tolerance; None when the run ends
    outside it (it never settles). A non-finite error counts as outside."""
    outside = np.nonzero(~(error_m <= tolerance_m))[0]
    if outside.size == 0:
        return float(t_s[0])
    last = outside[-1]
    if last == t_s.size - 1:
        return None
    return float(t_s[last + 1])


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2))) if x.size else 0.0


def wind_speed_rms(log: RunLog) -> float:
    """RMS over the log samples of the wind speed |w| at the load (0 in still air)."""
    wind = log.wind_velocity_mps
    return 0.0 if wind is None else _rms(np.linalg.norm(wind, axis=1))


def summarize(
    log: RunLog,
    *,
    status: str,
    status_reason: str,
    sim_time_s: float,
    wall_time_s: float,
    max_thrust_N: float,
    settling_tolerance_m: float,
    lqr_gain: np.ndarray | None,
    cfg_hash: str,
) -> dict[str, Any]:
    """The flat summary.json object; non-finite values become null (JSON has no NaN), and a run
    that ended ``ok`` with one is ``diverged`` (its reason names the metrics)."""
    pos_err = np.linalg.norm(log.position_error_m, axis=1)
    att_err_deg = np.degrees(log.attitude_error_rad)
    sample_dt = float(np.median(np.diff(log.t_s))) if log.t_s.size > 1 else 0.0
    slack = np.any(log.cable_tension_N <= 0.0, axis=1)
    separation = log.separation_m
    if separation.size:
        violation = separation_violation_pct(separation, log.safety_distance_m)
        separation_min, violation_max = float(separation.min()), float(violation.max())
    else:
        separation_min, violation_max = 0.0, 0.0
    solve_times = log.qp_solve_time_us
    settling = settling_time(log.t_s, pos_err, settling_tolerance_m)
    summary: dict[str, Any] = {
        "status": status,
        "status_reason": status_reason,
        "scenario": log.scenario,
        "n_quadrotors": log.n_quadrotors,
        "sim_time_s": sim_time_s,
        "wall_time_s": wall_time_s,
        "realtime_factor": sim_time_s / wall_time_s if wall_time_s > 0 else 0.0,
        "pos_err_rms_m": _rms(pos_err),
        "pos_err_max_m": float(pos_err.max()),
        "pos_err_final_m": float(pos_err[-1]),
        "att_err_rms_deg": _rms(att_err_deg),
        "att_err_max_deg": float(att_err_deg.max()),
        "att_err_final_deg": float(att_err_deg[-1]),
        "settling_time_s": settling,
        "settled": settling is not None,
        "separation_min_m": separation_min,
        "separation_violation_max_pct": violation_max,
        "cable_tension_min_N": float(log.cable_tension_N.min()),
        "cable_tension_max_N": float(log.cable_tension_N.max()),
        "cable_slack_time_s": float(slack.sum() * sample_dt),
        "thrust_max_N": float(log.thrust_N.max()),
        "thrust_ratio_max": float(log.thrust_N.max() / max_thrust_N),
        "qp_solves": int(log.qp_status.size),
        "qp_failures": int(log.qp_failed.sum()),
        "qp_relaxed": int(np.sum(log.qp_status == SolveStatus.RELAXED)),
        "qp_solve_time_median_us": float(np.median(solve_times)) if solve_times.size else 0.0,
        "control_time_median_us": (
            float(np.median(log.control_time_us)) if log.control_time_us.size else 0.0
        ),
        "mpc_solve_time_median_us": (
            None
            if log.mpc_solve_time_us is None or not log.mpc_solve_time_us.size
            else float(np.median(log.mpc_solve_time_us))
        ),
        **terrain_metrics(log),  # agl_err_*, clearance_min_*, clearance_binding_periods
        "wind_speed_rms_mps": wind_speed_rms(log),
        **fault_metrics(log),  # fault_time_s, post_fault_*, fault_clearance_min_m
        "cable_force_final_N": log.cable_force_on_load_N[-1].tolist(),
        "lqr_gain": None if lqr_gain is None else np.asarray(lqr_gain).tolist(),
        "config_hash": cfg_hash,
    }
    non_finite = [key for key, value in summary.items() if _has_non_finite(value)]
    if non_finite and status == "ok":  # NaN without a divergence check noticing: say so
        summary["status"] = "diverged"
        summary["status_reason"] = f"non-finite {', '.join(non_finite)}"
    return {k: _finite(v) for k, v in summary.items()}


def _finite(value: Any) -> Any:
    """Non-finite metrics (a run that diverged to NaN) become JSON null, never NaN; in lists too
    (the final cable forces, the gain), which would otherwise make summary.json unwritable."""
    if isinstance(value, list):
        return [_finite(v) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return value


def _has_non_finite(value: Any) -> bool:
    if isinstance(value, list):
        return any(_has_non_finite(v) for v in value)
    return isinstance(value, float) and not math.isfinite(value)
