"""Every result report §5.1-5.4 states, as a claim: the statement, our criterion, its measure on
a column of runs and the note that explains a disagreement (:mod:`slcli.analysis.report_notes`)."""

from __future__ import annotations

import math

import numpy as np

from slcli.analysis.report_evidence import (
    ACCELERATION_END_S,
    DISTURBANCE,
    DISTURBANCE_N,
    DISTURBANCE_TIME_S,
    MANEUVER_END_S,
    NOMINAL,
    OFFSET,
    Claim,
    Evidence,
    Measure,
    Measured,
    Run,
)
from slcli.analysis.report_measures import (
    acceleration_mps2,
    attitude_error_deg,
    decay_ratio,
    position_error_m,
    rms,
    settle_time_s,
    steady_wrench_change_N,
    violation_pct,
    window,
)
from slcli.analysis.report_notes import (
    note_attitude,
    note_decay,
    note_disturbance_after,
    note_disturbance_before,
    note_forces_steady,
    note_gravity_feedforward,
    note_inferior,
    note_nominal_violation,
    note_offset_violation,
    note_taut,
)


def _violation_below(
    scenario: str, limit_pct: float, start: float = -math.inf, end: float = math.inf
) -> Measure:
    def measure(column: dict[str, Run], evidence: Evidence) -> Measured:
        value = violation_pct(column[scenario][0], start, end)
        return Measured(f"{value:.2f} %", value < limit_pct)

    return measure


def _violation_about(scenario: str, target_pct: float, start: float = -math.inf) -> Measure:
    def measure(column: dict[str, Run], evidence: Evidence) -> Measured:
        value = violation_pct(column[scenario][0], start)
        return Measured(f"{value:.2f} %", abs(value - target_pct) <= 0.5 * target_pct)

    return measure


SETTLED_BY_S = 45.0  # §5.1: "decay to zero after about 40 s"


def _settles(column: dict[str, Run], evidence: Evidence) -> Measured:
    t = settle_time_s(column[NOMINAL][0])
    return Measured(f"from t = {t:.1f} s" if math.isfinite(t) else "never", t <= SETTLED_BY_S)


def _acceleration_decays(column: dict[str, Run], evidence: Evidence) -> Measured:
    log = column[NOMINAL][0]
    accel = acceleration_mps2(log)
    peak, tail = float(accel.max()), rms(accel[window(log, log.t_s[-1] - 10.0)])
    return Measured(f"peak {peak:.2f} m/s², last 10 s RMS {tail:.3f} m/s²", tail < 0.05 * peak)


def _rear_carries_more(column: dict[str, Run], evidence: Evidence) -> Measured:
    vertical = column[NOMINAL][0].cable_force_on_load_N[-1, :, 2]
    text = "final vertical forces " + ", ".join(f"{v:.3f}" for v in vertical) + " N"
    return Measured(text, bool(vertical[2] > vertical[:2].max()))


def _steady_constraints(scenario: str) -> Measure:
    def measure(column: dict[str, Run], evidence: Evidence) -> Measured:
        log = column[scenario][0]
        tail = window(log, log.t_s[-1] - 10.0)
        violation = violation_pct(log, log.t_s[-1] - 10.0)
        closest = float(log.separation_m[tail].min()) / log.safety_distance_m
        return Measured(
            f"last 10 s: violation {violation:.2f} %, closest pair {closest:.3f} d_s",
            violation < 0.1 and closest <= 1.05,
        )

    return measure


def _position_inferior(column: dict[str, Run], evidence: Evidence) -> Measured:
    offset, nominal = column[OFFSET][1]["pos_err_rms_m"], column[NOMINAL][1]["pos_err_rms_m"]
    final = column[OFFSET][1]["pos_err_final_m"]
    return Measured(
        f"RMS {100 * offset:.1f} cm (§5.1: {100 * nominal:.1f} cm), final {100 * final:.2f} cm",
        offset > nominal and final < 0.01,
    )


