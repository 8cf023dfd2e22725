"""The notes of report.md: for a claim of §5.1-5.4 that disagrees, why, with numbers of the
same report run (both columns, the probes, the point-mass load, the static attitude limits)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from slcli.analysis.report_evidence import (
    DISTURBANCE,
    DISTURBANCE_TIME_S,
    NOMINAL,
    OFFSET,
    PROBES,
    Evidence,
)
from slcli.analysis.report_measures import (
    acceleration_mps2,
    attitude_error_deg,
    cable_angle_deg,
    position_error_m,
    predicted_separation_m,
    rms,
    settle_time_s,
    steady_wrench_change_N,
    violation_pct,
    window,
)
from slcli.sim.runlog import RunLog


def _both(evidence: Evidence, scenario: str, f: Callable[[RunLog], float], fmt: str) -> str:
    return ", ".join(
        f"{name} {fmt.format(f(evidence.columns[name][scenario][0]))}" for name in evidence.columns
    )


def note_nominal_violation(evidence: Evidence) -> str:
    values = _both(evidence, NOMINAL, violation_pct, "{:.2f} %")
    log = evidence.columns["default"][NOMINAL][0]
    row = int(np.argmin(log.separation_m.min(axis=1)))
    predicted = predicted_separation_m(log, row, evidence.extra["cable_stiffness_Npm"])
    return (
        f"§5.1 violation: {values}. The allocation keeps its own predicted positions apart: at "
        f"the closest moment (default, t = {log.t_s[row]:.2f} s) the P_i it held were "
        f"{predicted:.3f} m apart (d_s = {log.safety_distance_m:g} m), the quadrotors "
        f"{float(log.separation_m[row].min()):.3f} m: during the maneuver they lag the ends of "
        "their cables. The report's margin depends on how its simulation let the quadrotors "
        "track them (and on constraint values it does not give)."
    )


def note_offset_violation(evidence: Evidence) -> str:
    probes = ", ".join(
        f"{' '.join(probe.overrides)}: {violation_pct(evidence.probes[probe.name][0]):.2f} %"
        for probe in PROBES
        if probe.scenario == OFFSET
    )
    values = _both(evidence, OFFSET, violation_pct, "{:.2f} %")
    return (
        f"§5.2 violation: {values}. slcli's defaults trim e_RI to the cable-offset moment and "
        f"predict P_i with the offsets; one switch at a time from the defaults: {probes}. "
        "With both switched off (the faithful column) the violation is of the report's order."
    )


def note_disturbance_before(evidence: Evidence) -> str:
    values = _both(
        evidence, DISTURBANCE, lambda log: violation_pct(log, end_s=DISTURBANCE_TIME_S), "{:.2f} %"
    )
    return (
        f"§5.3 violation before 35 s: {values}. The default adds the motion feed-forward "
        "m_l a_des + A_l v_des to eq. 16; without it (faithful: eq. 16 plus gravity) the "
        "acceleration phase stays under 5 %."
    )


def note_disturbance_after(evidence: Evidence) -> str:
    peaks = evidence.point_mass_peak_m
    probe = evidence.probes["physical design"][0]
    values = _both(
        evidence, DISTURBANCE, lambda log: violation_pct(log, DISTURBANCE_TIME_S), "{:.1f} %"
    )
    excursion = _both(
        evidence, DISTURBANCE,
        lambda log: float(np.abs(log.position_error_m[window(log, DISTURBANCE_TIME_S), 1]).max()),
        "{:.2f} m",
    )  # fmt: skip
    return (
        f"§5.3 violation after 35 s: {values}. The load's excursion follows from the gains: an "
        f"ideal point-mass load (no cables, instant forces) under the eq. 36 gains and K_pI for "
        f"the 2 N / −1 N step peaks at {peaks['y']:.2f} m (y) / {peaks['z']:.2f} m (z); our "
        f"runs' peak y error: {excursion}. At that excursion the cables lean to the cone edge "
        f"(faces at {evidence.cone_face_deg:.1f}°) and the team closes up; a ≈ 10 % violation "
        "is not reachable with the printed gains and a 2 N step. The physical-design probe "
        f"(`design_model=physical`, velocity gain {evidence.extra['physical_velocity_gain']:.4g}"
        f") swings further: {violation_pct(probe, DISTURBANCE_TIME_S):.1f} % after 35 s, min "
        f"separation {float(probe.separation_m.min()):.3f} m."
    )


def note_decay(evidence: Evidence) -> str:
    log = evidence.columns["default"][DISTURBANCE][0]
    allocated = cable_angle_deg(log, log.allocated_force_N)
    actual = cable_angle_deg(log, log.cable_force_on_load_N)
    after = window(log, DISTURBANCE_TIME_S + 10.0)
    at_edge = float(np.mean(allocated[after].max(axis=1) >= evidence.cone_face_deg - 0.5))
    probe = evidence.probes["physical design"][0]
    tail = window(probe, probe.t_s[-1] - 5.0)
    return (
        "§5.3 after the step: with the report's LQR design (printed +A_l/m_l) the load locks into "
        "a self-sustained oscillation; from 45 s on some allocated cable force sits at the cone "
        f"edge in {100 * at_edge:.0f} % of the samples, and the actual cable angle reaches "
        f"{float(actual[after].max()):.0f}° (cone {evidence.cone_face_deg:.1f}°-45°). With "
        "`load_controller.design_model=physical` (dissipative drag sign) the same run decays: "
        f"attitude RMS over the last 5 s {rms(attitude_error_deg(probe)[tail]):.2f}°, "
        f"position {100 * rms(position_error_m(probe)[tail]):.2f} cm."
    )


def _findings_note(topic: str, findings: list[str], explanation: str) -> str:
    """A claim's note: ``topic``, its findings per run joined by "; ", then the explanation."""
    return f"{topic}: {'; '.join(findings)}. {explanation}"


