"""The two MPCs of the report's §3 alternative: the wrench MPC (slcli.control.mpc) and the
cable-force MPC (slcli.control.mpc_forces), against control oracles: the infinite-horizon
discrete LQR (python-control ``dlqr``) of the same weights on the same discretised model, the
cable limits written out with norms and angles, G built from cross products (eq. 17-19), the
separation of the predicted quadrotor positions, and the LQR's own error vector."""

from __future__ import annotations

import itertools
import math

import control
import numpy as np
import pytest

from slcli.app.hydra_app import compose_config
from slcli.config.build import assemble
from slcli.control.allocation import AllocationGeometry, NullspaceQpAllocator, SolveStatus
from slcli.control.lqr import LoadState, LqrLoadController
from slcli.control.mpc import (
    STATES,
    ModelPreview,
    MpcLoadController,
    discrete_load_model,
    frame_matrix,
)
from slcli.control.mpc_forces import MpcForceController
from slcli.model.params import PlantParams
from slcli.model.rotation import euler_to_matrix, matrix_to_quaternion
from slcli.scenario.trajectory import ReferencePoint

GRAVITY = 9.81
HOVER_Z_M = 1.0
#: PIQP stops at eps_abs = 1e-8 on the KKT residual; measured agreement with dlqr: ~1e-8
#: (terminal cost lqr) and ~2e-7 (N = 400, stage terminal cost). 1e-5 leaves rounding room.
GAIN_TOL = 1e-5


@pytest.fixture(scope="module")
def plant() -> PlantParams:
    return assemble(compose_config(["scenario=hover"])).plant


def _reference(
    position: tuple[float, float, float] = (0.0, 0.0, HOVER_Z_M),
    yaw_deg: float = 0.0,
    t_s: float = 0.0,
) -> ReferencePoint:
    rotation = euler_to_matrix(0.0, 0.0, math.radians(yaw_deg))
    return ReferencePoint(t_s, np.array(position), np.zeros(3), np.zeros(3), rotation, np.zeros(3))


def _state(
    position: tuple[float, float, float], yaw_deg: float = 0.0, velocity=(0.0, 0.0, 0.0)
) -> LoadState:
    rotation = euler_to_matrix(0.0, 0.0, math.radians(yaw_deg))
    return LoadState(
        np.array(position, dtype=float), np.array(velocity, dtype=float),
        matrix_to_quaternion(rotation), np.zeros(3), rotation,
    )  # fmt: skip


def _mpc(plant: PlantParams, **settings: object) -> MpcLoadController:
    controller = MpcLoadController(**settings)  # type: ignore[arg-type]
    controller.reset(plant)
    return controller


def _regulation_preview(controller: MpcLoadController, x0: np.ndarray) -> ModelPreview:
    """Zero reference, no gravity, no feed-forward: the first move is -K x0 when unconstrained."""
    n = controller.horizon_steps
    return ModelPreview(
        x0, np.zeros((n + 1, STATES)), np.zeros((n, 6)), np.zeros((n, STATES)),
        np.tile(np.eye(3), (n, 1, 1)), np.zeros(12),
    )  # fmt: skip


def _implicit_gain(controller: MpcLoadController) -> np.ndarray:
    """The MPC's first move as a linear map of the initial state, one unit state at a time."""
    columns = []
    for j in range(STATES):
        inputs = controller.solve(_regulation_preview(controller, np.eye(STATES)[j]))
        assert inputs is not None
        columns.append(-inputs[0])
    return np.array(columns).T


def _dlqr_gain(plant: PlantParams, controller: MpcLoadController) -> np.ndarray:
    model = discrete_load_model(plant, controller.design_model, controller.step_s)
    q = np.diag(np.concatenate([controller.state_weights, controller.integral_weights]))
    r = np.diag(np.asarray(controller.input_weights, dtype=float))
    return np.asarray(control.dlqr(model.a, model.b, q, r)[0])


def numpy_geometry_matrix(rho: np.ndarray) -> np.ndarray:
    """G of eq. 18-19 from its definition: sum F_i = F, sum rho_i x F_i = M."""
    return np.array([np.concatenate([e, np.cross(r, e)]) for r in rho for e in np.eye(3)]).T


def cable_limit_violation(
    forces: np.ndarray, limits: NullspaceQpAllocator | MpcLoadController
) -> float:
    """Largest violation of T_min <= |F_i| <= F_max and angle(F_i, z) <= alpha [N or rad]."""
    worst = -math.inf
    for f in forces:
        size = float(np.linalg.norm(f))
        angle = math.acos(min(1.0, f[2] / size))
        worst = max(
            worst, limits.min_tension_N - size, size - limits.max_force_N,
            angle - math.radians(limits.cone_half_angle_deg),
        )  # fmt: skip
    return worst