def _attitude_significant(column: dict[str, Run], evidence: Evidence) -> Measured:
    offset, nominal = column[OFFSET][1], column[NOMINAL][1]
    return Measured(
        f"max {offset['att_err_max_deg']:.2f}° (§5.1: {nominal['att_err_max_deg']:.2f}°), "
        f"final {offset['att_err_final_deg']:.3f}°",
        offset["att_err_max_deg"] > nominal["att_err_max_deg"]
        and offset["att_err_final_deg"] < 0.5,
    )


def _acceleration_higher(column: dict[str, Run], evidence: Evidence) -> Measured:
    offset = float(acceleration_mps2(column[OFFSET][0]).max())
    nominal = float(acceleration_mps2(column[NOMINAL][0]).max())
    return Measured(f"peak {offset:.2f} m/s² (§5.1: {nominal:.2f} m/s²)", offset > nominal)


def _acceleration_error_compensated(column: dict[str, Run], evidence: Evidence) -> Measured:
    log = column[DISTURBANCE][0]
    peak = float(np.abs(log.position_error_m[window(log, 1.0, ACCELERATION_END_S + 3.0), 0]).max())
    last_second = window(log, DISTURBANCE_TIME_S - 1.0, DISTURBANCE_TIME_S)
    before = float(position_error_m(log)[last_second].max())
    return Measured(
        f"x error peak {100 * peak:.1f} cm, at 34-35 s {100 * before:.2f} cm",
        peak > before and before < 0.01,
    )


def _pitch_vibration_decays(column: dict[str, Run], evidence: Evidence) -> Measured:
    log = column[DISTURBANCE][0]
    pitch = np.degrees(np.abs(log.desired_euler_rad[:, 1] - log.load_euler_rad[:, 1]))
    early = float(pitch[window(log, 1.0, ACCELERATION_END_S + 3.0)].max())
    late = float(pitch[window(log, DISTURBANCE_TIME_S - 5.0, DISTURBANCE_TIME_S)].max())
    return Measured(
        f"θ error max {early:.2f}° (1-10 s), {late:.3f}° (30-35 s)", late < 0.25 * early
    )


def _errors_decay_after_step(column: dict[str, Run], evidence: Evidence) -> Measured:
    log = column[DISTURBANCE][0]
    att = decay_ratio(attitude_error_deg(log), log, DISTURBANCE_TIME_S)
    pos = decay_ratio(position_error_m(log), log, DISTURBANCE_TIME_S)
    tail = window(log, log.t_s[-1] - 5.0)
    return Measured(
        f"last 5 s RMS / peak after 35 s: position {pos:.2f}, attitude {att:.2f} "
        f"(attitude RMS {rms(attitude_error_deg(log)[tail]):.2f}°)",
        att < 0.2 and pos < 0.2,
    )


def _forces_new_steady_state(column: dict[str, Run], evidence: Evidence) -> Measured:
    change, spread = steady_wrench_change_N(column[DISTURBANCE][0])
    expected = -np.asarray(DISTURBANCE_N)
    text = f"ΔF = ({change[0]:+.2f}, {change[1]:+.2f}, {change[2]:+.2f}) N, σ {spread:.2f} N"
    return Measured(text, bool(np.abs(change - expected).max() < 0.2 and spread < 0.1))


def _violation_decays(column: dict[str, Run], evidence: Evidence) -> Measured:
    log = column[DISTURBANCE][0]
    peak = violation_pct(log, DISTURBANCE_TIME_S)
    tail = violation_pct(log, log.t_s[-1] - 5.0)
    return Measured(f"peak {peak:.1f} %, last 5 s {tail:.1f} %", tail < 0.2 * peak)


def _robust(column: dict[str, Run], evidence: Evidence) -> Measured:
    summary = column[DISTURBANCE][1]
    decays = _errors_decay_after_step(column, evidence)
    return Measured(f"status {summary['status']}; errors decay: {'yes' if decays.agrees else 'no'}",
                    summary["status"] == "ok" and decays.agrees)  # fmt: skip


