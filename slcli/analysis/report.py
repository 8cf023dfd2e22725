"""The reproduction of report §5: every stated result as a claim measured on our runs, report.md.

Figures 2-5 are §5.1 (nominal), 6-9 §5.2 (offset attachment), 10-13 §5.3 (constant velocity
with disturbance); each group is states, errors, forces/separation, 3D trajectory.

Each scenario is run twice: with slcli's defaults and with ``+experiment=report_faithful`` (the
report's choices where slcli's differ). Every claim of §5.1-5.4 gets a row with our number and
whether it agrees in each column; a claim that disagrees gets a note explaining why, backed by
numbers of the same report run: probes (a scenario rerun with one switch changed), an ideal
point-mass load under the same gains, the static attitude-feasibility limits, and measurements
of the runs themselves. The criteria are written in the rows; nothing is tuned to match.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.signal

from slcli.control.reach import predicted_position
from slcli.model.rotation import quaternions_to_matrices
from slcli.outputs.figures.run import RUN_FIGURES
from slcli.outputs.metrics import separation_violation_pct, settling_time
from slcli.sim.runlog import RunLog

NOMINAL, OFFSET, DISTURBANCE = "nominal", "offset_attachment", "constant_velocity_disturbance"
SCENARIOS = (
    (NOMINAL, "§5.1 position and attitude maneuver", 2),
    (OFFSET, "§5.2 cables attached off the quadrotors' c.g.", 6),
    (DISTURBANCE, "§5.3 constant velocity with constant disturbance", 10),
)
COLUMNS = {"default": (), "faithful": ("+experiment=report_faithful",)}
DISTURBANCE_TIME_S = 35.0  # §5.3: the step starts at t = 35 s
DISTURBANCE_N = (0.0, 2.0, -1.0)  # §5.3: 2 N along y, -1 N along z
ACCELERATION_END_S = 7.0  # §5.3: 0 -> 2 m/s from t = 1 s in 6 s


@dataclass(frozen=True)
class Probe:
    """A scenario rerun from the defaults with one switch changed, to isolate one cause."""

    name: str
    scenario: str
    overrides: tuple[str, ...]


PROBES = (
    Probe("physical design", DISTURBANCE, ("load_controller.design_model=physical",)),
    Probe("e_RI from zero", OFFSET, ("quad_controller.trim_integral=false",)),
    Probe("offsets ignored", OFFSET, ("allocation.model_offsets=false",)),
)

Run = tuple[RunLog, dict[str, Any]]


@dataclass(frozen=True)
class Measured:
    text: str
    agrees: bool


@dataclass
class Evidence:
    """Everything the claims and notes read: both columns, the probes and the side analyses."""

    columns: dict[str, dict[str, Run]]
    probes: dict[str, Run]
    attitude_limits_deg: dict[str, float]  # static feasibility: largest angle along each ray
    point_mass_peak_m: dict[str, float]  # ideal point mass under the run's gains, §5.3 step
    max_force_N: float
    cone_face_deg: float  # half-angle of the cone polygon's faces (inscribed in the cone)
    # load_drag_Nspm, integral_gain, physical_velocity_gain, cable_stiffness_Npm,
    # cone_half_angle_deg, min_tension_N
    extra: dict[str, float] = field(default_factory=dict)


Measure = Callable[[dict[str, Run], "Evidence"], Measured]


@dataclass(frozen=True)
class Claim:
    section: str
    statement: str
    criterion: str
    measure: Measure
    explain: Callable[[Evidence], str] | None = None


# ---------------------------------------------------------------------------------------------
# measurements on one run log
# ---------------------------------------------------------------------------------------------


def window(log: RunLog, start_s: float = -math.inf, end_s: float = math.inf) -> np.ndarray:
    return (log.t_s >= start_s) & (log.t_s < end_s)


def violation_pct(log: RunLog, start_s: float = -math.inf, end_s: float = math.inf) -> float:
    """Largest separation violation 100 max(0, d_s - d_ij) / d_s in the window [%]."""
    mask = window(log, start_s, end_s)
    if not mask.any():
        return math.nan
    return float(separation_violation_pct(log.separation_m[mask], log.safety_distance_m).max())


def _rms(values: np.ndarray) -> float:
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
    tail = _rms(series[window(log, log.t_s[-1] - tail_s)])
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


# ---------------------------------------------------------------------------------------------
# the claims
# ---------------------------------------------------------------------------------------------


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


def _settles(column: dict[str, Run], evidence: Evidence) -> Measured:
    t = settle_time_s(column[NOMINAL][0])
    return Measured(f"from t = {t:.1f} s" if math.isfinite(t) else "never", t <= 45.0)


def _acceleration_decays(column: dict[str, Run], evidence: Evidence) -> Measured:
    log = column[NOMINAL][0]
    accel = acceleration_mps2(log)
    peak, tail = float(accel.max()), _rms(accel[window(log, log.t_s[-1] - 10.0)])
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
        f"(attitude RMS {_rms(attitude_error_deg(log)[tail]):.2f}°)",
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


# ---------------------------------------------------------------------------------------------
# the notes for disagreements (numbers from the same report run)
# ---------------------------------------------------------------------------------------------


def _both(evidence: Evidence, scenario: str, f: Callable[[RunLog], float], fmt: str) -> str:
    return ", ".join(
        f"{name} {fmt.format(f(evidence.columns[name][scenario][0]))}" for name in evidence.columns
    )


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


def _note_nominal_violation(evidence: Evidence) -> str:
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


def _note_offset_violation(evidence: Evidence) -> str:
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


def _note_disturbance_before(evidence: Evidence) -> str:
    values = _both(
        evidence, DISTURBANCE, lambda log: violation_pct(log, end_s=DISTURBANCE_TIME_S), "{:.2f} %"
    )
    return (
        f"§5.3 violation before 35 s: {values}. The default adds the motion feed-forward "
        "m_l a_des + A_l v_des to eq. 16; without it (faithful: eq. 16 plus gravity) the "
        "acceleration phase stays under 5 %."
    )


def _note_disturbance_after(evidence: Evidence) -> str:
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


def _note_decay(evidence: Evidence) -> str:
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
        f"attitude RMS over the last 5 s {_rms(attitude_error_deg(probe)[tail]):.2f}°, "
        f"position {100 * _rms(position_error_m(probe)[tail]):.2f} cm."
    )


def _findings_note(topic: str, findings: list[str], explanation: str) -> str:
    """A claim's note: ``topic``, its findings per run joined by "; ", then the explanation."""
    return f"{topic}: {'; '.join(findings)}. {explanation}"


