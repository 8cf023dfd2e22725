"""summary.json metrics against values worked out by hand on the synthetic run log.

The synthetic log (``make_runlog``: 2 s at 100 Hz, 201 samples) has known closed forms, edited
here where a metric needs a feature (a step in the error, slack samples, failed QPs); each
expected value below is derived in its comment, not computed by slcli.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from slcli.control.allocation import SolveStatus
from slcli.outputs.metrics import summarize
from slcli.outputs.summary import format_table

MAX_THRUST_N = 11.9


def _summary(log: Any, **overrides: Any) -> dict[str, Any]:
    settings: dict[str, Any] = dict(
        status="ok", status_reason="", sim_time_s=2.0, wall_time_s=0.5,
        max_thrust_N=MAX_THRUST_N, settling_tolerance_m=0.01, lqr_gain=np.eye(6, 12),
        cfg_hash="abc",
    )  # fmt: skip
    settings.update(overrides)
    return summarize(log, **settings)


def test_error_tension_thrust_and_timing_metrics_by_hand(make_runlog: Any) -> None:
    log = make_runlog()
    # position error (0.01, 0.01, 0.01) m everywhere but the last sample (0.03, 0.04, 0): |e| is
    # 0.01 sqrt(3) on 200 samples and 0.05 m on the last.
    log.position_error_m[-1] = (0.03, 0.04, 0.0)
    log.control_time_us = np.array([300.0, 100.0, 250.0, 200.0])  # the control periods' costs
    summary = _summary(log)
    small = 0.01 * math.sqrt(3.0)
    assert summary["pos_err_final_m"] == pytest.approx(0.05, rel=1e-12)
    assert summary["pos_err_max_m"] == pytest.approx(0.05, rel=1e-12)
    assert summary["pos_err_rms_m"] == pytest.approx(
        math.sqrt((200 * small**2 + 0.05**2) / 201), rel=1e-12
    )
    # attitude error 0.001 rad = 0.0572958 deg everywhere
    for key in ("att_err_rms_deg", "att_err_max_deg", "att_err_final_deg"):
        assert summary[key] == pytest.approx(math.degrees(0.001), rel=1e-12)
    # tension 1.4 + 0.1 sin t on t = 0, 0.01, ..., 2: min 1.4 at t = 0, max at t = 1.57 s
    assert summary["cable_tension_min_N"] == pytest.approx(1.4, rel=1e-12)
    assert summary["cable_tension_max_N"] == pytest.approx(1.4 + 0.1 * math.sin(1.57), rel=1e-12)
    assert summary["cable_slack_time_s"] == 0.0
    # thrust 6 N on every rotor set against 11.9 N
    assert summary["thrust_max_N"] == 6.0
    assert summary["thrust_ratio_max"] == pytest.approx(6.0 / 11.9, rel=1e-12)
    assert summary["realtime_factor"] == pytest.approx(4.0, rel=1e-12)
    assert summary["qp_solves"] == 41 and summary["qp_failures"] == 0
    assert summary["qp_relaxed"] == 0 and summary["qp_solve_time_median_us"] == 60.0
    assert summary["control_time_median_us"] == 225.0
    assert summary["mpc_solve_time_median_us"] is None  # no MPC in the loop: null, not 0
    assert summary["n_quadrotors"] == 3 and summary["scenario"] == "synthetic"


def test_mpc_solve_time_is_the_median_of_the_mpc_share(make_runlog: Any) -> None:
    """The MPC's own time per period: median of 100, 150, 200, 900 is (150 + 200) / 2."""
    log = make_runlog()
    log.control_time_us = np.array([300.0, 400.0, 250.0, 1000.0])
    log.mpc_solve_time_us = np.array([200.0, 100.0, 900.0, 150.0])
    assert _summary(log)["mpc_solve_time_median_us"] == 175.0


def test_settling_time_is_the_first_sample_after_the_last_excursion(make_runlog: Any) -> None:
    """|e| = 1 m up to t = 1.00 s (samples 0..100), then 0.001 m: within 1 cm from t = 1.01 s;
    an error that never leaves the tolerance settles at the first sample."""
    log = make_runlog()
    log.position_error_m[:] = 0.001 / math.sqrt(3.0)
    log.position_error_m[:101] = (1.0, 0.0, 0.0)
    assert _summary(log)["settling_time_s"] == pytest.approx(1.01, abs=1e-12)
    assert _summary(log)["settled"] is True
    log.position_error_m[:101] = 0.0
    assert _summary(log)["settling_time_s"] == 0.0


