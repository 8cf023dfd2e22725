"""Summary metrics of a run with faults (docs/results/faults.md); all None without faults.

* ``fault_time_s``: the first fault; ``reconfigured_time_s``: the (last) allocation rebuild;
* ``post_fault_pos_err_max_m``, ``post_fault_att_err_max_deg``: largest load errors from the
  first fault on;
* ``post_fault_separation_min_m``: closest pair of the vehicles that stay in the team;
* ``post_fault_tension_max_N``: largest tension of the cables still attached;
* ``fault_clearance_min_m``: closest approach, after its fault, of a vehicle that left the team
  (falling or holding) to the load box and to the other vehicles' c.g.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from slcli.model.rotation import quaternions_to_matrices
from slcli.sim.runlog import RunLog

FAULT_KEYS = (
    "fault_time_s",
    "reconfigured_time_s",
    "post_fault_pos_err_max_m",
    "post_fault_att_err_max_deg",
    "post_fault_separation_min_m",
    "post_fault_tension_max_N",
    "fault_clearance_min_m",
)


def distance_to_box(
    points_m: np.ndarray, box_position_m: np.ndarray, box_q_wxyz: np.ndarray, size_m: np.ndarray
) -> np.ndarray:
    """Distance (N,) of world points (N, 3) to a box at poses (N, 3), (N, 4); 0 inside."""
    rot = quaternions_to_matrices(np.asarray(box_q_wxyz, dtype=float))  # logged unit quaternions
    local = np.einsum("nji,nj->ni", rot, points_m - box_position_m)  # R^T (p - x)
    half = 0.5 * np.asarray(size_m, dtype=float)
    return np.asarray(np.linalg.norm(np.maximum(np.abs(local) - half, 0.0), axis=1))


def fault_metrics(log: RunLog) -> dict[str, Any]:
    """The FAULT_KEYS of ``log`` (None each when the run has no fault)."""
    t0 = log.fault_time_s
    if t0 is None:
        return dict.fromkeys(FAULT_KEYS)
    after = log.t_s >= t0 - 1e-9
    if not after.any():
        return {"fault_time_s": t0, **dict.fromkeys(FAULT_KEYS[1:])}
    lost = log.lost()
    staying = np.flatnonzero(~lost)
    pairs = [k for k, (i, j) in enumerate(log.pairs) if not lost[i] and not lost[j]]
    attached = ~log.cable_gone()[after]
    tension = log.cable_tension_N[after][attached]
    clearance = []
    for event in log.faults:
        if not event.removes_cable:
            continue
        since = log.t_s >= event.time_s - 1e-9
        quad = log.quad_position_m[since, event.quad]
        clearance.append(
            distance_to_box(
                quad,
                log.load_position_m[since],
                log.load_quaternion_wxyz[since],
                log.load_size_m,
            ).min()
        )
        others = [i for i in staying if i != event.quad]
        if others:
            gaps = log.quad_position_m[since][:, others] - quad[:, None, :]
            clearance.append(np.linalg.norm(gaps, axis=2).min())
    return {
        "fault_time_s": t0,
        "reconfigured_time_s": log.reconfigured_time_s,
        "post_fault_pos_err_max_m": float(
            np.linalg.norm(log.position_error_m[after], axis=1).max()
        ),
        "post_fault_att_err_max_deg": float(np.degrees(log.attitude_error_rad[after]).max()),
        "post_fault_separation_min_m": (
            float(log.separation_m[after][:, pairs].min()) if pairs and staying.size else None
        ),
        "post_fault_tension_max_N": float(tension.max()) if tension.size else None,
        "fault_clearance_min_m": float(min(clearance)) if clearance else None,
    }
