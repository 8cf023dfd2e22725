"""Tests for slcli.control: LQR gains (eq. 12-16, 36), allocation (eq. 17-22), geometric
controller (eq. 23-34), and the closed loop (report §5, §5.1)."""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from slcli.app.hydra_app import compose_config
from slcli.config.build import assemble
from slcli.control.allocation import (
    AllocationGeometry,
    AllocationResult,
    LeastNormAllocator,
    NullspaceQpAllocator,
    SlsqpAllocator,
    SolveStatus,
)
from slcli.control.constraints import cone_polygon, constraint_count, constraint_rows
from slcli.control.gain_cache import lqr_gain
from slcli.control.geometric import (
    GeometricGains,
    attitude_error,
    desired_attitude,
    geometric_control,
)
from slcli.control.interfaces import LoadState, ReferencePreview
from slcli.control.lqr import (
    LqrLoadController,
    augment_with_position_integral,
    simplified_model,
)
from slcli.model.params import PlantParams
from slcli.model.rotation import euler_to_matrix, matrix_to_quaternion
from slcli.model.state import LOAD_SIZE, OMEGA, QUAD_SIZE, QUAT, ROTORS, state_size
from slcli.scenario.trajectory import Move, PoseTrajectory, Reference
from slcli.sim.loop import Outcome, simulate
from slcli.sim.period import allocate_world
from slcli.sim.system import System
from slcli.sim.trim import hover_trim

# Table 3 of the report.
RHO_TABLE3 = np.array([[0.4, 0.2, 0.1], [0.4, -0.2, 0.1], [-0.4, 0.0, 0.1]])
CABLE_LENGTH_M = np.array([3.0, 3.0, 3.0])
STIFFNESS_NPM = 100.0
SAFETY_DISTANCE_M = 1.45
LOAD_MASS_KG = 0.4
GRAVITY = 9.81
HOVER_WRENCH = np.array([0.0, 0.0, LOAD_MASS_KG * GRAVITY, 0.0, 0.0, 0.0])
NO_OFFSETS = np.zeros((3, 3))

Trimmed = tuple[np.ndarray, np.ndarray, np.ndarray, GeometricGains]


@pytest.fixture(scope="module")
def plant() -> PlantParams:
    return assemble(compose_config(["scenario=hover"])).plant


@pytest.fixture()
def geometry() -> AllocationGeometry:
    return AllocationGeometry(RHO_TABLE3, CABLE_LENGTH_M, STIFFNESS_NPM)


def _controller(plant: PlantParams, **settings: object) -> LqrLoadController:
    controller = LqrLoadController(**settings)  # type: ignore[arg-type]
    controller.reset(plant)
    return controller


def _is_hurwitz(matrix: np.ndarray) -> bool:
    return bool(np.linalg.eigvals(matrix).real.max() < 0.0)


def _separations(positions: np.ndarray) -> np.ndarray:
    return np.array(
        [
            np.linalg.norm(positions[i] - positions[j])
            for i, j in itertools.combinations(range(3), 2)
        ]
    )


# ---------------------------------------------------------------------------------------------
# Load wrench controller: LQR (eq. 12-16, 36)
# ---------------------------------------------------------------------------------------------


def test_report_design_model_reproduces_eq36_gains(plant: PlantParams) -> None:
    """Eq. 36 with the printed +A_l/m_l (eq. 12): K_p 0.5, K_v 1.0071, K_att 0.8 and the rate
    gains 0.0955, 0.1246, 0.1308 (the printed three 0.0955 are a typo:
    docs/results/reproduction.md)."""
    gain = _controller(plant, design_model="report").gain
    assert gain.shape == (6, 12)
    expected = np.zeros((6, 12))
    expected[0:3, 0:3] = 0.5 * np.eye(3)
    expected[3:6, 3:6] = 0.8 * np.eye(3)
    expected[0:3, 6:9] = 1.0071 * np.eye(3)
    expected[3:6, 9:12] = np.diag([0.0955, 0.1246, 0.1308])
    np.testing.assert_allclose(np.round(gain, 4), expected, rtol=0, atol=1e-12)


def test_physical_design_model_gives_velocity_gain_04071(plant: PlantParams) -> None:
    """Eq. 12 with the dissipative -A_l/m_l: velocity gain 0.4071, the other gains unchanged."""
    physical = _controller(plant, design_model="physical").gain
    report = _controller(plant, design_model="report").gain
    np.testing.assert_allclose(np.round(np.diag(physical[0:3, 6:9]), 4), [0.4071] * 3, atol=1e-12)
    mask = np.ones((6, 12), dtype=bool)
    mask[0:3, 6:9] = False
    np.testing.assert_allclose(physical[mask], report[mask], atol=1e-9)


@pytest.mark.parametrize("design_model", ["report", "physical"])
def test_lqr_gain_stabilises_the_physical_model(plant: PlantParams, design_model: str) -> None:
    """Both eq. 36 designs make the physical (dissipative) eq. 12 model Hurwitz."""
    a_physical, b = simplified_model(plant, "physical")
    gain = _controller(plant, design_model=design_model).gain
    assert _is_hurwitz(a_physical - b @ gain)


