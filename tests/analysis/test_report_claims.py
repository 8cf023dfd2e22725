"""The report's claims (slcli.analysis.report) measured on synthetic run logs: each claim agrees
where the log does what the report says and disagrees where it does not; report.md carries both
columns and a note for every disagreement; the ideal point-mass peak against its physics."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from slcli.analysis.report import evaluate, render_markdown
from slcli.analysis.report_claims import CLAIMS
from slcli.analysis.report_evidence import (
    DISTURBANCE,
    NOMINAL,
    NOTES,
    OFFSET,
    PROBES,
    ROWS,
    Claim,
    Evidence,
    Run,
)
from slcli.analysis.report_measures import point_mass_peak_m, predicted_separation_m
from slcli.model.rotation import quaternions_to_matrices
from slcli.outputs.metrics import summarize
from slcli.sim.runlog import RunLog

LIMITS = {"roll": 30.0, "pitch+": 32.5, "pitch-": 30.0, "both+": 20.0, "both-": 20.0}


def _run(log: RunLog) -> Run:
    summary = summarize(
        log, status="ok", status_reason="", sim_time_s=float(log.t_s[-1]), wall_time_s=1.0,
        max_thrust_N=11.9, settling_tolerance_m=0.05, lqr_gain=np.zeros((6, 12)), cfg_hash="x",
    )  # fmt: skip
    return log, summary


def _quiet(log: RunLog) -> RunLog:
    """A well-behaved 70-s run: small errors that decay, separations at d_s."""
    decay = np.exp(-log.t_s / 5.0)
    log.position_error_m[:] = 0.02 * decay[:, None]
    log.attitude_error_rad[:] = np.radians(1.0) * decay
    log.separation_m[:] = log.safety_distance_m
    log.load_acceleration_mps2[:] = 0.1 * decay[:, None]
    return log


def _evidence(make_runlog: Callable[..., RunLog], duration_s: float) -> Evidence:
    def run() -> Run:
        return _run(_quiet(make_runlog(duration_s=duration_s)))

    columns = {
        name: {s: run() for s in (NOMINAL, OFFSET, DISTURBANCE)} for name in ("default", "faithful")
    }
    probes = {p.name: run() for p in PROBES}
    return Evidence(
        columns, probes, dict(LIMITS), {"y": 2.9, "z": 1.4}, 6.0, 42.7,
        {"load_drag_Nspm": 0.3, "integral_gain": 0.075, "physical_velocity_gain": 0.4071,
         "cable_stiffness_Npm": 100.0,
         "cone_half_angle_deg": 45.0, "min_tension_N": 0.2},
    )  # fmt: skip


@pytest.fixture()
def evidence(make_runlog: Callable[..., RunLog]) -> Evidence:
    return _evidence(make_runlog, 70.0)


def _claim(start: str) -> Claim:
    (claim,) = [c for c in CLAIMS if c.statement.startswith(start)]
    return claim


def _agrees(claim: Claim, evidence: Evidence, column: str = "default") -> bool:
    return claim.measure(evidence.columns[column], evidence).agrees


def _log(evidence: Evidence, scenario: str, column: str = "default") -> RunLog:
    return evidence.columns[column][scenario][0]


def test_separation_violation_claims_follow_the_logged_separations(evidence: Evidence) -> None:
    claim = _claim("separation violations minor")
    assert _agrees(claim, evidence)
    log = _log(evidence, NOMINAL)
    log.separation_m[300, 0] = 0.995 * log.safety_distance_m  # 0.5 %: still < 1 %
    assert _agrees(claim, evidence)
    log.separation_m[400, 1] = 0.98 * log.safety_distance_m  # 2 %
    measured = claim.measure(evidence.columns["default"], evidence)
    assert (measured.text, measured.agrees) == ("2.00 %", False)
    about = _claim("separation violation reaches around 25 %")
    assert not _agrees(about, evidence)
    _log(evidence, OFFSET).separation_m[500, 2] = 0.76 * log.safety_distance_m  # 24 %
    assert _agrees(about, evidence)


def test_violation_before_and_after_the_disturbance_are_separate_windows(
    evidence: Evidence,
) -> None:
    log = _log(evidence, DISTURBANCE)
    after = np.flatnonzero(log.t_s >= 40.0)[0]
    log.separation_m[after, 0] = 0.9 * log.safety_distance_m  # 10 % after the step only
    assert _agrees(_claim("violation before the disturbance"), evidence)
    assert _agrees(_claim("the disturbance causes a violation"), evidence)
    assert _agrees(_claim("... which decays"), evidence)
    log.separation_m[-10:, 0] = 0.92 * log.safety_distance_m  # still 8 % at the end
    assert not _agrees(_claim("... which decays"), evidence)


def test_errors_decay_after_the_step_only_when_they_do(evidence: Evidence) -> None:
    """'Errors decay' is not 'the run completed': a 10-degree limit cycle after 35 s with status
    ok disagrees, and so does the §5.4 robustness claim."""
    decay, robust = _claim("the disturbance causes errors"), _claim("the system is robust")
    log = _log(evidence, DISTURBANCE)
    after = log.t_s >= 35.0
    log.attitude_error_rad[after] = np.radians(8.0) * np.exp(-(log.t_s[after] - 35.0) / 3.0)
    assert _agrees(decay, evidence) and _agrees(robust, evidence)
    cycle = np.radians(10.0) * (1.0 + 0.5 * np.sin(2 * np.pi * 0.16 * log.t_s[after]))
    log.attitude_error_rad[after] = cycle
    assert evidence.columns["default"][DISTURBANCE][1]["status"] == "ok"
    assert not _agrees(decay, evidence) and not _agrees(robust, evidence)


def test_settling_claim_reads_position_and_attitude(evidence: Evidence) -> None:
    claim = _claim("tracking errors small")
    assert _agrees(claim, evidence)
    log = _log(evidence, NOMINAL)
    log.attitude_error_rad[log.t_s < 50.0] = np.radians(1.0)  # above 0.5 degrees until 50 s
    measured = claim.measure(evidence.columns["default"], evidence)
    assert not measured.agrees and "50.0" in measured.text


def test_rear_quadrotor_and_taut_claims(evidence: Evidence) -> None:
    rear, taut = _claim("the rear quadrotor"), _claim("the cables remained taut")
    log = _log(evidence, NOMINAL)
    log.cable_force_on_load_N[-1, :, 2] = [0.98, 0.98, 1.96]
    assert _agrees(rear, evidence)
    log.cable_force_on_load_N[-1, :, 2] = [1.5, 0.98, 1.2]
    assert not _agrees(rear, evidence)
    assert _agrees(taut, evidence, "faithful")
    _log(evidence, OFFSET, "faithful").cable_tension_N[3, 1] = 0.0
    assert not _agrees(taut, evidence, "faithful") and _agrees(taut, evidence, "default")


def test_attitude_limit_claim_uses_the_static_limits(evidence: Evidence) -> None:
    claim = _claim("attitude limited")
    assert _agrees(claim, evidence)
    evidence.attitude_limits_deg["both-"] = 30.0
    evidence.attitude_limits_deg["both+"] = 30.0
    assert not _agrees(claim, evidence)


def test_forces_new_steady_state_needs_the_disturbance_cancelled_and_settled(
    evidence: Evidence,
) -> None:
    claim = _claim("the forces change")
    log = _log(evidence, DISTURBANCE)
    after = log.t_s >= 36.0
    log.wrench_command[after, 1] -= 2.0
    log.wrench_command[after, 2] += 1.0
    assert _agrees(claim, evidence)
    log.wrench_command[after, 1] += 0.5 * np.sin(2 * np.pi * 0.16 * log.t_s[after])
    assert not _agrees(claim, evidence)


def test_report_markdown_has_both_columns_and_a_note_per_disagreement(
    evidence: Evidence,
) -> None:
    log = _log(evidence, NOMINAL, "faithful")
    log.separation_m[200, 0] = 0.97 * log.safety_distance_m  # 3 %: faithful disagrees
    text = render_markdown(evidence)
    header = next(line for line in text.splitlines() if line.startswith("| § |"))
    assert "default | agrees | faithful | agrees" in header
    row = next(line for line in text.splitlines() if "less than 1 %" in line)
    cells = [cell.strip() for cell in row.split("|")]
    assert cells[4:8] == ["0.00 %", "yes", "3.00 %", "**no**"]
    assert "(#note-" in cells[8]
    assert "§5.1 violation: default 0.00 %, faithful 3.00 %" in text
    rows = [line for line in text.splitlines() if line.startswith("| §5")]
    assert len(rows) == len(CLAIMS)
    assert all(len(line.split("|")) == len(header.split("|")) for line in rows)  # no stray |
    results = evaluate(evidence)
    for (claim, measured), line in zip(results, rows, strict=True):
        has_note = "(#note-" in line
        disagrees = not all(m.agrees for m in measured.values())
        assert has_note == (disagrees and claim.explain is not None), claim.statement


@pytest.mark.parametrize("duration_s", [8.0, 36.0])
def test_a_report_of_short_runs_marks_what_it_cannot_judge(
    make_runlog: Callable[..., RunLog], duration_s: float
) -> None:
    """A quick look (``slcli report scenario.duration_s=8``): a claim whose windows, maneuver,
    settled end or §5.3 step lie past the runs' end is not judged, in both columns and without a
    note; every other claim is measured as in a full report."""
    short = _evidence(make_runlog, duration_s)
    end_s = float(_log(short, NOMINAL).t_s[-1])
    text = render_markdown(short)
    rows = [line for line in text.splitlines() if line.startswith("| §5")]
    judged = 0
    for (claim, measured), line in zip(evaluate(short), rows, strict=True):
        cells = [cell.strip() for cell in line.split("|")]
        if claim.needs_s > end_s:
            assert cells[5] == cells[7] == "not judged" and cells[8] == "", claim.statement
            assert f"runs end at {end_s:g} s" in cells[4], claim.statement
            assert all(m.agrees is None for m in measured.values())
        else:
            assert cells[5] in ("yes", "**no**") and cells[7] in ("yes", "**no**"), line
            judged += 1
    assert judged == sum(claim.needs_s <= end_s for claim in CLAIMS) > 0
    assert (_claim("x error grows").needs_s <= end_s) == (duration_s > 35.0)


def test_a_design_without_rows_or_notes_gets_its_claims_with_those_marked(
    evidence: Evidence,
) -> None:
    """A design that gives no constraint rows and no notes (its reasons in ``gaps``): the claims
    that read the rows are not judged with that reason, every other claim is judged as for the
    report's design, no row links a note, the notes' place says why, no probe row is listed,
    and the settings a column left out are named."""
    log = _log(evidence, NOMINAL, "faithful")
    log.separation_m[200, 0] = 0.97 * log.safety_distance_m  # a disagreement, with no note
    evidence.probes.clear()
    evidence.attitude_limits_deg.clear()
    evidence.gaps.update({ROWS: "no rows here", NOTES: "no notes here"})
    evidence.dropped_settings["load_controller.feedforward=gravity"] = "unknown key of X"
    text = render_markdown(evidence)
    rows = [line for line in text.splitlines() if line.startswith("| §5")]
    for (claim, measured), line in zip(evaluate(evidence), rows, strict=True):
        cells = [cell.strip() for cell in line.split("|")]
        assert cells[8] == "", line
        if claim.needs_rows:
            assert cells[4] == cells[6] == "not judged: no rows here", line
            assert cells[5] == cells[7] == "not judged"
        else:
            assert all(m.agrees is not None for m in measured.values()), line
    assert sum(claim.needs_rows for claim in CLAIMS) == 2
    assert "**no**" in next(line for line in rows if "less than 1 %" in line)
    assert "Not written: no notes here." in text and "probe:" not in text
    assert "`load_controller.feedforward=gravity` (unknown key of X)." in text


def _simulate_point_mass(kp: float, kv: float, ki: float, step: float) -> float:
    """RK4 on m x'' = -A x' - K_p x - K_v x' - K_pI int x + d, d = step through H_f."""
    m, drag, dt = 0.4, 0.3, 1e-3
    state = np.zeros(5)  # x, v, int x, d, d'

    def rate(s: np.ndarray) -> np.ndarray:
        x, v, ix, d, dd = s
        force = -drag * v - kp * x - kv * v - ki * ix + d
        return np.array([v, force / m, x, dd, 225.0 * (step - d) - 21.0 * dd])

    peak = 0.0
    for _ in range(35000):
        k1 = rate(state)
        k2 = rate(state + 0.5 * dt * k1)
        k3 = rate(state + 0.5 * dt * k2)
        k4 = rate(state + dt * k3)
        state = state + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        peak = max(peak, abs(state[0]))
    return peak


def test_point_mass_peak_matches_a_direct_simulation() -> None:
    """Under the eq. 36 gains and K_pI the 2 N step moves an ideal point mass ~2.9 m."""
    peak = point_mass_peak_m(0.4, 0.3, 0.5, 1.0071, 0.075, 2.0)
    assert peak == pytest.approx(_simulate_point_mass(0.5, 1.0071, 0.075, 2.0), rel=1e-3)
    assert 2.5 < peak < 3.2


def test_point_mass_peak_without_integral_is_the_spring_deflection() -> None:
    """Overdamped (poles -0.5 and -25 /s), no integral: the excursion creeps up to F / K_p
    without overshoot."""
    assert point_mass_peak_m(0.4, 0.3, 5.0, 10.0, 0.0, 2.0) == pytest.approx(0.4, rel=1e-3)


def test_every_claim_is_measured_in_both_columns(evidence: Evidence) -> None:
    for claim, measured in evaluate(evidence):
        assert set(measured) == {"default", "faithful"}, claim.statement
        assert all(m.text for m in measured.values())


def test_predicted_separation_is_that_of_the_allocated_cable_ends(
    make_runlog: Callable[..., RunLog],
) -> None:
    """Forces along each cable, stretching it to the quadrotor: the predicted P_i are the
    logged quadrotor positions (load yawing), so the separations agree."""
    log = make_runlog(duration_s=2.0)
    attach = log.load_position_m[:, None, :] + np.einsum(
        "nij,kj->nki", quaternions_to_matrices(log.load_quaternion_wxyz), log.load_attachment_m
    )
    chord = log.quad_position_m - attach
    length = np.linalg.norm(chord, axis=2, keepdims=True)
    log.allocated_force_N[:] = 100.0 * (length - 3.0) * chord / length
    for row in (0, 100, 200):
        assert predicted_separation_m(log, row, 100.0) == pytest.approx(
            float(log.separation_m[row].min()), abs=1e-9
        )