def test_a_run_that_ends_outside_the_tolerance_never_settles(make_runlog: Any) -> None:
    """|e| = 0.001 m but 1 m on the last sample (t = 2 s), or NaN there: the run ends outside
    the 1-cm tolerance, so settling_time_s is null (not the run length) and settled false; the
    summary is still JSON with that null, and the run's status is not changed by it."""
    log = make_runlog()
    log.position_error_m[:] = 0.001 / math.sqrt(3.0)
    for last in ((1.0, 0.0, 0.0), (math.nan, 0.0, 0.0)):
        log.position_error_m[-1] = last
        summary = _summary(log)
        assert summary["settling_time_s"] is None and summary["settled"] is False
        assert json.loads(json.dumps(summary, allow_nan=False))["settling_time_s"] is None
    log.position_error_m[-1] = (1.0, 0.0, 0.0)
    summary = _summary(log)
    assert summary["status"] == "ok"
    row = next(line for line in format_table(summary).splitlines() if "settling" in line)
    assert row.split()[3:5] == ["never", "(outside"]


def test_separation_violation_percentage_by_hand(make_runlog: Any) -> None:
    """Pair distances 1.45, 1.0, 2.0 m against d_s = 1.45 m: the worst pair is 0.45 m inside,
    100 x 0.45 / 1.45 = 31.03 %; the minimum is 1.0 m. Pairs farther apart never count."""
    log = make_runlog()
    log.separation_m[:] = (1.45, 1.6, 2.0)
    log.separation_m[57] = (1.45, 1.0, 2.0)
    summary = _summary(log)
    assert summary["separation_min_m"] == 1.0
    assert summary["separation_violation_max_pct"] == pytest.approx(100 * 0.45 / 1.45, rel=1e-12)
    log.separation_m[57] = (1.45, 1.6, 2.0)
    assert _summary(log)["separation_violation_max_pct"] == 0.0


def test_slack_time_counts_samples_with_any_slack_cable(make_runlog: Any) -> None:
    """Cable 0 slack on samples 50..59, cable 1 on 55..64: 15 samples with some slack cable,
    0.15 s at 100 Hz (none with all three slack)."""
    log = make_runlog()
    log.cable_tension_N[50:60, 0] = 0.0
    log.cable_tension_N[55:65, 1] = 0.0
    summary = _summary(log)
    assert summary["cable_slack_time_s"] == pytest.approx(0.15, abs=1e-12)
    assert summary["cable_tension_min_N"] == 0.0


def test_qp_counts_by_hand(make_runlog: Any) -> None:
    """41 allocation events; 3 failed (INFEASIBLE), 2 relaxed, 1 at its iteration budget."""
    log = make_runlog()
    log.qp_status[[3, 7, 9]] = SolveStatus.INFEASIBLE
    log.qp_failed[[3, 7, 9]] = True
    log.qp_status[[12, 20]] = SolveStatus.RELAXED
    log.qp_status[30] = SolveStatus.MAX_ITERATIONS
    summary = _summary(log)
    assert (summary["qp_solves"], summary["qp_failures"], summary["qp_relaxed"]) == (41, 3, 2)


def test_terrain_keys_without_terrain_by_hand(make_runlog: Any) -> None:
    """No terrain: flat ground at z = 0. The load c.g. is 0.01 m below its desired height all
    along (AGL error 0.01 m); its lowest box corner is 0.1 m (half the 0.2-m height, the load
    only yaws) under a c.g. that starts at 1 m; the quadrotors start at 1 + 0.1 + 3 = 4.1 m."""
    summary = _summary(make_runlog())
    assert summary["agl_err_rms_m"] == pytest.approx(0.01, rel=1e-9)
    assert summary["agl_err_max_m"] == pytest.approx(0.01, rel=1e-9)
    assert summary["clearance_min_load_m"] == pytest.approx(0.9, abs=1e-12)
    assert summary["clearance_min_quad_m"] == pytest.approx(4.1, abs=1e-12)
    assert summary["clearance_binding_periods"] == 0


def test_non_finite_metrics_become_null_and_the_summary_is_strict_json(
    make_runlog: Any,
) -> None:
    """A run that diverged to NaN: its metrics are null, never NaN (strict JSON readers)."""
    log = make_runlog()
    log.position_error_m[-1] = np.nan
    summary = _summary(log, status="diverged", status_reason="non-finite state")
    assert summary["pos_err_final_m"] is None
    json.loads(json.dumps(summary, allow_nan=False))  # raises on NaN