def _never_below_1m(column: dict[str, Run], evidence: Evidence) -> Measured:
    closest = {name: float(run[0].separation_m.min()) for name, run in column.items()}
    worst = min(closest, key=closest.__getitem__)
    return Measured(f"min {closest[worst]:.3f} m ({worst})", closest[worst] >= 1.0)


def _forces_below_max(column: dict[str, Run], evidence: Evidence) -> Measured:
    thrust = max(run[1]["thrust_ratio_max"] for run in column.values())
    cable = max(
        float(np.linalg.norm(run[0].allocated_force_N, axis=2).max()) for run in column.values()
    )
    return Measured(
        f"thrust ≤ {100 * thrust:.0f} % of available; allocated ≤ {cable:.2f} N "
        f"(limit {evidence.max_force_N:g} N)",
        thrust < 1.0 and cable <= evidence.max_force_N + 1e-6,
    )


def _taut(column: dict[str, Run], evidence: Evidence) -> Measured:
    tension = {name: float(run[0].cable_tension_N.min()) for name, run in column.items()}
    slack = {name: run[1]["cable_slack_time_s"] for name, run in column.items()}
    worst = min(tension, key=tension.__getitem__)
    return Measured(
        f"min tension {tension[worst]:.3f} N ({worst}), slack {max(slack.values()):.2f} s",
        tension[worst] > 0.0,
    )


def _attitude_limits(column: dict[str, Run], evidence: Evidence) -> Measured:
    lim = evidence.attitude_limits_deg
    single = min(lim["roll"], lim["pitch+"], lim["pitch-"])
    both = min(lim["both+"], lim["both-"])
    return Measured(
        f"static: roll {lim['roll']:g}°, pitch +{lim['pitch+']:g}°/−{lim['pitch-']:g}°, "
        f"both {lim['both+']:g}°/{lim['both-']:g}° (θ < 0)",
        abs(single - 30.0) <= 5.0 and abs(both - 20.0) <= 5.0,
    )


def _yaw_unlimited(column: dict[str, Run], evidence: Evidence) -> Measured:
    summary = column[NOMINAL][1]
    return Measured(
        f"§5.1 reaches ψ = 70°, status {summary['status']}; at rest yaw leaves the "
        "load-frame wrench unchanged",
        summary["status"] == "ok",
    )