# ---------------------------------------------------------------------------------------------
# the wrench MPC
# ---------------------------------------------------------------------------------------------


def test_unconstrained_mpc_with_long_horizon_matches_the_infinite_horizon_lqr(plant) -> None:
    """N = 400 steps (20 s) with the stage cost as terminal cost: the receding-horizon gain has
    converged to python-control's dlqr gain of the same weights on the same model."""
    controller = _mpc(plant, wrench_bounds="none", terminal_cost="stage", horizon_steps=400)
    expected = _dlqr_gain(plant, controller)
    np.testing.assert_allclose(_implicit_gain(controller), expected, rtol=0, atol=GAIN_TOL)
    short = _mpc(plant, wrench_bounds="none", terminal_cost="stage", horizon_steps=10)
    assert np.abs(_implicit_gain(short) - expected).max() > 100 * GAIN_TOL  # N matters


@pytest.mark.parametrize("design_model", ["physical", "report"])
def test_riccati_terminal_cost_gives_the_lqr_gain_at_the_working_horizon(
    plant, design_model
) -> None:
    """N = 40 with the Riccati terminal cost: the first move is the dlqr law, and ``gain`` is it."""
    controller = _mpc(plant, wrench_bounds="none", design_model=design_model)
    expected = _dlqr_gain(plant, controller)
    np.testing.assert_allclose(controller.gain, expected, rtol=0, atol=GAIN_TOL)
    np.testing.assert_allclose(_implicit_gain(controller), expected, rtol=0, atol=GAIN_TOL)


def test_step_zero_carries_the_lqr_error_vector_and_the_hover_feedforward(plant) -> None:
    """A yawed, displaced, rolling load: the MPC's step-0 error is the LQR's (eq. 13), and a load
    at rest on its reference gets exactly the weight m_l g (nothing to correct)."""
    rotation = euler_to_matrix(0.1, -0.05, 1.2)
    state = LoadState(
        np.array([0.3, -0.2, 1.1]), np.array([0.1, 0.0, -0.2]), matrix_to_quaternion(rotation),
        np.array([0.05, 0.0, 0.1]), rotation,
    )  # fmt: skip
    ref = _reference(yaw_deg=70.0)
    controller = _mpc(plant)
    preview = controller.model_preview(state, [ref])
    np.testing.assert_allclose(preview.tracking_error, LqrLoadController().error_vector(state, ref))
    at_rest = _mpc(plant).wrench(_state((0.0, 0.0, HOVER_Z_M)), [_reference()], 0.05)
    np.testing.assert_allclose(at_rest, [0, 0, plant.load_mass_kg * GRAVITY, 0, 0, 0], atol=1e-7)


def test_box_lies_inside_the_cable_limits_and_binds_exactly(plant) -> None:
    """Every corner of the derived box is split (eq. 20) into forces within the cable limits; a
    3 m position error saturates the force on the box's face and the face holds exactly."""
    controller = _mpc(plant, wrench_bounds="box")
    g = numpy_geometry_matrix(plant.load_attachment_m)
    split = g.T @ np.linalg.inv(g @ g.T)
    for corner in itertools.product(*zip(controller.lower, controller.upper, strict=True)):
        forces = (split @ np.array(corner)).reshape(-1, 3)
        assert cable_limit_violation(forces, controller) <= 1e-9
    unconstrained = _mpc(plant, wrench_bounds="none")
    state, ref = _state((3.0, 0.0, HOVER_Z_M)), _reference()
    free = unconstrained.wrench(state, [ref], 0.05)
    assert free[0] < controller.lower[0] - 1.0  # the bound is made binding on purpose
    bound = controller.wrench(state, [ref], 0.05)
    assert bound[0] == pytest.approx(controller.lower[0], abs=1e-7)
    assert np.all(bound >= controller.lower - 1e-7) and np.all(bound <= controller.upper + 1e-7)


def test_box_turns_with_the_load(plant) -> None:
    """The bounds are load-frame bounds: yawed 90 deg, a world x error meets the box's body-y
    face (the F_y extent), not its x face."""
    controller = _mpc(plant, wrench_bounds="box")
    assert abs(controller.upper[1] - controller.upper[0]) > 1e-3  # the two faces differ
    yawed = controller.wrench(
        _state((3.0, 0.0, HOVER_Z_M), yaw_deg=90.0), [_reference(yaw_deg=90.0)], 0.05
    )
    assert yawed[0] == pytest.approx(-controller.upper[1], abs=1e-7)


