"""The attitude governor of the wind-robust load controller (slcli.control.wind_rejection):
the reference leaned towards the force the cables carry, by closed forms of the rotation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from slcli.config.build import assemble
from slcli.control.interfaces import LoadState, ReferencePreview
from slcli.control.wind_rejection import DisturbanceRejectingLqr, leaned_reference
from slcli.sim.loop import simulate


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.acos(float(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0)))


def test_a_force_within_the_limit_leaves_the_reference_alone() -> None:
    reference = Rotation.from_euler("ZYX", [70, -10, 10], degrees=True).as_matrix()
    force = reference[:, 2] * 4.0 + np.array([0.3, 0.0, 0.0])  # 4.3 deg off the body z axis
    assert leaned_reference(reference, force, math.radians(5.0), math.pi) is None
    assert leaned_reference(reference, np.zeros(3), math.radians(5.0), math.pi) is None


@pytest.mark.parametrize("limit_deg", [0.0, 10.0, 20.0])
def test_the_leaned_z_axis_is_at_the_limit_from_the_force_in_their_plane(limit_deg) -> None:
    reference = Rotation.from_euler("ZYX", [70, -10, 10], degrees=True).as_matrix()
    force = np.array([-1.8, 0.4, 3.9])  # a 6 m/s wind towards +x on the load's drag, roughly
    before = _angle(reference[:, 2], force)
    leaned = leaned_reference(reference, force, math.radians(limit_deg), math.pi)
    assert leaned is not None
    np.testing.assert_allclose(leaned.T @ leaned, np.eye(3), atol=1e-12)
    assert np.linalg.det(leaned) == pytest.approx(1.0)
    axis = leaned[:, 2]
    assert math.degrees(_angle(axis, force)) == pytest.approx(limit_deg, abs=1e-9)
    # turned in the plane of the old axis and the force, by the angle beyond the limit
    assert abs(axis @ np.cross(reference[:, 2], force)) < 1e-12
    turn = Rotation.from_matrix(leaned @ reference.T)
    assert math.degrees(turn.magnitude()) == pytest.approx(
        math.degrees(before) - limit_deg, abs=1e-9
    )


def test_the_lean_stops_at_its_cap() -> None:
    """F_CG 40° off a level reference, limit 0°, cap 20°: the reference turns by 20° only,
    towards F_CG, and stays 20° from it."""
    force = np.array([-math.sin(math.radians(40.0)), 0.0, math.cos(math.radians(40.0))])
    leaned = leaned_reference(np.eye(3), force, 0.0, math.radians(20.0))
    assert leaned is not None
    assert math.degrees(Rotation.from_matrix(leaned).magnitude()) == pytest.approx(20.0)
    assert math.degrees(_angle(leaned[:, 2], force)) == pytest.approx(20.0)
    assert leaned[0, 2] < 0.0


def test_a_wind_towards_plus_x_leans_a_level_load_upwind() -> None:
    """The cables hold the load against a drag towards +x: F_CG leans towards -x, and so does
    the leaned reference's z axis (a negative pitch about y, ZYX)."""
    force = np.array([-1.8, 0.0, 3.92])  # A_l w = 0.3 x 6 m/s against m_l g
    leaned = leaned_reference(np.eye(3), force, math.radians(10.0), math.pi)
    assert leaned is not None
    assert leaned[0, 2] < 0.0 and abs(leaned[1, 2]) < 1e-12
    pitch_deg = Rotation.from_matrix(leaned).as_euler("ZYX", degrees=True)[1]
    expected = math.degrees(math.atan2(1.8, 3.92)) - 10.0
    assert pitch_deg == pytest.approx(-expected, abs=1e-9)