def test_augmented_lqi_gain_is_6x15_and_closed_loop_hurwitz(plant: PlantParams) -> None:
    """LQI (position-error integral as states): K is 6 x 15 and A_aug - B_aug K is Hurwitz."""
    controller = _controller(plant, integral="augmented")
    assert controller.gain.shape == (6, 15)
    a_aug, b_aug = augment_with_position_integral(*simplified_model(plant, "report"))
    assert _is_hurwitz(a_aug - b_aug @ controller.gain)
    # Integral columns: the outermost integrator of each decoupled chain gets sqrt(q_z / r_F)
    # = sqrt(10 / 400), negative because z_dot = -position.
    np.testing.assert_allclose(
        controller.gain[0:3, 12:15], -math.sqrt(10.0 / 400.0) * np.eye(3), atol=1e-6
    )


def _design(plant: PlantParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    a, b = simplified_model(plant)
    controller = LqrLoadController()
    q = np.diag(np.asarray(controller.state_weights, dtype=float))
    return a, b, q, np.diag(np.asarray(controller.input_weights, dtype=float))


def test_lqr_gain_cache_holds_python_controls_gain(
    plant: PlantParams, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first design computes with python-control and stores the gain; the second reads it
    back bit for bit; another weight is another entry."""
    import control

    monkeypatch.setenv("SLCLI_CACHE_DIR", str(tmp_path))
    a, b, q, r = _design(plant)
    computed = lqr_gain(a, b, q, r)
    stored = list((tmp_path / "lqr").glob("*.npy"))
    assert len(stored) == 1
    np.testing.assert_array_equal(computed, np.asarray(control.lqr(a, b, q, r)[0]))
    np.testing.assert_array_equal(lqr_gain(a, b, q, r), computed)
    lqr_gain(a, b, 2.0 * q, r)
    assert len(list((tmp_path / "lqr").glob("*.npy"))) == 2
    np.save(stored[0], np.zeros((2, 2)))  # a damaged entry is recomputed and replaced
    np.testing.assert_array_equal(lqr_gain(a, b, q, r), computed)
    np.testing.assert_array_equal(np.load(stored[0]), computed)


@pytest.mark.parametrize("setting", ["", "unwritable"])
def test_lqr_gain_without_a_usable_cache_is_still_computed(
    plant: PlantParams, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, setting: str
) -> None:
    """SLCLI_CACHE_DIR="" turns the cache off; a cache path that cannot be created is skipped."""
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("SLCLI_CACHE_DIR", setting and str(blocker / "cache"))
    a, b, q, r = _design(plant)
    gain = lqr_gain(a, b, q, r)
    np.testing.assert_allclose(gain[0:3, 0:3], 0.5 * np.eye(3), atol=1e-9)  # sqrt(q_x / r_F)
    assert list(tmp_path.iterdir()) == [blocker]


def test_a_run_with_a_cached_gain_does_not_import_python_control(tmp_path: Path) -> None:
    """What the cache is for: a fresh process whose design is known skips the ~1 s import."""
    snippet = (
        "import sys; from slcli.app.experiment import run_experiment; "
        "run_experiment(['scenario=hover', 'scenario.duration_s=0.05'], None); "
        "print('control' in sys.modules)"
    )
    env = {**os.environ, "SLCLI_CACHE_DIR": str(tmp_path)}
    imported = [
        subprocess.run(
            [sys.executable, "-c", snippet], env=env, capture_output=True, text=True, check=True
        ).stdout.split()[-1]
        for _ in range(2)
    ]
    assert imported == ["True", "False"]


def _state_on_reference(ref: Reference) -> LoadState:
    rotation = euler_to_matrix(*ref.euler_rad[0])
    return LoadState(
        ref.position_m[0].copy(),
        ref.velocity_mps[0].copy(),
        matrix_to_quaternion(rotation),
        ref.body_rate_radps[0].copy(),
        rotation,
    )


def test_lqr_wrench_on_reference_is_the_feedforward(plant: PlantParams) -> None:
    """Zero tracking error: F = m_l (g e_z + a_des) + A_l v_des, M = 0 (eq. 16
    has no gravity term: docs/results/reproduction.md), sampled mid-way through the §5.1 move."""
    trajectory = PoseTrajectory(moves=[Move("position", 0.0, 20.0, (5, 3, 8, 10, -10, 70))])
    ref = trajectory.sample(np.array([6.0]))
    controller = _controller(plant)
    wrench = controller.wrench(_state_on_reference(ref), ReferencePreview(ref, 0, 1), 0.05)
    expected_force = (
        plant.load_mass_kg * (ref.acceleration_mps2[0] + [0.0, 0.0, plant.gravity_mps2])
        + plant.load_drag_Nspm * ref.velocity_mps[0]
    )
    assert np.abs(ref.velocity_mps[0]).min() > 0.1  # the drag term is exercised
    np.testing.assert_allclose(wrench[:3], expected_force, atol=1e-9)
    np.testing.assert_allclose(wrench[3:], 0.0, atol=1e-9)


def test_lqr_feedback_signs_and_position_integral(plant: PlantParams) -> None:
    """Eq. 16: F = ... + K_p e_p + K_pI int e_p pushes toward the reference; a yaw error gives a
    restoring body moment K_att e_att (errors are desired - actual)."""
    ref = PoseTrajectory(start=(0.0, 0.0, 1.0, 0.0, 0.0, 0.0)).sample(np.array([0.0]))
    state = _state_on_reference(ref)
    state.position_m = state.position_m - [0.1, 0.0, 0.0]  # 0.1 m behind in x
    state.rotation = euler_to_matrix(0.0, 0.0, -0.01)
    state.quaternion_wxyz = matrix_to_quaternion(state.rotation)
    controller = _controller(plant)
    gain = controller.gain
    first = controller.wrench(state, ReferencePreview(ref, 0, 1), 1.0)
    second = controller.wrench(state, ReferencePreview(ref, 0, 1), 1.0)
    weight = plant.load_mass_kg * plant.gravity_mps2
    np.testing.assert_allclose(first[:3], [gain[0, 0] * 0.1 + 0.075 * 0.1, 0.0, weight], atol=1e-9)
    np.testing.assert_allclose(second[0] - first[0], 0.075 * 0.1, atol=1e-12)
    assert first[5] == pytest.approx(gain[5, 5] * 0.01, rel=1e-6)
    np.testing.assert_allclose(first[3:5], 0.0, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Allocation (eq. 17-22), Table 3 geometry
# ---------------------------------------------------------------------------------------------


def test_nullspace_qp_hover_spreads_quadrotors_to_safety_distance(
    geometry: AllocationGeometry,
) -> None:
    """Eq. 22 at the hover wrench: the closest pair of predicted positions is at d_s = 1.45 m
    (the separation row binds at the optimum; within the SQP's 1e-5-m convergence, where 1 %
    was 14 mm)."""
    allocator = NullspaceQpAllocator()
    allocator.reset(geometry)
    result = allocator.allocate(HOVER_WRENCH, NO_OFFSETS)
    assert result.status == SolveStatus.SOLVED
    separations = _separations(geometry.predicted_positions(result.forces_body_N, NO_OFFSETS))
    assert separations.min() == pytest.approx(SAFETY_DISTANCE_M, abs=1e-5)


def test_nullspace_qp_hover_rear_quadrotor_carries_twice_the_front_share(
    geometry: AllocationGeometry,
) -> None:
    """Hover split: vertical shares 0.981, 0.981, 1.962 N (rear = 2 x front;
    docs/results/reproduction.md)."""
    allocator = NullspaceQpAllocator()
    allocator.reset(geometry)
    forces = allocator.allocate(HOVER_WRENCH, NO_OFFSETS).forces_body_N
    np.testing.assert_allclose(forces[:, 2], [0.981, 0.981, 1.962], atol=1e-3)


@pytest.mark.parametrize("allocator_class", [NullspaceQpAllocator, SlsqpAllocator])
def test_allocation_reproduces_the_wrench_exactly(
    geometry: AllocationGeometry, allocator_class: type
) -> None:
    """Eq. 19-21: G F = F_CG to machine precision (null-space term adds no wrench)."""
    allocator = allocator_class()
    allocator.reset(geometry)
    forces = allocator.allocate(HOVER_WRENCH, NO_OFFSETS).forces_body_N
    np.testing.assert_allclose(geometry.g @ forces.ravel(), HOVER_WRENCH, atol=1e-12)


def test_nullspace_qp_hover_front_cables_splay_outward_without_crossing(
    geometry: AllocationGeometry,
) -> None:
    """The cheapest local minimum of eq. 22 splays the front cables outward: quadrotor 1
    (attached at +y) stays at +y, quadrotor 2 at -y, the rear one leans back (-x)."""
    allocator = NullspaceQpAllocator()
    allocator.reset(geometry)
    forces = allocator.allocate(HOVER_WRENCH, NO_OFFSETS).forces_body_N
    positions = geometry.predicted_positions(forces, NO_OFFSETS)
    assert forces[0, 1] > 0.05 and forces[1, 1] < -0.05
    assert positions[0, 1] > RHO_TABLE3[0, 1] and positions[1, 1] < RHO_TABLE3[1, 1]
    assert positions[2, 0] < RHO_TABLE3[2, 0]
    assert np.all(forces[:2, 0] > 0.0)  # front cables also lean forward (away from the rear)


def test_least_norm_hover_cables_are_vertical(geometry: AllocationGeometry) -> None:
    """Eq. 20 at the hover wrench: no lateral force on any cable, vertical shares 1:1:2."""
    allocator = LeastNormAllocator()
    allocator.reset(geometry)
    forces = allocator.allocate(HOVER_WRENCH, NO_OFFSETS).forces_body_N
    np.testing.assert_allclose(forces[:, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(forces[:, 2], [0.981, 0.981, 1.962], atol=1e-12)


def _random_feasible_wrenches(count: int, seed: int = 20240531) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [
        np.concatenate(
            [rng.uniform(-0.8, 0.8, 2), [rng.uniform(3.0, 5.0)], rng.uniform(-0.05, 0.05, 3)]
        )
        for _ in range(count)
    ]


def _follow_ramp(
    allocator: NullspaceQpAllocator | SlsqpAllocator,
    geometry: AllocationGeometry,
    target: np.ndarray,
    hold: int = 30,
) -> AllocationResult:
    """Fresh allocator: warm start at hover, ramp to ``target`` in 10 calls, then hold it for
    ``hold`` calls (each period continues the sequential QP from the last one, as in a run)."""
    allocator.reset(geometry)
    result = allocator.allocate(HOVER_WRENCH, NO_OFFSETS)
    for k in range(1, 11):
        result = allocator.allocate(HOVER_WRENCH + (target - HOVER_WRENCH) * k / 10, NO_OFFSETS)
    for _ in range(hold):
        result = allocator.allocate(target, NO_OFFSETS)
    return result


def _constraint_rows(
    geometry: AllocationGeometry, f_ln: np.ndarray, c: np.ndarray, offsets: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """(max h, h, dh/dF, dh/dc) of eq. 22's rows with the allocator's default limits."""
    rows = constraint_count(geometry.n, 8)
    values, jacobian = np.zeros(rows), np.zeros((rows, f_ln.size))
    nullspace = np.zeros((rows, c.size))
    worst = constraint_rows(
        f_ln, c, geometry.null_basis, geometry.load_attachment_m, offsets,
        geometry.cable_length_m, geometry.cable_stiffness_Npm, geometry.pairs,
        geometry.order_directions, SAFETY_DISTANCE_M, 0.2, 6.0, cone_polygon(45.0, 8),
        values, jacobian, nullspace,
    )  # fmt: skip
    return worst, values, jacobian, nullspace


def test_constraint_rows_derivatives_match_central_differences(
    geometry: AllocationGeometry,
) -> None:
    """dh/dF and dh/dc = dh/dF N of eq. 22's rows at a generic point (tilted, stretched cables,
    non-zero quadrotor offsets) agree with central differences of h to 1e-6."""
    rng = np.random.default_rng(7)
    f_ln = geometry.least_norm(HOVER_WRENCH + np.array([0.3, -0.2, 0.5, 0.02, -0.01, 0.01]))
    c = rng.normal(0.0, 0.3, geometry.null_basis.shape[1])
    offsets = rng.normal(0.0, 0.05, (geometry.n, 3))

    def h(f: np.ndarray, cc: np.ndarray) -> np.ndarray:
        worst, values, _, _ = _constraint_rows(geometry, f, cc, offsets)
        assert worst == values.max()
        return values

    worst, values, jacobian, nullspace = _constraint_rows(geometry, f_ln, c, offsets)
    assert worst == values.max()
    forces, step = f_ln + geometry.null_basis @ c, 1e-6
    no_c = np.zeros_like(c)
    by_force = np.stack(
        [(h(forces + step * e, no_c) - h(forces - step * e, no_c)) / (2 * step)
         for e in np.eye(forces.size)],
        axis=1,
    )  # fmt: skip
    by_c = np.stack(
        [(h(f_ln, c + step * e) - h(f_ln, c - step * e)) / (2 * step) for e in np.eye(c.size)],
        axis=1,
    )
    np.testing.assert_allclose(jacobian, by_force, atol=1e-6)
    np.testing.assert_allclose(nullspace, by_c, atol=1e-6)
    np.testing.assert_allclose(nullspace, jacobian @ geometry.null_basis, atol=1e-12)


def test_constraint_rows_report_non_finite_forces_as_nan(geometry: AllocationGeometry) -> None:
    f_ln = geometry.least_norm(HOVER_WRENCH)
    f_ln[4] = np.nan
    worst, *_ = _constraint_rows(geometry, f_ln, np.zeros(geometry.null_basis.shape[1]), NO_OFFSETS)
    assert math.isnan(worst)


@pytest.mark.parametrize("index", range(20))
def test_piqp_and_slsqp_allocators_agree_on_random_wrenches(
    geometry: AllocationGeometry, index: int
) -> None:
    """Eq. 22 by sequential PIQP QPs and by SLSQP on the exact constraints reach the same
    optimum (1e-3 N) on the same family of local minima, both feasible, equal cost ||F||^2."""
    target = _random_feasible_wrenches(20)[index]
    piqp_alloc, slsqp_alloc = NullspaceQpAllocator(), SlsqpAllocator()
    piqp_result = _follow_ramp(piqp_alloc, geometry, target)
    slsqp_result = _follow_ramp(slsqp_alloc, geometry, target)
    assert piqp_result.status == SolveStatus.SOLVED
    assert slsqp_result.status == SolveStatus.SOLVED
    f_piqp, f_slsqp = piqp_result.forces_body_N, slsqp_result.forces_body_N
    assert piqp_alloc.max_violation(f_piqp.ravel(), NO_OFFSETS) <= 1e-6
    assert slsqp_alloc.max_violation(f_slsqp.ravel(), NO_OFFSETS) <= 1e-6
    assert float((f_piqp**2).sum()) == pytest.approx(float((f_slsqp**2).sum()), rel=1e-6)
    np.testing.assert_allclose(f_piqp, f_slsqp, atol=1e-3)


@pytest.fixture(scope="module")
def hover_system() -> System:
    return assemble(compose_config(["scenario=hover", "sim.progress=false"]))


def _state_with_load_attitude(system: System, euler_deg: tuple[float, float, float]) -> np.ndarray:
    n = system.plant.n_quadrotors
    x = np.zeros(state_size(n))
    x[QUAT : QUAT + 4] = matrix_to_quaternion(euler_to_matrix(*np.radians(euler_deg)))
    for i in range(n):
        x[LOAD_SIZE + QUAD_SIZE * i + QUAT] = 1.0  # quadrotors level
    return x


def _fresh_allocate(system: System, x: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    p = system.plant
    system.allocator.reset(
        AllocationGeometry(p.load_attachment_m, p.cable_length_m, p.cable_stiffness_Npm)
    )
    result, forces_world = allocate_world(system, x, wrench)
    assert not result.failed
    return forces_world


@pytest.mark.parametrize("euler_deg", [(0.0, 0.0, 70.0), (10.0, -10.0, 70.0)])
def test_allocation_forces_rotate_with_the_load(
    hover_system: System, euler_deg: tuple[float, float, float]
) -> None:
    """Frames (docs/results/reproduction.md): F_CG is in the world frame, M and rho_i in the body
    frame. For a rotated load the world cable forces are R times those of the level load with
    the body-frame wrench, and they still sum to F_CG with moment R M about the c.g. (eq. 17)."""
    rotation = euler_to_matrix(*np.radians(euler_deg))
    body_wrench = np.array([0.3, -0.2, 4.2, 0.02, -0.01, 0.03])
    level = _fresh_allocate(
        hover_system, _state_with_load_attitude(hover_system, (0, 0, 0)), body_wrench
    )
    world_wrench = np.concatenate([rotation @ body_wrench[:3], body_wrench[3:]])
    rotated = _fresh_allocate(
        hover_system, _state_with_load_attitude(hover_system, euler_deg), world_wrench
    )
    np.testing.assert_allclose(rotated, level @ rotation.T, atol=1e-9)
    np.testing.assert_allclose(rotated.sum(axis=0), world_wrench[:3], atol=1e-9)
    arms_world = hover_system.plant.load_attachment_m @ rotation.T
    moment_world = np.cross(arms_world, rotated).sum(axis=0)
    np.testing.assert_allclose(moment_world, rotation @ body_wrench[3:], atol=1e-9)


@pytest.mark.parametrize("allocator_class", [NullspaceQpAllocator, SlsqpAllocator])
def test_infeasible_request_is_flagged_with_least_norm_fallback(
    geometry: AllocationGeometry, allocator_class: type
) -> None:
    """Eq. 22 infeasible (F_max = 1 N < 1.962 N needed by the rear cable): flagged failure,
    the least-norm split of eq. 20 returned, no exception."""
    allocator = allocator_class(max_force_N=1.0)
    allocator.reset(geometry)
    result = allocator.allocate(HOVER_WRENCH, NO_OFFSETS)
    assert result.failed
    assert result.status == SolveStatus.INFEASIBLE
    np.testing.assert_allclose(
        result.forces_body_N.ravel(), geometry.least_norm(HOVER_WRENCH), atol=1e-12
    )


@pytest.mark.parametrize("allocator_class", [NullspaceQpAllocator, SlsqpAllocator])
def test_infeasible_request_after_feasible_is_flagged_and_recovers(
    geometry: AllocationGeometry, allocator_class: type
) -> None:
    """An impossible wrench mid-run (30 N > 3 x F_max) is flagged without raising; the
    null-space term of the last feasible solve is kept, and the next feasible wrench solves.
    (The PIQP allocator does this with its elastic mode off; see the RELAXED test below.)"""
    allocator = (
        allocator_class(elastic=False)
        if allocator_class is NullspaceQpAllocator
        else (allocator_class())
    )
    allocator.reset(geometry)
    hover = allocator.allocate(HOVER_WRENCH, NO_OFFSETS).forces_body_N
    impossible = np.array([0.0, 0.0, 30.0, 0.0, 0.0, 0.0])
    result = allocator.allocate(impossible, NO_OFFSETS)
    assert result.failed
    kept = geometry.null_basis.T @ (result.forces_body_N.ravel() - geometry.least_norm(impossible))
    expected = geometry.null_basis.T @ (hover.ravel() - geometry.least_norm(HOVER_WRENCH))
    np.testing.assert_allclose(kept, expected, atol=1e-9)
    recovered = allocator.allocate(HOVER_WRENCH, NO_OFFSETS)
    assert not recovered.failed
    np.testing.assert_allclose(recovered.forces_body_N, hover, atol=1e-6)


def test_elastic_mode_returns_least_violating_allocation_flagged_relaxed(
    geometry: AllocationGeometry,
) -> None:
    """With elastic mode (default) an impossible request yields a usable, RELAXED allocation:
    G F = wrench still holds exactly, the force limit is exceeded (it must be, 30 N > 3 x 6 N),
    and the next feasible wrench is solved exactly again."""
    allocator = NullspaceQpAllocator()
    allocator.reset(geometry)
    hover = allocator.allocate(HOVER_WRENCH, NO_OFFSETS).forces_body_N
    impossible = np.array([0.0, 0.0, 30.0, 0.0, 0.0, 0.0])
    result = allocator.allocate(impossible, NO_OFFSETS)
    assert result.status == SolveStatus.RELAXED and not result.failed
    np.testing.assert_allclose(geometry.g @ result.forces_body_N.ravel(), impossible, atol=1e-9)
    assert allocator.max_violation(result.forces_body_N.ravel(), NO_OFFSETS) > 1.0
    for _ in range(20):
        recovered = allocator.allocate(HOVER_WRENCH, NO_OFFSETS)
    assert recovered.status == SolveStatus.SOLVED
    np.testing.assert_allclose(recovered.forces_body_N, hover, atol=1e-5)


def test_nullspace_qp_recovers_after_non_finite_wrench(geometry: AllocationGeometry) -> None:
    """A NaN wrench is flagged; the following finite hover wrench must solve again."""
    allocator = NullspaceQpAllocator()
    allocator.reset(geometry)
    allocator.allocate(HOVER_WRENCH, NO_OFFSETS)
    assert allocator.allocate(np.array([np.nan, 0, 3.0, 0, 0, 0]), NO_OFFSETS).failed
    assert not allocator.allocate(HOVER_WRENCH, NO_OFFSETS).failed


# ---------------------------------------------------------------------------------------------
# Geometric quadrotor controller (eq. 26-30)
# ---------------------------------------------------------------------------------------------


def _as_tuple(matrix: np.ndarray) -> tuple:
    return tuple(tuple(float(v) for v in row) for row in matrix)


@pytest.mark.parametrize(
    "force",
    [(0.0, 0.0, 9.0), (0.5, -0.3, 6.0), (-2.0, 1.0, 4.0), (1.0, 0.0, 0.0), (0.0, 3.0, 0.1)],
)
def test_desired_attitude_z_along_force_and_proper_rotation(
    force: tuple[float, float, float],
) -> None:
    """Eq. 26-29: z_des = F / |F|, R_des orthonormal with det +1, y_des normal to x_arb
    (except in the F // x_arb fallback) and x_des in the (z_des, x_arb) half-plane."""
    reference_x = (1.0, 0.0, 0.0)
    r_des = np.array(desired_attitude(force, reference_x))
    f = np.asarray(force)
    np.testing.assert_allclose(r_des[:, 2], f / np.linalg.norm(f), atol=1e-12)
    np.testing.assert_allclose(r_des.T @ r_des, np.eye(3), atol=1e-12)
    assert np.linalg.det(r_des) == pytest.approx(1.0, abs=1e-12)
    if np.linalg.norm(np.cross(f, reference_x)) > 1e-6:
        assert abs(r_des[:, 1] @ reference_x) < 1e-12
        assert r_des[:, 0] @ reference_x > 0.0


def test_attitude_error_is_zero_at_the_desired_attitude() -> None:
    """Eq. 30: e_R(R, R) = 0."""
    rotation = Rotation.from_euler("ZYX", [70, -10, 10], degrees=True).as_matrix()
    np.testing.assert_allclose(
        attitude_error(_as_tuple(rotation), _as_tuple(rotation)), 0.0, atol=1e-15
    )


def test_attitude_error_small_x_rotation_is_along_x_with_the_angle() -> None:
    """Eq. 30 for R = Rx(theta), R_d = I: e_R = (sin theta, 0, 0) ~ (theta, 0, 0)."""
    angle = 0.01
    rotation = Rotation.from_rotvec([angle, 0.0, 0.0]).as_matrix()
    error = np.array(attitude_error(_as_tuple(rotation), _as_tuple(np.eye(3))))
    np.testing.assert_allclose(error, [math.sin(angle), 0.0, 0.0], atol=1e-15)
    assert error[0] == pytest.approx(angle, rel=1e-4)
    reverse = np.array(attitude_error(_as_tuple(np.eye(3)), _as_tuple(rotation)))
    np.testing.assert_allclose(reverse, -error, atol=1e-15)


def test_attitude_error_is_sine_of_relative_rotation() -> None:
    """Eq. 30 in general: e_R = sin(theta) k for R_d^T R = exp(theta k^), random attitudes."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        r_des = Rotation.random(random_state=rng).as_matrix()
        relative = Rotation.from_rotvec(rng.uniform(-1.2, 1.2, 3))
        rotation = r_des @ relative.as_matrix()
        angle = relative.magnitude()
        expected = math.sin(angle) * relative.as_rotvec() / angle
        error = attitude_error(_as_tuple(rotation), _as_tuple(r_des))
        np.testing.assert_allclose(error, expected, atol=1e-12)


@pytest.fixture()
def trimmed(hover_system: System) -> Trimmed:
    """Hover trim of the least-norm (vertical-cable) split: state, integral, forces."""
    p = hover_system.plant
    geometry = AllocationGeometry(p.load_attachment_m, p.cable_length_m, p.cable_stiffness_Npm)
    forces = geometry.least_norm(HOVER_WRENCH).reshape(-1, 3)
    gains = hover_system.quad_controller.gains()
    x, integral = hover_trim(p, gains, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0, 0, 0]), forces)
    return x, integral, forces, gains


def _commanded_wrench(
    system: System,
    trimmed: Trimmed,
    v_des: tuple[float, float, float] = (0.0, 0.0, 0.0),
    a_des: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """(tau, T) per quadrotor behind the rotor commands of geometric_control (eq. 4 forward)."""
    x, integral, forces, gains = trimmed
    p = system.plant
    command = np.zeros((p.n_quadrotors, 4))
    geometric_control(x, p, gains, forces, v_des, a_des, integral.copy(), 0.0, command)
    return (p.mixer @ (command**2).T).T


def test_geometric_control_at_hover_trim_commands_the_trimmed_rotor_speeds(
    hover_system: System, trimmed: Trimmed
) -> None:
    """Eq. 23-34 at the §5 trim: zero moment, thrust |F_i + m g e_z|, rotor speeds unchanged."""
    x, integral, forces, gains = trimmed
    p = hover_system.plant
    wrench = _commanded_wrench(hover_system, trimmed)
    np.testing.assert_allclose(wrench[:, :3], 0.0, atol=1e-9)
    np.testing.assert_allclose(wrench[:, 3], forces[:, 2] + p.quad_mass_kg * p.gravity_mps2)
    command = np.zeros((3, 4))
    geometric_control(x, p, gains, forces, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), integral, 0.0, command)
    for i in range(3):
        b = LOAD_SIZE + QUAD_SIZE * i + ROTORS
        np.testing.assert_allclose(command[i], x[b : b + 4], rtol=1e-12)


def test_geometric_control_moment_terms_of_eq34(hover_system: System, trimmed: Trimmed) -> None:
    """Eq. 34: M = -K_R e_R - K_Omega Omega - K_RI e_RI + Omega x I Omega; eq. 24-25: thrust
    = F_des . b_3 (quadrotor 0 tilted by theta about x, spinning, with an integral state)."""
    x, integral, forces, gains = trimmed
    p = hover_system.plant
    theta = 0.02
    omega = np.array([0.1, -0.05, 0.2])
    b = LOAD_SIZE + QUAD_SIZE * 0
    x[b + QUAT : b + QUAT + 4] = matrix_to_quaternion(
        Rotation.from_rotvec([theta, 0, 0]).as_matrix()
    )
    x[b + OMEGA : b + OMEGA + 3] = omega
    integral[0] = [0.02, -0.01, 0.005]
    wrench = _commanded_wrench(hover_system, trimmed)
    e_r = np.array([math.sin(theta), 0.0, 0.0])
    inertia = p.quad_inertia_kgm2
    expected = (
        -gains.attitude_gain * e_r
        - gains.rate_gain * omega
        - gains.integral_gain * integral[0]
        + np.cross(omega, inertia * omega)
    )
    np.testing.assert_allclose(wrench[0, :3], expected, atol=1e-9)
    f_des = forces[0, 2] + p.quad_mass_kg * p.gravity_mps2
    assert wrench[0, 3] == pytest.approx(f_des * math.cos(theta), rel=1e-9)
    np.testing.assert_allclose(wrench[1:, :3], 0.0, atol=1e-9)  # the others are untouched


def test_geometric_control_feedforward_of_eq23(hover_system: System, trimmed: Trimmed) -> None:
    """Eq. 23: F_des = F_i + A v_des + m g e_z + m a_des (load's desired motion, vertical here
    so the attitude stays level and the thrust carries the whole feed-forward)."""
    forces = trimmed[2]
    p = hover_system.plant
    v_des, a_des = (0.0, 0.0, 0.8), (0.0, 0.0, 0.5)
    wrench = _commanded_wrench(hover_system, trimmed, v_des, a_des)
    expected = forces[:, 2] + p.quad_drag_Nspm[2] * 0.8 + p.quad_mass_kg * (p.gravity_mps2 + 0.5)
    np.testing.assert_allclose(wrench[:, 3], expected, rtol=1e-12)
    np.testing.assert_allclose(wrench[:, :3], 0.0, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# Closed loop (report §5, §5.1)
# ---------------------------------------------------------------------------------------------


def test_closed_loop_hover_from_trim_stays_put() -> None:
    """§5 initial condition: from the hover trim of one allocation the load stays at (0, 0, 1 m)
    for 30 s (measured 1.4e-15 m: the trim is exact; 1e-9 m leaves rounding growth over 30 000
    steps, a 1-mm bound would pass a trim 10^12 times worse) and no allocation fails."""
    system = assemble(
        compose_config(["scenario=hover", "scenario.duration_s=30", "sim.progress=false"])
    )
    outcome = simulate(system)
    log = outcome.log
    assert outcome.status == "ok", outcome.status_reason
    assert log.t_s[-1] == pytest.approx(30.0)
    deviation = np.linalg.norm(log.load_position_m - np.array([0.0, 0.0, 1.0]), axis=1)
    assert deviation.max() < 1e-9
    assert int(log.qp_failed.sum()) == 0
    assert log.qp_failed.size == 600  # one allocation per T_opt = 0.05 s


@pytest.fixture(scope="module")
def nominal() -> tuple[Outcome, System]:
    system = assemble(compose_config(["scenario=nominal", "sim.progress=false"]))
    return simulate(system), system


@pytest.mark.slow
def test_nominal_maneuver_converges_at_60s(nominal: tuple[Outcome, System]) -> None:
    """§5.1: (0,0,1) -> (5,3,8) m, (10,-10,70) deg in 20 s; at 60 s status ok, no allocation
    failure, position error < 1 mm and attitude error < 0.01 deg (measured 0.23 mm, 0.0029 deg:
    ~4x, room for other BLAS/CPU rounding in PIQP's iterates, not for a real change)."""
    outcome, _ = nominal
    log = outcome.log
    assert outcome.status == "ok", outcome.status_reason
    assert log.t_s[-1] == pytest.approx(60.0)
    assert np.linalg.norm(log.position_error_m[-1]) < 1e-3
    assert math.degrees(log.attitude_error_rad[-1]) < 0.01
    np.testing.assert_allclose(log.load_position_m[-1], [5.0, 3.0, 8.0], atol=1e-3)
    np.testing.assert_allclose(np.degrees(log.load_euler_rad[-1]), [10.0, -10.0, 70.0], atol=0.01)
    assert int(log.qp_failed.sum()) == 0


@pytest.mark.slow
def test_nominal_maneuver_cables_stay_taut(nominal: tuple[Outcome, System]) -> None:
    """Eq. 10-11: every cable carries tension > 0 at every logged sample of §5.1."""
    log = nominal[0].log
    assert log.cable_tension_N.min() > 0.0
    assert log.cable_stretch_m.min() > 0.0


@pytest.mark.slow
def test_nominal_maneuver_respects_force_and_thrust_limits(
    nominal: tuple[Outcome, System],
) -> None:
    """§5.1: allocated |F_i| <= max_force_N (eq. 22) and rotor thrust below 4 k w_max^2."""
    outcome, system = nominal
    log = outcome.log
    max_force = float(system.allocator.max_force_N)  # type: ignore[attr-defined]
    assert np.linalg.norm(log.allocated_force_N, axis=2).max() < max_force
    assert log.thrust_N.max() < system.max_thrust_N
    assert log.rotor_speed_radps.max() <= system.plant.rotor_speed_max_radps


@pytest.mark.parametrize("move_weight", [0.0, 4.0, 19.0])
def test_move_suppression_filters_the_internal_forces_to_their_optimum(
    geometry: AllocationGeometry, move_weight: float
) -> None:
    """With no row binding (separation 0, cone 89°, taut 0) the optimum of eq. 22 is the
    least-norm split, c = 0. Started off it at c_0, each period minimises |c|^2 + w |c - c_prev|^2,
    whose minimiser is c_prev w / (1 + w): the null-space term decays as (w / (1 + w))^k, and
    the wrench stays exact."""
    allocator = NullspaceQpAllocator(
        safety_distance_m=0.0, cone_half_angle_deg=89.0, min_tension_N=0.0, max_force_N=100.0,
        move_weight=move_weight, accept_feasible_step=False,
    )  # fmt: skip
    allocator.reset(geometry)
    start = np.array([0.1, -0.05, 0.08])
    f_ln = geometry.least_norm(HOVER_WRENCH)
    allocator.warm_start((f_ln + geometry.null_basis @ start).reshape(-1, 3))
    ratio = move_weight / (1.0 + move_weight)
    for period in range(1, 4):
        result = allocator.allocate(HOVER_WRENCH, NO_OFFSETS)
        assert result.status == SolveStatus.SOLVED
        np.testing.assert_allclose(allocator.solution, start * ratio**period, atol=1e-6)
        np.testing.assert_allclose(
            geometry.g @ result.forces_body_N.ravel(), HOVER_WRENCH, atol=1e-12
        )