def _note_taut(evidence: Evidence) -> str:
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


def _note_attitude(evidence: Evidence) -> str:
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


def _note_forces_steady(evidence: Evidence) -> str:
    spread = _both(evidence, DISTURBANCE, lambda log: steady_wrench_change_N(log)[1], "{:.2f} N")
    change, probe = steady_wrench_change_N(evidence.probes["physical design"][0])
    return (
        f"The mean force change is the disturbance's (−2 N y, +1 N z), but the commanded force "
        f"does not settle where the load oscillates (σ over the last 5 s: {spread}). With "
        f"`load_controller.design_model=physical`: ΔF = ({change[0]:+.2f}, {change[1]:+.2f}, "
        f"{change[2]:+.2f}) N, σ {probe:.3f} N."
    )


def _note_inferior(evidence: Evidence) -> str:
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


def _note_gravity_feedforward(evidence: Evidence) -> str:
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


CLAIMS = (
    Claim(
        "§5.1",
        "tracking errors small, decay to zero after about 40 s",
        "settled (1 cm, 0.5°) by 45 s",
        _settles,
        _note_gravity_feedforward,
    ),
    Claim(
        "§5.1",
        "load acceleration smooth and moderate, vibrates slowly until it decays",
        "last-10-s RMS < 5 % of the peak",
        _acceleration_decays,
    ),
    Claim(
        "§5.1",
        "the rear quadrotor carries more weight than the two front ones",
        "final vertical cable force",
        _rear_carries_more,
    ),
    Claim(
        "§5.1",
        "separation violations minor: less than 1 %",
        "max violation < 1 %",
        _violation_below(NOMINAL, 1.0),
        _note_nominal_violation,
    ),
    Claim(
        "§5.1",
        "at steady state the constraints hold, settling close to the bound",
        "last 10 s: < 0.1 %, closest ≤ 1.05 d_s",
        _steady_constraints(NOMINAL),
    ),
    Claim(
        "§5.2",
        "position errors inferior to §5.1, still satisfactory",
        "RMS above §5.1's, final < 1 cm",
        _position_inferior,
        _note_inferior,
    ),
    Claim(
        "§5.2",
        "attitude errors most significant, decay, very small at the end",
        "max above §5.1's, final < 0.5°",
        _attitude_significant,
        _note_inferior,
    ),
    Claim(
        "§5.2",
        "load acceleration higher than in §5.1",
        "peak load acceleration above §5.1's",
        _acceleration_higher,
        _note_inferior,
    ),
    Claim(
        "§5.2",
        "separation violation reaches around 25 %",
        "12.5-37.5 %",
        _violation_about(OFFSET, 25.0),
        _note_offset_violation,
    ),
    Claim(
        "§5.2",
        "at steady state the constraints hold, settling close to the bound",
        "last 10 s: < 0.1 %, closest ≤ 1.05 d_s",
        _steady_constraints(OFFSET),
    ),
    Claim(
        "§5.3",
        "x error grows while accelerating, then is compensated",
        "peak in 1-10 s, < 1 cm at 34-35 s",
        _acceleration_error_compensated,
        _note_gravity_feedforward,
    ),
    Claim(
        "§5.3",
        "the acceleration causes a vibrating θ error that decays",
        "30-35 s max < 25 % of 1-10 s max",
        _pitch_vibration_decays,
    ),
    Claim(
        "§5.3",
        "violation before the disturbance under 5 %",
        "max violation before 35 s < 5 %",
        _violation_below(DISTURBANCE, 5.0, end=DISTURBANCE_TIME_S),
        _note_disturbance_before,
    ),
    Claim(
        "§5.3",
        "the disturbance causes errors in all states that decay over time",
        "last-5-s RMS < 20 % of the peak after 35 s",
        _errors_decay_after_step,
        _note_decay,
    ),
    Claim(
        "§5.3",
        "the forces change to compensate and reach a new steady state",
        "ΔF within 0.2 N of (0, −2, 1) N, σ < 0.1 N",
        _forces_new_steady_state,
        _note_forces_steady,
    ),
    Claim(
        "§5.3",
        "the disturbance causes a violation of around 10 %",
        "5-15 % after 35 s",
        _violation_about(DISTURBANCE, 10.0, DISTURBANCE_TIME_S),
        _note_disturbance_after,
    ),
    Claim(
        "§5.3",
        "... which decays over time",
        "last 5 s < 20 % of the peak",
        _violation_decays,
        _note_decay,
    ),
    Claim(
        "§5.4",
        "the system is robust to constant disturbances",
        "§5.3 ok and its errors decay",
        _robust,
        _note_decay,
    ),
    Claim(
        "§5.4",
        "in no simulation the separation went below 1 m",
        "min over §5.1-5.3 ≥ 1 m",
        _never_below_1m,
        _note_disturbance_after,
    ),
    Claim(
        "§5.4",
        "forces always below the maximum allowed",
        "thrust < available, allocated ≤ F_max",
        _forces_below_max,
    ),
    Claim(
        "§5.4",
        "the cables remained taut at all times",
        "min tension > 0 in §5.1-5.3",
        _taut,
        _note_taut,
    ),
    Claim(
        "§5.4",
        "attitude limited to ≈ 30° for φ or θ, ≈ 20° for both",
        "static limits within ±5°",
        _attitude_limits,
        _note_attitude,
    ),
    Claim("§5.4", "ψ is not limited", "§5.1's 70° yaw completes", _yaw_unlimited),
)