CLAIMS = (
    Claim(
        "§5.1",
        "tracking errors small, decay to zero after about 40 s",
        "settled (1 cm, 0.5°) by 45 s",
        _settles,
        note_gravity_feedforward,
        needs_s=SETTLED_BY_S,
    ),
    Claim(
        "§5.1",
        "load acceleration smooth and moderate, vibrates slowly until it decays",
        "last-10-s RMS < 5 % of the peak",
        _acceleration_decays,
        needs_s=SETTLED_BY_S,
    ),
    Claim(
        "§5.1",
        "the rear quadrotor carries more weight than the two front ones",
        "final vertical cable force",
        _rear_carries_more,
        needs_s=SETTLED_BY_S,
    ),
    Claim(
        "§5.1",
        "separation violations minor: less than 1 %",
        "max violation < 1 %",
        _violation_below(NOMINAL, 1.0),
        note_nominal_violation,
        needs_s=MANEUVER_END_S,
    ),
    Claim(
        "§5.1",
        "at steady state the constraints hold, settling close to the bound",
        "last 10 s: < 0.1 %, closest ≤ 1.05 d_s",
        _steady_constraints(NOMINAL),
        needs_s=SETTLED_BY_S,
    ),
    Claim(
        "§5.2",
        "position errors inferior to §5.1, still satisfactory",
        "RMS above §5.1's, final < 1 cm",
        _position_inferior,
        note_inferior,
        needs_s=SETTLED_BY_S,
    ),
    Claim(
        "§5.2",
        "attitude errors most significant, decay, very small at the end",
        "max above §5.1's, final < 0.5°",
        _attitude_significant,
        note_inferior,
        needs_s=SETTLED_BY_S,
    ),
    Claim(
        "§5.2",
        "load acceleration higher than in §5.1",
        "peak load acceleration above §5.1's",
        _acceleration_higher,
        note_inferior,
        needs_s=MANEUVER_END_S,
    ),
    Claim(
        "§5.2",
        "separation violation reaches around 25 %",
        "12.5-37.5 %",
        _violation_about(OFFSET, 25.0),
        note_offset_violation,
        needs_s=MANEUVER_END_S,
    ),
    Claim(
        "§5.2",
        "at steady state the constraints hold, settling close to the bound",
        "last 10 s: < 0.1 %, closest ≤ 1.05 d_s",
        _steady_constraints(OFFSET),
        needs_s=SETTLED_BY_S,
    ),
    Claim(
        "§5.3",
        "x error grows while accelerating, then is compensated",
        "peak in 1-10 s, < 1 cm at 34-35 s",
        _acceleration_error_compensated,
        note_gravity_feedforward,
        needs_s=DISTURBANCE_TIME_S,
    ),
    Claim(
        "§5.3",
        "the acceleration causes a vibrating θ error that decays",
        "30-35 s max < 25 % of 1-10 s max",
        _pitch_vibration_decays,
        needs_s=DISTURBANCE_TIME_S,
    ),
    Claim(
        "§5.3",
        "violation before the disturbance under 5 %",
        "max violation before 35 s < 5 %",
        _violation_below(DISTURBANCE, 5.0, end=DISTURBANCE_TIME_S),
        note_disturbance_before,
        needs_s=DISTURBANCE_TIME_S,
    ),
    Claim(
        "§5.3",
        "the disturbance causes errors in all states that decay over time",
        "last-5-s RMS < 20 % of the peak after 35 s",
        _errors_decay_after_step,
        note_decay,
        needs_s=DISTURBANCE_TIME_S + 10.0,
    ),
    Claim(
        "§5.3",
        "the forces change to compensate and reach a new steady state",
        "ΔF within 0.2 N of (0, −2, 1) N, σ < 0.1 N",
        _forces_new_steady_state,
        note_forces_steady,
        needs_s=DISTURBANCE_TIME_S + 5.0,
    ),
    Claim(
        "§5.3",
        "the disturbance causes a violation of around 10 %",
        "5-15 % after 35 s",
        _violation_about(DISTURBANCE, 10.0, DISTURBANCE_TIME_S),
        note_disturbance_after,
        needs_s=DISTURBANCE_TIME_S + 5.0,
    ),
    Claim(
        "§5.3",
        "... which decays over time",
        "last 5 s < 20 % of the peak",
        _violation_decays,
        note_decay,
        needs_s=DISTURBANCE_TIME_S + 10.0,
    ),
    Claim(
        "§5.4",
        "the system is robust to constant disturbances",
        "§5.3 ok and its errors decay",
        _robust,
        note_decay,
        needs_s=DISTURBANCE_TIME_S + 10.0,
    ),
    Claim(
        "§5.4",
        "in no simulation the separation went below 1 m",
        "min over §5.1-5.3 ≥ 1 m",
        _never_below_1m,
        note_disturbance_after,
        needs_s=DISTURBANCE_TIME_S + 5.0,
    ),
    Claim(
        "§5.4",
        "forces always below the maximum allowed",
        "thrust < available, allocated ≤ F_max",
        _forces_below_max,
        needs_s=DISTURBANCE_TIME_S + 5.0,
        needs_rows=True,
    ),
    Claim(
        "§5.4",
        "the cables remained taut at all times",
        "min tension > 0 in §5.1-5.3",
        _taut,
        note_taut,
        needs_s=DISTURBANCE_TIME_S + 5.0,
    ),
    Claim(
        "§5.4",
        "attitude limited to ≈ 30° for φ or θ, ≈ 20° for both",
        "static limits within ±5°",
        _attitude_limits,
        note_attitude,
        needs_rows=True,
    ),
    Claim(
        "§5.4",
        "ψ is not limited",
        "§5.1's 70° yaw completes",
        _yaw_unlimited,
        needs_s=MANEUVER_END_S,
    ),
)
