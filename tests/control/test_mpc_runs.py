"""The two MPCs flown end to end by ``slcli run`` (real subprocesses), checked from the outputs.

The cable-force MPC (``allocation=mpc_forces``) puts eq. 22's rows inside the horizon: read back
from log.mcap, the forces it commanded at every allocation period of §5.1-5.3 satisfy every row
h(F) <= 0 (separation of the predicted quadrotor positions, no crossing, taut cables, force
limit, cone polygon) at the load pose and quadrotor attitudes the period started from.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from slcli.config.build import assemble
from slcli.control.allocation import AllocationGeometry, SolveStatus
from slcli.control.mpc_forces import MpcForceController
from slcli.model.rotation import quaternions_to_matrices
from slcli.outputs.mcap.container import read_topic_messages

SCENARIOS = ("nominal", "offset_attachment", "constant_velocity_disturbance")


def _vector(message: object, prefix: str, names: str = "xyz", unit: str = "") -> np.ndarray:
    suffix = f"_{unit}" if unit else ""
    return np.array([getattr(message, f"{prefix}_{axis}{suffix}") for axis in names])


def period_samples(run_dir: Path, period_s: float) -> dict[str, np.ndarray]:
    """The log samples at the start of each allocation period: load rotation, quadrotor
    rotations and the allocated (world) forces, read with the project's MCAP reader."""
    loads = read_topic_messages(run_dir / "log.mcap", "/load")
    quads = read_topic_messages(run_dir / "log.mcap", "/quadrotors")
    times = np.array([m.timestamp_s for _, m in loads])
    phase = times / period_s
    # period 0 holds the trim's forces; the last sample closes the log (the scenario's end)
    starts = np.flatnonzero(np.abs(phase[:-1] - np.round(phase[:-1])) < 1e-9)[1:]
    load_q = np.array([_vector(loads[k][1], "quaternion", "wxyz") for k in starts])
    quad_q = np.array(
        [[_vector(q, "quaternion", "wxyz") for q in quads[k][1].quadrotors] for k in starts]
    )
    forces = np.array(
        [[_vector(q, "allocated_force", unit="N") for q in quads[k][1].quadrotors] for k in starts]
    )
    return {
        "t_s": times[starts],
        "load_rotation": quaternions_to_matrices(load_q),
        "quad_rotation": quaternions_to_matrices(quad_q),
        "forces_world_N": forces,
    }


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_force_mpc_keeps_every_constraint_row_at_every_period(
    scenario: str, tmp_path: Path, slcli, compose
) -> None:
    """§5.1-5.3 with allocation=mpc_forces: status ok, no period relaxed or failed, and every
    row of eq. 22 within the allocation's tolerance at the logged forces."""
    run_dir = tmp_path / scenario
    done = slcli(
        "run", f"scenario={scenario}", "allocation=mpc_forces", f"hydra.run.dir={run_dir}",
        "sim.progress=false", "logging.figures=false", timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["lqr_gain"] is None
    assert summary["mpc_solve_time_median_us"] > 0.0  # the planner's own time, recorded

    # no slack used, no fallback: solved, or (the first move's eq. 22 SQP) accepted unconverged
    statuses = {m.status for _, m in read_topic_messages(run_dir / "log.mcap", "/allocation")}
    assert statuses <= {float(SolveStatus.SOLVED), float(SolveStatus.MAX_ITERATIONS)}

    system = assemble(compose(f"scenario={scenario}", "allocation=mpc_forces"))
    planner = system.allocator
    assert isinstance(planner, MpcForceController)
    model = system.controller_plant
    planner.reset(
        AllocationGeometry(model.load_attachment_m, model.cable_length_m, model.cable_stiffness_Npm)
    )
    samples = period_samples(run_dir, system.settings.allocation_period_s)
    assert (
        samples["t_s"].size
        == round(system.settings.duration_s / system.settings.allocation_period_s) - 1
    )
    worst = -np.inf
    for load_rot, quad_rots, forces_world in zip(
        samples["load_rotation"], samples["quad_rotation"], samples["forces_world_N"], strict=True
    ):
        offsets = np.einsum("ab,ibc,ic->ia", load_rot.T, quad_rots, model.quad_attachment_m)
        values, _ = planner.rows_at((forces_world @ load_rot).ravel(), offsets)
        worst = max(worst, float(values.max()))
    assert worst <= planner.constraints.feasibility_tolerance
    assert worst > -0.05  # some row comes close to binding: the check reads real rows


@pytest.mark.slow
def test_wrench_mpc_carries_the_load_through_the_disturbance(tmp_path: Path, slcli) -> None:
    """§5.3 with load_controller=mpc ends ok, with a separation violation below the report
    design's 40.6 % and the load's final attitude error below 1 deg (the report's LQR ends in
    a limit cycle of about 12 deg there)."""
    done = slcli(
        "run", "scenario=constant_velocity_disturbance", "load_controller=mpc",
        f"hydra.run.dir={tmp_path}", "sim.progress=false", "logging.figures=false", timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "ok"
    assert summary["separation_violation_max_pct"] < 40.6
    assert summary["att_err_final_deg"] < 1.0
    assert summary["qp_failures"] == 0
    # the MPC's share of the control period, recorded beside the whole period's
    assert 0.0 < summary["mpc_solve_time_median_us"] < summary["control_time_median_us"]


def test_analyze_refuses_the_force_mpc_in_one_line(tmp_path: Path, slcli) -> None:
    """The closed-loop analysis freezes eq. 22 at the trim; a force planner is refused with
    one line naming the allocation (exit 2)."""
    done = slcli("analyze", "allocation=mpc_forces", f"hydra.run.dir={tmp_path}")
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith("slcli: error: allocation (slcli.control.mpc_forces.")
    assert "load_controller=mpc" in lines[0]


def test_report_runs_the_mpc_with_the_faithful_settings_it_has(tmp_path: Path, slcli) -> None:
    """slcli report load_controller=mpc: the faithful column keeps the report's settings the MPC
    has (the printed design model, the offsets ignored, e_RI from zero), names the one it lacks
    (eq. 16's feed-forward); the notes, which read eq. 16's law, say why they are not written."""
    done = slcli(
        "report", "load_controller=mpc", "scenario.duration_s=3", "logging.mcap=false",
        f"out={tmp_path}",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    text = (tmp_path / "report.md").read_text()
    assert (
        "leave out the settings this design does not have: `load_controller.feedforward=gravity` "
        "(unknown key of MpcLoadController)." in text
    )
    assert "MpcLoadController) is not eq. 16's law" in text and "probe:" not in text
    summaries = {
        column: json.loads((tmp_path / column / "nominal" / "summary.json").read_text())
        for column in ("default", "faithful")
    }
    assert all(summary["status"] == "ok" for summary in summaries.values())
    # the faithful column's printed design model (+A_l/m_l) gives the MPC another gain
    default, faithful = (np.array(summaries[c]["lqr_gain"]) for c in ("default", "faithful"))
    assert not np.allclose(default, faithful)


def test_report_judges_the_force_mpc_on_the_rows_it_keeps(tmp_path: Path, slcli) -> None:
    """slcli report allocation=mpc_forces: the static attitude limits are those of the rows the
    plan keeps (allocation.constraints, the defaults' nullspace_qp rows); the notes, which
    explain the LQR design through its gain and probes, are not written, and say why."""
    done = slcli(
        "report", "allocation=mpc_forces", "scenario.duration_s=3", "logging.mcap=false",
        f"out={tmp_path / 'mpc'}",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    text = (tmp_path / "mpc" / "report.md").read_text()
    assert "Not written: the notes explain the report design's disagreements" in text
    assert "MpcForceController plans the forces itself." in text
    assert "probe:" not in text and "(#note-" not in text
    assert "`allocation.model_offsets=false` (unknown key of MpcForceController)" in text
    assert "`load_controller.feedforward=gravity` (allocation" in text
    static = next(line for line in text.splitlines() if "attitude limited to" in line)
    assert "static: roll 37.5°, pitch +42.5°/−40°, both 30°/27.5°" in static, static