def figure_names(first_number: int) -> dict[str, str]:
    return {name: f"fig{first_number + k:02d}.png" for k, name in enumerate(RUN_FIGURES)}


def evaluate(evidence: Evidence) -> list[tuple[Claim, dict[str, Measured]]]:
    """Every claim measured in every column."""
    return [
        (
            claim,
            {name: claim.measure(column, evidence) for name, column in evidence.columns.items()},
        )
        for claim in CLAIMS
    ]


def render_markdown(evidence: Evidence) -> str:
    """report.md: the claim table (both columns), the notes on every disagreement, the runs."""
    names = list(evidence.columns)
    header = " | ".join(f"{name} | agrees" for name in names)
    lines = [
        "# slcli reproduction of the report's simulations (§5)",
        "",
        "Generated by `slcli report`. Every scenario ran twice: with slcli's defaults and with "
        "`+experiment=report_faithful` (eq. 16 with gravity only, the allocation and the hover "
        "trim ignoring the cable offsets, e_RI starting at zero, the printed eq. 12 design "
        "model). A run's status `ok` only means it finished; whether it agrees with the "
        "report is the claim's own column. Criteria are ours (the report states most results "
        "in words); nothing is tuned to match.",
        "",
        f"| § | the report says | criterion | {header} | note |",
        "|---|---|---|" + "---|---|" * len(names) + "---|",
    ]
    notes: list[str] = []
    for claim, measured in evaluate(evidence):
        cells = " | ".join(
            f"{measured[name].text} | {'yes' if measured[name].agrees else '**no**'}"
            for name in names
        )
        note = ""
        if claim.explain is not None and not all(m.agrees for m in measured.values()):
            text = claim.explain(evidence)
            if text not in notes:
                notes.append(text)
            note = f"[{notes.index(text) + 1}](#note-{notes.index(text) + 1})"
        lines.append(
            f"| {claim.section} | {claim.statement} | {claim.criterion} | {cells} | {note} |"
        )
    lines += ["", "## Notes on the disagreements", ""]
    for k, text in enumerate(notes, 1):
        lines += [f'<a id="note-{k}"></a>{k}. {text}', ""]
    lines += ["## Runs", ""]
    lines += [
        "| scenario | column | status | final pos. error | final att. error | min separation | "
        "QP failures |",
        "|---|---|---|---|---|---|---|",
    ]
    for scenario, _, _ in SCENARIOS:
        for name in names:
            s = evidence.columns[name][scenario][1]
            lines.append(
                f"| {scenario} | {name} | {s['status']} {s['status_reason']} | "
                f"{100 * s['pos_err_final_m']:.2f} cm | {s['att_err_final_deg']:.3f}° | "
                f"{s['separation_min_m']:.3f} m | {s['qp_failures']} of {s['qp_solves']} |"
            )
    for probe in PROBES:
        s = evidence.probes[probe.name][1]
        lines.append(
            f"| {probe.scenario} | probe: {' '.join(probe.overrides)} | {s['status']} | "
            f"{100 * s['pos_err_final_m']:.2f} cm | {s['att_err_final_deg']:.3f}° | "
            f"{s['separation_min_m']:.3f} m | {s['qp_failures']} of {s['qp_solves']} |"
        )
    lines.append("")
    for scenario, title, first in SCENARIOS:
        lines += [f"### {title} (`{scenario}`, defaults)", ""]
        lines += [f"![{scenario} {name}]({file})" for name, file in figure_names(first).items()]
        lines.append("")
    return "\n".join(lines)