def test_the_governors_memory_is_part_of_the_controllers_state(compose) -> None:
    """The mean square attitude error that tightens the limit is restored with the rest of the
    state (a study's restart, the analysis's linearisation through get_state)."""
    system = assemble(
        compose("scenario=nominal", "scenario.duration_s=4", "+experiment=wind_robust",
                "wind=dryden", "wind.intensity=light", "wind.onset_s=2")
    )  # fmt: skip
    assert simulate(system).status == "ok"
    controller = system.load_controller
    assert isinstance(controller, DisturbanceRejectingLqr)
    state = controller.get_state()
    assert state[-1] > 0.0  # turbulence has spread the attitude error
    controller.reset(system.controller_plant)
    assert controller.get_state()[-1] == 0.0
    controller.set_state(state)
    np.testing.assert_array_equal(controller.get_state(), state)


@pytest.mark.parametrize("on", [True, False], ids=["governor", "no governor"])
def test_leaning_carries_the_team_past_the_held_attitude_limit(compose, on) -> None:
    """§5.1 ends at roll 10°, pitch -10°, yaw 70°; held there, a steady wind towards -y has no
    constrained equilibrium above 5.7 m/s (docs/wind.md §2, the cone binds). In 6.5 m/s
    (10-s onset) the governor leans the load towards F_CG and the allocation stays feasible;
    without it the allocation relaxes its rows from 12.7 s on and the run ends infeasible."""
    limit = () if on else ("load_controller.lean_limit_deg=90",)
    system = assemble(
        compose("scenario=nominal", "scenario.duration_s=35", "+experiment=wind_robust",
                "wind=constant", "wind.mean_mps=[0,-6.5,0]", "wind.onset_s=10", *limit)
    )  # fmt: skip
    outcome = simulate(system)
    assert (outcome.status == "ok") == on, outcome.status_reason


def _hover_wrench(compose, spread_deg: float, tilt_deg: float, lean_limit_deg: float) -> np.ndarray:
    """The wrench on a level load at rest on a hover reference, with a team force estimate that
    tilts F_CG by ``tilt_deg`` towards -x and the governor's RMS attitude error ``spread_deg``."""
    system = assemble(compose("scenario=hover", "+experiment=wind_robust"))
    controller = system.load_controller
    assert isinstance(controller, DisturbanceRejectingLqr)
    controller.lean_limit_deg = lean_limit_deg
    p = system.controller_plant
    controller.reset(p)
    drag = p.load_drag_Nspm[0] + p.n_quadrotors * p.quad_drag_Nspm[0]
    load_share = p.load_mass_kg * p.gravity_mps2 * math.tan(math.radians(tilt_deg))
    state = np.zeros(19)
    state[3] = load_share * drag / p.load_drag_Nspm[0]  # d_x: A_l w_hat_x = load_share
    state[6:9] = state[12:15] = state[15:18] = np.nan
    state[18] = math.radians(spread_deg) ** 2
    controller.set_state(state)
    ref = system.trajectory.sample(np.array([0.0]))
    load = LoadState(
        ref.position_m[0].copy(), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.eye(3)
    )
    return controller.wrench(load, ReferencePreview(ref, 0, 1), 0.0)


def test_the_limit_tightens_with_the_spread_of_the_attitude_error(compose) -> None:
    """beta = 35° - 2 x RMS attitude error. F_CG 30° off the z axis: no lean while the error is
    small (the wrench of the governor switched off); with a 5° RMS, beta = 25° and the reference
    leans 5° towards F_CG: a pitch moment K_att,y x (-5°) about the body y axis."""
    off = _hover_wrench(compose, 0.0, 30.0, 90.0)
    np.testing.assert_array_equal(_hover_wrench(compose, 1.0, 30.0, 35.0), off)
    leaned = _hover_wrench(compose, 5.0, 30.0, 35.0)
    np.testing.assert_array_equal(leaned[:3], off[:3])  # the force is the LQR's: not leaned
    system = assemble(compose("scenario=hover", "+experiment=wind_robust"))
    system.load_controller.reset(system.controller_plant)
    expected = system.load_controller.gain[4, 4] * math.radians(-5.0)
    assert leaned[4] - off[4] == pytest.approx(expected, rel=1e-6)
    np.testing.assert_allclose([leaned[3] - off[3], leaned[5] - off[5]], 0.0, atol=1e-12)
