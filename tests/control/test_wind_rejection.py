"""The disturbance-rejecting load controller (slcli.control.wind_rejection) in the closed loop:
a team hovering in a steady wind it is not told about, against the closed-form equilibrium
(docs/wind.md), and the same wind with the estimate switched off or its sign flipped."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from slcli.config.build import assemble
from slcli.control.wind_rejection import FIRST_QUAD, LOAD_FORCE, DisturbanceRejectingLqr
from slcli.model.rotation import quaternions_to_matrices
from slcli.sim.loop import Outcome, simulate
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
