"""The run's summary: summary.json (README "summary.json") and the table printed after a run."""

from __future__ import annotations

from typing import Any

from slcli.outputs.metrics import summarize
from slcli.sim.loop import Outcome
from slcli.sim.system import System


def summary_for(
    outcome: Outcome, system: System, wall_time_s: float, cfg_hash: str
) -> dict[str, Any]:
    """The summary.json object of a finished simulation of ``system``."""
    return summarize(
        outcome.log,
        status=outcome.status,
        status_reason=outcome.status_reason,
        sim_time_s=outcome.sim_time_s,
        wall_time_s=wall_time_s,
        max_thrust_N=system.max_thrust_N,
        settling_tolerance_m=system.settling_tolerance_m,
        lqr_gain=outcome.lqr_gain,
        cfg_hash=cfg_hash,
    )


TABLE_KEYS = (
    ("status", "status"),
    ("sim_time_s", "sim time [s]"),
    ("realtime_factor", "real-time factor"),
    ("pos_err_rms_m", "pos err RMS [m]"),
    ("pos_err_final_m", "pos err final [m]"),
    ("att_err_final_deg", "att err final [deg]"),
    ("settling_time_s", "settling time [s]"),
    ("separation_min_m", "min separation [m]"),
    ("separation_violation_max_pct", "max separation violation [%]"),
    ("cable_tension_min_N", "min tension [N]"),
    ("thrust_ratio_max", "max thrust ratio"),
    ("qp_failures", "QP failures"),
    ("qp_solve_time_median_us", "QP median [us]"),
)
#: Shown after TABLE_KEYS when the run had a fault (issue 17).
FAULT_TABLE_KEYS = (
    ("fault_time_s", "fault at [s]"),
    ("reconfigured_time_s", "team rebuilt at [s]"),
    ("post_fault_pos_err_max_m", "post-fault max pos err [m]"),
    ("post_fault_att_err_max_deg", "post-fault max att err [deg]"),
    ("post_fault_separation_min_m", "post-fault min separation [m]"),
    ("fault_clearance_min_m", "lost vehicle clearance [m]"),
)

#: What a null value means in the table, where "-" (no value) would say too little.
NULL_SHOWN = {"settling_time_s": "never (outside the tolerance at the end)"}


def format_table(summary: dict[str, Any]) -> str:
    rows = TABLE_KEYS + (FAULT_TABLE_KEYS if summary.get("fault_time_s") is not None else ())
    width = max(len(label) for _, label in rows)
    lines = [f"scenario {summary['scenario']}: {summary['status_reason'] or 'completed'}"]
    for key, label in rows:
        value = summary[key]
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        if value is None:
            shown = NULL_SHOWN.get(key, "-")
        lines.append(f"  {label:<{width}}  {shown}")
    return "\n".join(lines)
