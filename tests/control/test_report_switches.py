"""The report-faithful switches (docs/results/reproduction.md, "Modelling choices and report
errata"): the load controller's feed-forward, the allocation's cable offsets, the trimmed attitude
integral, their validation and the ``+experiment=report_faithful`` overlay; and the one predicted
position P_i."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from slcli.config.build import assemble
from slcli.control.allocation import (
    AllocationGeometry,
    NullspaceQpAllocator,
)
from slcli.control.clearance import ClearanceRows
from slcli.control.constraints import cone_polygon, constraint_count, constraint_rows
from slcli.control.geometric import GeometricForceController, GeometricGains
from slcli.control.interfaces import LoadState, ReferencePreview
from slcli.control.lqr import LqrLoadController
from slcli.control.reach import predicted_position
from slcli.model.params import PlantParams
from slcli.model.rotation import euler_to_matrix, matrix_to_quaternion, quaternions_to_matrices
from slcli.model.state import LOAD_SIZE, POS, QUAD_SIZE, QUAT
from slcli.scenario.terrain.surfaces import FlatTerrain
from slcli.scenario.trajectory import Move, PoseTrajectory
from slcli.sim.trim import hover_trim

RHO = np.array([[0.4, 0.2, 0.1], [0.4, -0.2, 0.1], [-0.4, 0.0, 0.1]])
OFFSETS = np.array([[0.05, 0.04, -0.02], [-0.02, -0.05, -0.05], [-0.04, 0.05, -0.04]])  # eq. 37
HOVER_WRENCH = np.array([0.0, 0.0, 0.4 * 9.81, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def offset_plant(compose: Any) -> PlantParams:
    return assemble(compose("scenario=offset_attachment")).plant


def _geometry() -> AllocationGeometry:
    return AllocationGeometry(RHO, np.full(3, 3.0), 100.0)


# ---------------------------------------------------------------------------------------------
# One P_i
# ---------------------------------------------------------------------------------------------


def test_predicted_position_is_the_stretched_cable_end_minus_the_offset() -> None:
    """P = b + (l + |F| / K_s) F / |F| - o for a 2.5 N force leaning 37 degrees."""
    force = np.array([1.5, 0.0, 2.0])
    position, unit, magnitude = predicted_position(
        (0.4, 0.2, 0.1), tuple(force), (0.05, 0.04, -0.02), 3.0, 100.0
    )
    assert magnitude == pytest.approx(2.5)
    np.testing.assert_allclose(unit, force / 2.5)
    expected = np.array([0.4, 0.2, 0.1]) + (3.0 + 0.025) * force / 2.5 - [0.05, 0.04, -0.02]
    np.testing.assert_allclose(position, expected, atol=1e-15)


def test_allocation_rows_clearance_rows_and_trim_share_one_prediction(
    offset_plant: PlantParams,
) -> None:
    """The separation rows' distances, the clearance rows' heights and the trimmed quadrotor
    positions all come from the same P_i (load yawed and tilted, offsets of eq. 37)."""
    geometry = _geometry()
    rotation = euler_to_matrix(0.1, -0.05, 0.7)
    load_position = np.array([1.0, -2.0, 5.0])
    forces = np.array([[0.3, 0.2, 1.1], [0.25, -0.3, 1.0], [-0.4, 0.0, 2.0]])
    predicted = geometry.predicted_positions(forces, OFFSETS)
    rows = constraint_count(3, 8)
    values, jac, null_jac = np.zeros(rows), np.zeros((rows, 9)), np.zeros((rows, 3), order="F")
    constraint_rows(
        forces.ravel(), np.zeros(3), geometry.null_basis, RHO, OFFSETS, geometry.cable_length_m,
        100.0, geometry.pairs, geometry.order_directions, 1.45, 0.2, 6.0, cone_polygon(45, 8),
        values, jac, null_jac,
    )  # fmt: skip
    distances = [np.linalg.norm(predicted[i] - predicted[j]) for i, j in geometry.pairs]
    np.testing.assert_allclose(1.45 - values[:3], distances, atol=1e-12)
    clearance = ClearanceRows(FlatTerrain(0.0), load_position, rotation, 1.0, 0.01, 3)
    world, _, _ = clearance.positions(forces.ravel(), OFFSETS, geometry)
    np.testing.assert_allclose(world, load_position + predicted @ rotation.T, atol=1e-12)
    # the trim: world-frame forces, each quadrotor's own attitude rotating its offset
    gains = assemble_gains()
    x, _ = hover_trim(
        offset_plant, gains, load_position, matrix_to_quaternion(rotation), forces @ rotation.T
    )
    quads = np.array([x[LOAD_SIZE + QUAD_SIZE * i + POS :][:3] for i in range(3)])
    no_offset = load_position + geometry.predicted_positions(forces, np.zeros((3, 3))) @ rotation.T
    shift = quads - no_offset  # = -R_q,i r_q,i: the offset's length, rotated
    np.testing.assert_allclose(np.linalg.norm(shift, axis=1), np.linalg.norm(OFFSETS, axis=1))


def assemble_gains() -> GeometricGains:
    return GeometricForceController().gains()


# ---------------------------------------------------------------------------------------------
# allocation.model_offsets
# ---------------------------------------------------------------------------------------------


def _hover_allocation(model_offsets: bool, offsets: np.ndarray) -> np.ndarray:
    allocator = NullspaceQpAllocator(model_offsets=model_offsets)
    allocator.reset(_geometry())
    return allocator.allocate(HOVER_WRENCH, offsets).forces_body_N


def test_model_offsets_false_makes_the_allocation_ignore_the_offsets() -> None:
    """With the offsets modelled, eq. 37's offsets move the hover split; with
    ``model_offsets=false`` the split is the one of cables attached at the c.g."""
    at_cg = _hover_allocation(True, np.zeros((3, 3)))
    modelled = _hover_allocation(True, OFFSETS)
    ignored = _hover_allocation(False, OFFSETS)
    assert np.abs(modelled - at_cg).max() > 1e-3
    np.testing.assert_array_equal(ignored, at_cg)
    # and the separations the allocation enforced hold for the c.g. prediction only
    geometry = _geometry()
    predicted = geometry.predicted_positions(ignored, np.zeros((3, 3)))
    distances = [np.linalg.norm(predicted[i] - predicted[j]) for i, j in geometry.pairs]
    assert min(distances) >= 1.45 - 1e-4


def test_model_offsets_false_trims_as_if_attached_at_the_cg(offset_plant: PlantParams) -> None:
    """The trim puts each quadrotor's c.g. at its cable's trimmed end, with no offset moment
    (hence no integral), when the offsets are not modelled."""
    gains = assemble_gains()
    forces = _hover_allocation(False, OFFSETS)
    position, quaternion = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0])
    x, integral = hover_trim(offset_plant, gains, position, quaternion, forces, False, True)
    quads = np.array([x[LOAD_SIZE + QUAD_SIZE * i + POS :][:3] for i in range(3)])
    expected = position + _geometry().predicted_positions(forces, np.zeros((3, 3)))
    np.testing.assert_allclose(quads, expected, atol=1e-12)
    np.testing.assert_array_equal(integral, 0.0)
    x_on, integral_on = hover_trim(offset_plant, gains, position, quaternion, forces, True, True)
    assert np.abs(integral_on).max() > 1e-3


# ---------------------------------------------------------------------------------------------
# quad_controller.trim_integral
# ---------------------------------------------------------------------------------------------


def test_trim_integral_false_starts_e_ri_at_zero(offset_plant: PlantParams) -> None:
    """Eq. 34 "with zero initial conditions": e_RI = 0; the default trims it to -M_offset/K_RI."""
    gains = assemble_gains()
    forces = _hover_allocation(True, OFFSETS)
    position, quaternion = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0])
    x_trim, trimmed = hover_trim(offset_plant, gains, position, quaternion, forces, True, True)
    x_zero, zero = hover_trim(offset_plant, gains, position, quaternion, forces, True, False)
    np.testing.assert_array_equal(zero, 0.0)
    moment = np.array(
        [np.cross(OFFSETS[i], _quad_rotation(x_trim, i).T @ forces[i]) for i in range(3)]
    )
    np.testing.assert_allclose(trimmed, -moment / gains.integral_gain, atol=1e-12)
    np.testing.assert_array_equal(x_trim, x_zero)  # the state itself is the same


def _quad_rotation(x: np.ndarray, i: int) -> np.ndarray:
    b = LOAD_SIZE + QUAD_SIZE * i
    return quaternions_to_matrices(x[b + QUAT : b + QUAT + 4])


# ---------------------------------------------------------------------------------------------
# load_controller.feedforward
# ---------------------------------------------------------------------------------------------


def test_feedforward_gravity_is_eq16_plus_gravity_only(offset_plant: PlantParams) -> None:
    """Mid-way through the §5.1 move and 0.2 m off in y: ``gravity`` gives
    K e + K_pI int e + m_l g e_z (eq. 16 as printed, plus the weight); ``full`` adds exactly
    m_l a_des + A_l v_des."""
    ref = PoseTrajectory(moves=[Move("position", 0.0, 20.0, (5, 3, 8, 10, -10, 70))]).sample(
        np.array([6.0])
    )
    rotation = euler_to_matrix(*ref.euler_rad[0])
    state = LoadState(
        ref.position_m[0] - [0.0, 0.2, 0.0], ref.velocity_mps[0].copy(),
        matrix_to_quaternion(rotation), ref.body_rate_radps[0].copy(), rotation,
    )  # fmt: skip
    wrenches = {}
    for mode in ("gravity", "full"):
        controller = LqrLoadController(feedforward=mode)
        controller.reset(offset_plant)
        wrenches[mode] = controller.wrench(state, ReferencePreview(ref, 0, 1), 0.05)
        gain = controller.gain
    m, g = offset_plant.load_mass_kg, offset_plant.gravity_mps2
    error = np.zeros(12)
    error[1] = 0.2
    expected = gain @ error + np.array([0, 0.075 * 0.2 * 0.05, m * g, 0, 0, 0])
    np.testing.assert_allclose(wrenches["gravity"], expected, atol=1e-12)
    motion = m * ref.acceleration_mps2[0] + offset_plant.load_drag_Nspm * ref.velocity_mps[0]
    assert np.abs(motion).min() > 0.01
    np.testing.assert_allclose(wrenches["full"][:3] - wrenches["gravity"][:3], motion, atol=1e-12)
    np.testing.assert_allclose(wrenches["full"][3:], wrenches["gravity"][3:], atol=1e-12)


# ---------------------------------------------------------------------------------------------
# validation and the overlay
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("override", "allowed"),
    [
        ("load_controller.feedforward=eq16", "allowed: full, gravity"),
        ("allocation.model_offsets=maybe", "must be true or false"),
        ("quad_controller.trim_integral=2", "must be true or false"),
        ("load_controller.design_model=printed", "allowed: report, physical"),
    ],
)
def test_bad_switch_value_is_one_line_and_exit_2(slcli: Any, override: str, allowed: str) -> None:
    result = slcli("run", "scenario=hover", "scenario.duration_s=0.1", override)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [f"slcli: error: {override}: {allowed}"]


def test_report_faithful_overlay_sets_every_switch(compose: Any) -> None:
    default = compose("scenario=offset_attachment")
    faithful = compose("scenario=offset_attachment", "+experiment=report_faithful")
    switches = {
        "load_controller.feedforward": ("full", "gravity"),
        "allocation.model_offsets": (True, False),
        "quad_controller.trim_integral": (True, False),
        "load_controller.design_model": ("report", "report"),
    }
    for key, (ours, report) in switches.items():
        section, name = key.split(".")
        assert (default[section][name], faithful[section][name]) == (ours, report), key
    system = assemble(faithful)
    assert system.allocator.model_offsets is False
    assert system.quad_controller.trim_integral is False