def test_polytope_rows_bind_exactly_and_the_split_keeps_the_cable_limits(plant) -> None:
    """``polytope``: a 10 m error drives the wrench onto a row of the least-norm polytope; the
    row holds to the solver's tolerance and the least-norm cable forces keep T_min, F_max and
    the cone (checked with norms and angles, not with the rows)."""
    controller = _mpc(plant, wrench_bounds="polytope")
    state, ref = _state((10.0, 0.0, HOVER_Z_M)), [_reference()]
    free = _mpc(plant, wrench_bounds="none").wrench(state, ref, 0.05)
    assert (controller.rows @ free - controller.row_bounds).max() > 0.1  # made binding
    wrench = controller.wrench(state, ref, 0.05)
    slack = controller.rows @ wrench - controller.row_bounds  # level load: body = world
    assert slack.max() <= 1e-7
    assert slack.max() >= -1e-6  # a row is active
    g = numpy_geometry_matrix(plant.load_attachment_m)
    forces = (g.T @ np.linalg.solve(g @ g.T, wrench)).reshape(-1, 3)
    assert cable_limit_violation(forces, controller) <= 1e-6


def test_an_active_set_guess_is_kept_only_where_it_solves_the_qp(plant) -> None:
    """A 10 m error drives the wrench onto its box. Guessing the bounds PIQP found active, the
    same period is solved without PIQP (0 iterations) to PIQP's wrench. Guessing no bound
    active is refused (that point breaks a bound), so is every lower bound active (a feasible
    point, but with negative multipliers), and PIQP gives the wrench."""
    controller = _mpc(plant, wrench_bounds="box")
    state, ref = _state((10.0, 0.0, HOVER_Z_M)), [_reference()]

    def period(guesses: list[np.ndarray | bool]) -> tuple[np.ndarray, int]:
        for (_, _, qp), guess in zip(controller._parts, guesses, strict=True):
            qp._active[:] = guess
        return controller.wrench(state, ref, 0.0), controller.iterations

    piqp, iterations = period([False, False])
    assert iterations > 0 and controller._plan is not None
    found = [  # -v <= -lo, then v <= up (level load: body = world)
        np.hstack([
            controller._plan[:, inputs] - controller.lower[inputs] <= 1e-6,
            controller.upper[inputs] - controller._plan[:, inputs] <= 1e-6,
        ])
        for _, inputs, _ in controller._parts
    ]  # fmt: skip
    assert any(guess.any() for guess in found)
    kept, kept_iterations = period(found)
    lower_only = [np.arange(2 * len(inputs)) < len(inputs) for _, inputs, _ in controller._parts]
    wrong, wrong_iterations = period(lower_only)
    assert kept_iterations == 0 and wrong_iterations > 0
    np.testing.assert_allclose(kept, piqp, rtol=0, atol=1e-6)
    np.testing.assert_allclose(wrong, piqp, rtol=0, atol=1e-6)


def _track(controller: MpcLoadController, cold: bool, periods: int = 12) -> np.ndarray:
    """Wrenches along a climbing, yawing reference from 7 m away (the bounds bind; the attitude-
    dependent blocks change every period); ``cold`` sets PIQP up anew before every solve."""
    out = []
    state = _state((6.0, -4.0, HOVER_Z_M), velocity=(0.0, 0.1, 0.0))
    for period in range(periods):
        t = 0.05 * period
        preview = [
            _reference(
                (0.0, 0.0, HOVER_Z_M + 0.2 * (t + 0.05 * k)), 20.0 * (t + 0.05 * k), t + 0.05 * k
            )
            for k in range(controller.horizon_steps + 1)
        ]
        if cold:
            controller.restart_solver()
        out.append(controller.wrench(state, preview, 0.05))
        state.position_m[2] += 0.004
    return np.array(out)


@pytest.mark.parametrize("bounds", ["box", "polytope"])
def test_warm_start_changes_time_not_result(plant, bounds) -> None:
    """The kept, updated solver gives the wrenches of a solver set up anew every period."""
    warm = _track(_mpc(plant, wrench_bounds=bounds), cold=False)
    cold = _track(_mpc(plant, wrench_bounds=bounds), cold=True)
    np.testing.assert_allclose(warm, cold, rtol=0, atol=1e-6)


def test_state_get_set_replays_a_period(plant) -> None:
    """The integral restored (a flat vector): the same state and preview give the same wrench
    (the last plan, not part of the state, only warm-starts the solver)."""
    controller = _mpc(plant)
    state, preview = _state((0.2, 0.1, 0.9)), [_reference()]
    for _ in range(5):
        controller.wrench(state, preview, 0.05)
    saved = controller.get_state()
    assert saved.shape == (3,) and np.abs(saved).max() > 0.0
    first = controller.wrench(state, preview, 0.05)
    controller.wrench(state, preview, 0.05)
    controller.set_state(saved)
    np.testing.assert_allclose(controller.wrench(state, preview, 0.05), first, rtol=0, atol=1e-9)