def note_taut(evidence: Evidence) -> str:
    parts = []
    for name, column in evidence.columns.items():
        for scenario, (log, summary) in column.items():
            if summary["cable_slack_time_s"] > 0 or float(log.cable_tension_N.min()) <= 0:
                slack = log.cable_tension_N.min(axis=1) <= 0
                last = float(log.t_s[slack].max()) if slack.any() else math.nan
                later = float(log.cable_tension_N[window(log, last + 0.5)].min())
                parts.append(
                    f"{name} {scenario}: slack {summary['cable_slack_time_s']:.2f} s, last at "
                    f"t = {last:.2f} s, min tension after it {later:.3f} N"
                )
    return _findings_note(
        "Slack cables", parts,
        "With `allocation.model_offsets=false` the hover trim places each quadrotor's c.g. (not "
        "its attachment point) at the cable's trimmed end, so a cable attached below the c.g. "
        "starts shorter than its trimmed length by more than its 1-2 cm stretch and is slack "
        "until the quadrotor drops onto it.",
    )  # fmt: skip


def note_attitude(evidence: Evidence) -> str:
    cone, tension = evidence.extra["cone_half_angle_deg"], evidence.extra["min_tension_N"]
    return (
        "Static feasibility (load at rest, exact constraints, multi-start SLSQP phase 1, "
        "`slcli feasibility`) admits larger angles than the report's ≈ 30° / ≈ 20°: the "
        f"geometry limit depends on the cone angle ({cone:g}°), force limit "
        f"({evidence.max_force_N:g} N) and minimum tension ({tension:g} N), which the report "
        "does not give; nothing can be held at rest beyond the cone angle. Where a maneuver "
        "fails inside the static region it is the maneuver or the solver (README: static beside "
        "the `+sweep=attitude_limits` map)."
    )


def note_forces_steady(evidence: Evidence) -> str:
    spread = _both(evidence, DISTURBANCE, lambda log: steady_wrench_change_N(log)[1], "{:.2f} N")
    change, probe = steady_wrench_change_N(evidence.probes["physical design"][0])
    return (
        f"The mean force change is the disturbance's (−2 N y, +1 N z), but the commanded force "
        f"does not settle where the load oscillates (σ over the last 5 s: {spread}). With "
        f"`load_controller.design_model=physical`: ΔF = ({change[0]:+.2f}, {change[1]:+.2f}, "
        f"{change[2]:+.2f}) N, σ {probe:.3f} N."
    )


def note_inferior(evidence: Evidence) -> str:
    rows = []
    for name, column in evidence.columns.items():
        offset, nominal = column[OFFSET], column[NOMINAL]
        rows.append(
            f"{name}: attitude error max {offset[1]['att_err_max_deg']:.2f}° (§5.1 "
            f"{nominal[1]['att_err_max_deg']:.2f}°), peak acceleration "
            f"{float(acceleration_mps2(offset[0]).max()):.2f} m/s² at t = "
            f"{float(offset[0].t_s[np.argmax(acceleration_mps2(offset[0]))]):.2f} s (§5.1 "
            f"{float(acceleration_mps2(nominal[0]).max()):.2f} m/s²)"
        )
    return _findings_note(
        "§5.2 against §5.1", rows,
        "slcli's defaults trim e_RI to the offset moment and predict P_i with the offsets, so the "
        "offsets barely disturb the run; the faithful column (both switched off) shows the "
        "report's picture: a start transient (a slack cable snapping taut gives the acceleration "
        "peak) and large attitude errors.",
    )  # fmt: skip


def note_gravity_feedforward(evidence: Evidence) -> str:
    drag, ki = evidence.extra["load_drag_Nspm"], evidence.extra["integral_gain"]
    speed = 2.0
    settle = _both(evidence, NOMINAL, settle_time_s, "{:.1f} s")
    lag = _both(
        evidence, DISTURBANCE,
        lambda log: 100 * float(np.abs(log.position_error_m[window(log, 34.0, 35.0), 0]).max()),
        "{:.2f} cm",
    )  # fmt: skip
    return (
        "Without the motion feed-forward (faithful: eq. 16 plus gravity) the LQR feedback and "
        "the slow K_pI integral must supply m_l a_des and the drag A_l v: at 2 m/s that is "
        f"{drag * speed:.2f} N, i.e. an integral of {drag * speed / ki:.1f} m s at K_pI = {ki:g}. "
        f"§5.1 settles (1 cm, 0.5°) at: {settle}; §5.3 x error at 34-35 s: {lag}."
    )
