"""The disturbance-rejecting load controller (slcli.control.wind_rejection) in the closed loop:
a team hovering in a steady wind it is not told about, against the closed-form equilibrium
(docs/wind.md), and the same wind with the estimate switched off or its sign flipped."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from slcli.config.build import assemble
from slcli.control.wind_rejection import (
    FIRST_QUAD,
    LOAD_FORCE,
    DisturbanceRejectingLqr,
    cable_direction_correction,
)
from slcli.model.rotation import quaternions_to_matrices
from slcli.model.state import LOAD_SIZE, OMEGA, POS, QUAD_SIZE, QUAT, VEL, state_size
from slcli.outputs.metrics import separation_violation_pct
from slcli.sim.loop import Outcome, simulate
from slcli.sim.runlog import RunLog
from slcli.sim.system import System

WIND_MPS = np.array([3.0, -1.5, 0.0])
#: a 3.35 m/s steady wind rising over 5 s, then 20 s to settle
HOVER_IN_WIND = (
    "scenario=hover", "scenario.duration_s=25", "+experiment=wind_robust", "wind=constant",
    f"wind.mean_mps=[{WIND_MPS[0]},{WIND_MPS[1]},{WIND_MPS[2]}]", "wind.onset_s=5",
)  # fmt: skip
LAST_S = 2.0  # the equilibrium is read as the mean over the run's last seconds


def _hover(compose: Callable[..., object], *overrides: str) -> tuple[System, Outcome]:
    system = assemble(compose(*HOVER_IN_WIND, *overrides))
    return system, simulate(system)


def _settled(outcome: Outcome, series: np.ndarray) -> np.ndarray:
    log = outcome.log
    return series[log.t_s >= log.t_s[-1] - LAST_S].mean(axis=0)


def test_converged_estimate_is_the_drag_of_the_wind_on_each_body(compose) -> None:
    """At rest in wind w the load's external force is A_l w and each quadrotor's A w: the
    drag on the airspeed minus the drag on the ground speed that the model knows."""
    system, outcome = _hover(compose)
    assert outcome.status == "ok"
    controller = system.load_controller
    assert isinstance(controller, DisturbanceRejectingLqr)
    p = system.plant
    estimate = controller.estimate
    np.testing.assert_allclose(estimate[LOAD_FORCE], p.load_drag_Nspm * WIND_MPS, atol=0.01)
    for i in range(p.n_quadrotors):
        np.testing.assert_allclose(estimate[FIRST_QUAD + i], p.quad_drag_Nspm * WIND_MPS, atol=0.01)


def test_steady_tension_tilt_and_thrust_in_a_constant_wind_match_the_closed_form(
    compose,
) -> None:
    """With the estimate converged the load rests on its reference, level: the cables carry
    m_l g e_z - A_l w in sum (tension sqrt((m_l g)^2 + |A_l w|^2), tilted upwind by
    atan(|A_l w| / m_l g)); each cable carries its allocated force F_i, so the allocation's
    predicted positions (along F_i) are the real ones; each quadrotor's thrust is
    F_i + m g e_z - A w (eq. 23 with its estimate: it leans into the wind)."""
    system, outcome = _hover(compose)
    log, p = outcome.log, system.plant
    g = p.gravity_mps2
    assert outcome.status == "ok"
    drag_N = p.load_drag_Nspm * WIND_MPS
    cables = _settled(outcome, log.cable_force_on_load_N)
    total = cables.sum(axis=0)
    assert np.linalg.norm(total) == pytest.approx(
        math.hypot(p.load_mass_kg * g, float(np.linalg.norm(drag_N))), rel=2e-3
    )
    tilt = math.atan2(float(np.linalg.norm(total[:2])), float(total[2]))
    assert math.degrees(tilt) == pytest.approx(
        math.degrees(math.atan2(float(np.linalg.norm(drag_N)), p.load_mass_kg * g)), abs=0.2
    )
    upwind = -drag_N[:2] / np.linalg.norm(drag_N[:2])
    np.testing.assert_allclose(total[:2] / np.linalg.norm(total[:2]), upwind, atol=5e-3)
    assert np.abs(_settled(outcome, log.position_error_m)).max() < 0.01
    assert math.degrees(float(_settled(outcome, log.attitude_error_rad))) < 0.2
    np.testing.assert_allclose(cables, _settled(outcome, log.allocated_force_N), atol=0.01)
    rotors = log.rotor_speed_radps[-1]
    thrust = (rotors**2 @ p.mixer[3])[:, None] * quaternions_to_matrices(
        log.quad_quaternion_wxyz[-1]
    )[:, :, 2]
    expected = log.cable_force_on_load_N[-1] - p.quad_drag_Nspm * WIND_MPS
    expected[:, 2] += p.quad_mass_kg * g
    np.testing.assert_allclose(thrust, expected, atol=0.02)


@pytest.mark.parametrize(
    "overrides",
    [
        ("load_controller.reject_load=false", "load_controller.reject_quadrotors=false"),
        ("load_controller.reject_quadrotors=false",),
    ],
    ids=["estimate off", "quadrotors off"],
)
def test_without_the_estimate_the_team_misses_the_equilibrium(compose, overrides) -> None:
    """The same wind with the quadrotors' estimate kept out of eq. 23: the cables carry
    F_i + A w, not the allocated F_i, and pitch the load, or the allocation gives up. (The
    load's own drag alone, A_l w at its c.g., the position integral also takes in the end.)"""
    _, outcome = _hover(compose, *overrides)
    log = outcome.log
    if outcome.status != "ok":
        return
    cable_error = np.abs(
        _settled(outcome, log.cable_force_on_load_N) - _settled(outcome, log.allocated_force_N)
    ).max()
    attitude_deg = math.degrees(float(_settled(outcome, log.attitude_error_rad)))
    position_m = np.abs(_settled(outcome, log.position_error_m)).max()
    assert cable_error > 0.1 or attitude_deg > 1.0 or position_m > 0.05


#: a constant moment on the load (world frame; the load stays level, so also its body frame)
MOMENT_NM = np.array([0.06, -0.04, 0.0])
HOVER_WITH_MOMENT = (
    "scenario=hover", "scenario.duration_s=20", "+experiment=wind_robust",
    "scenario.disturbance._target_=slcli.scenario.disturbance.FilteredStep",
    "+scenario.disturbance.start_time_s=2.0", "+scenario.disturbance.force_N=[0,0,0]",
    f"+scenario.disturbance.moment_Nm=[{MOMENT_NM[0]},{MOMENT_NM[1]},{MOMENT_NM[2]}]",
)  # fmt: skip


@pytest.mark.parametrize("sign", [1.0, 0.0, -1.0], ids=["rejected", "off", "sign flipped"])
def test_a_moment_on_the_load_is_estimated_and_rejected(compose, monkeypatch, sign) -> None:
    """A constant moment M on the load (what a c.g. 2 cm off its design point does): the
    moment observer reads M and the wrench's moment rows reject it, so
    the load hovers level. Without it the proportional attitude loop of eq. 12-16 holds M only
    at the error M / K (K the LQR's attitude gain); with the estimate's sign flipped the loop
    feeds the moment back: the load tilts beyond 1.5 M / K or the run diverges."""
    estimated = DisturbanceRejectingLqr.load_moment_Nm.fget
    assert estimated is not None
    if sign < 0.0:
        monkeypatch.setattr(
            DisturbanceRejectingLqr, "load_moment_Nm", property(lambda self: -estimated(self))
        )
    switch = () if sign else ("load_controller.reject_load_moment=false",)
    system = assemble(compose(*HOVER_WITH_MOMENT, *switch))
    outcome = simulate(system)
    log = outcome.log
    gain = np.diag(outcome.lqr_gain[3:6, 3:6]) if outcome.lqr_gain is not None else np.ones(3)
    held_deg = math.degrees(float(np.linalg.norm(MOMENT_NM / gain[:3])))
    if sign < 0.0:
        attitude_deg = math.degrees(float(log.attitude_error_rad.max()))
        assert outcome.status != "ok" or attitude_deg > 1.5 * held_deg
        return
    assert outcome.status == "ok"
    attitude_deg = math.degrees(float(_settled(outcome, log.attitude_error_rad)))
    if sign == 0.0:
        assert attitude_deg == pytest.approx(held_deg, rel=0.15)
        return
    controller = system.load_controller
    assert isinstance(controller, DisturbanceRejectingLqr)
    np.testing.assert_allclose(estimated(controller), MOMENT_NM, atol=2e-3)  # level: world = body
    assert attitude_deg < 0.2


def _state_at(log: RunLog, k: int) -> np.ndarray:
    """The rigid-body entries of the state at log row k (rotor speeds zero)."""
    n = log.quad_position_m.shape[1]
    x = np.zeros(state_size(n))
    rows = (log.load_position_m, log.load_velocity_mps, log.load_quaternion_wxyz,
            log.load_angular_velocity_radps)  # fmt: skip
    for start, series in zip((POS, VEL, QUAT, OMEGA), rows, strict=True):
        x[start : start + series.shape[1]] = series[k]
    for i in range(n):
        b = LOAD_SIZE + QUAD_SIZE * i
        rows = (log.quad_position_m[k, i], log.quad_velocity_mps[k, i],
                log.quad_quaternion_wxyz[k, i], log.quad_angular_velocity_radps[k, i])  # fmt: skip
        for start, value in zip((POS, VEL, QUAT, OMEGA), rows, strict=True):
            x[b + start : b + start + value.size] = value
    return x


def test_the_cable_direction_spring_pulls_across_the_cable_only(compose) -> None:
    """cable_direction_correction at a settled hover is ~0 (each quadrotor at its predicted
    position, eq. 22); moving quadrotor 0 by d, or giving it the velocity u, changes its
    correction by -K d_perp and -D u_perp exactly (perp: across its allocated force F_0),
    moves no other row, and a move along F_0 (the cable's own stretch) changes nothing."""
    system, outcome = _hover(compose)
    log, p = outcome.log, system.plant
    x, forces = _state_at(log, -1), log.allocated_force_N[-1]
    gain, damping = 1.5, 0.7
    settled = cable_direction_correction(p, x, forces, gain, damping)
    assert np.abs(settled).max() < 5e-3
    unit = forces[0] / np.linalg.norm(forces[0])
    across = np.cross(unit, [0.0, 0.0, 1.0])
    across /= np.linalg.norm(across)
    b = LOAD_SIZE
    for entry, coefficient in ((POS, gain), (VEL, damping)):
        for move, expected in ((0.3 * across, -coefficient * 0.3 * across), (0.3 * unit, 0.0)):
            moved = x.copy()
            moved[b + entry : b + entry + 3] += move
            change = cable_direction_correction(p, moved, forces, gain, damping) - settled
            np.testing.assert_allclose(change[0], expected, atol=1e-12)
            np.testing.assert_allclose(change[1:], 0.0, atol=1e-12)


@pytest.mark.parametrize("on", [True, False], ids=["spring", "no spring"])
def test_the_cable_direction_spring_keeps_the_separation_in_a_headwind(compose, on) -> None:
    """The §5.1 maneuver in a 6 m/s wind towards -x (10-s onset): with the spring across the
    cables the quadrotors stay at their predicted positions and keep d_s = 1.45 m apart
    (closest 1.56 m); without it they lag them in the maneuver and come closer than d_s. The
    attitude governor is off in both: it also keeps them apart, by leaning the load."""
    spring = "load_controller.cable_direction_"
    gains = () if on else (f"{spring}gain_Npm=0", f"{spring}damping_Nspm=0")
    system = assemble(
        compose("scenario=nominal", "+experiment=wind_robust", "wind=constant",
                "wind.mean_mps=[-6,0,0]", "wind.onset_s=10", "load_controller.lean_limit_deg=90",
                *gains)
    )  # fmt: skip
    outcome = simulate(system)
    assert outcome.status == "ok"
    closest_m = float(outcome.log.separation_m.min())
    assert (closest_m >= outcome.log.safety_distance_m) == on


def test_in_still_air_the_wind_robust_design_keeps_up_with_lqr_tuned_on_the_push(compose) -> None:
    """§5.3 (a 2 N push on the load at 35 s, no wind): +experiment=wind_robust keeps its
    separation violation and attitude RMS within 1.2 x those of lqr_tuned (measured: 3.5 %
    against 11.1 %, 2.56° against 3.90°)."""
    measured = {}
    for design in ("load_controller=lqr_tuned", "+experiment=wind_robust"):
        outcome = simulate(assemble(compose("scenario=constant_velocity_disturbance", design)))
        assert outcome.status == "ok"
        log = outcome.log
        violation = separation_violation_pct(log.separation_m, log.safety_distance_m).max()
        attitude_rms = math.degrees(float(np.sqrt(np.mean(log.attitude_error_rad**2))))
        measured[design] = np.array([violation, attitude_rms])
    tuned, robust = measured.values()
    assert np.all(robust <= 1.2 * tuned), (tuned, robust)