def test_bad_cable_limits_are_rejected_naming_the_key(plant) -> None:
    with pytest.raises(ValueError, match="max_force_N=0.25"):
        MpcLoadController(max_force_N=0.25)
    with pytest.raises(ValueError, match="max_force_N=1"):
        _mpc(plant, max_force_N=1.0)  # three cables of 1 N / cos 45 deg cannot hold 3.9 N


# ---------------------------------------------------------------------------------------------
# the cable-force MPC
# ---------------------------------------------------------------------------------------------


def _forces_mpc(plant: PlantParams, **limits: object) -> MpcForceController:
    controller = MpcForceController(constraints=NullspaceQpAllocator(**limits))  # type: ignore[arg-type]
    controller.reset_model(plant)
    controller.reset(
        AllocationGeometry(plant.load_attachment_m, plant.cable_length_m, plant.cable_stiffness_Npm)
    )
    return controller


def _predicted_positions(plant: PlantParams, forces: np.ndarray) -> np.ndarray:
    """P_i = rho_i + (l_i + |F_i| / K) F_i / |F_i| (load frame, cables at the quadrotors' c.g.)."""
    out = []
    for rho, f, length in zip(plant.load_attachment_m, forces, plant.cable_length_m, strict=True):
        size = np.linalg.norm(f)
        out.append(rho + (length + size / plant.cable_stiffness_Npm) * f / size)
    return np.array(out)


def test_first_step_forces_realise_the_wrench_mpc_command_and_keep_separation(plant) -> None:
    """Near hover (yawed 70 deg, the end of §5.1) the least-norm split puts the front quadrotors
    0.4 m apart, so separation binds and the forces need a null-space term; that term moves no
    wrench (eq. 21), so the forces' wrench G F_0 is the unconstrained wrench MPC's command, and
    every constraint holds."""
    state, preview = _state((0.3, -0.1, HOVER_Z_M), yaw_deg=70.0), [_reference(yaw_deg=70.0)]
    controller = _forces_mpc(plant)
    result = controller.plan(state, preview, 0.05)
    assert result.status == SolveStatus.SOLVED
    expected = _mpc(plant, wrench_bounds="none").wrench(state, preview, 0.05)
    g = numpy_geometry_matrix(plant.load_attachment_m)
    realised = frame_matrix(state.rotation) @ g @ result.forces_body_N.ravel()
    np.testing.assert_allclose(realised, expected, rtol=0, atol=1e-4)
    positions = _predicted_positions(plant, result.forces_body_N)
    gaps = [
        np.linalg.norm(positions[i] - positions[j]) for i, j in itertools.combinations(range(3), 2)
    ]
    assert min(gaps) >= controller.constraints.safety_distance_m - 1e-4
    least_norm = (g.T @ np.linalg.solve(g @ g.T, g @ result.forces_body_N.ravel())).reshape(-1, 3)
    ln_positions = _predicted_positions(plant, least_norm)
    assert np.linalg.norm(ln_positions[0] - ln_positions[1]) < 1.0  # separation did bind
    assert cable_limit_violation(result.forces_body_N, controller.constraints) <= 1e-4


def test_force_mpc_warm_start_changes_time_not_result(plant) -> None:
    """Resetting PIQP before every QP leaves the cable forces of five periods unchanged."""
    runs = []
    for cold in (False, True):
        controller = _forces_mpc(plant)
        state, preview = _state((0.3, -0.1, HOVER_Z_M)), [_reference()]
        forces = []
        for _ in range(5):
            if cold:
                controller.restart_solver()
            forces.append(controller.plan(state, preview, 0.05).forces_body_N)
            state.position_m[0] -= 0.01
        runs.append(np.array(forces))
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-6)


def test_infeasible_limits_give_relaxed_forces_not_a_crash(plant) -> None:
    """Cables of at most 1 N cannot hold a 3.9 N load: every period is RELAXED, with finite
    forces that break the force limit by the least the elastic QP can manage."""
    controller = _forces_mpc(plant, max_force_N=1.0)
    state, preview = _state((0.0, 0.0, HOVER_Z_M)), [_reference()]
    for _ in range(3):
        result = controller.plan(state, preview, 0.05)
        assert result.status == SolveStatus.RELAXED
        assert np.isfinite(result.forces_body_N).all()
        assert np.linalg.norm(result.forces_body_N, axis=1).max() > 1.0 + 1e-3
