"""Physics of the plant (report §2, eq. 1-11) and of the hover start (§5).

Every test builds its PlantParams from the real Hydra config (``compose_config`` + ``assemble``)
and checks a physical law or an exact solution: equilibrium, free fall, conservation of momentum
and energy, Hooke's law, the X-configuration mixer, the eq. 3 rotation and convergence in dt.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from slcli.app.hydra_app import compose_config
from slcli.config.build import assemble
from slcli.model.cable import (
    DAMPING_STRETCHING_ONLY,
    DAMPING_WHILE_TAUT,
    cable_force_on_load,
    cable_tension,
)
from slcli.model.dynamics import cable_state, rk4_step, system_rhs
from slcli.model.faults import no_faults
from slcli.model.frames import box_corners, box_offsets, cable_ends
from slcli.model.params import PlantParams
from slcli.model.quadrotor import motor_coefficients, rotor_wrench
from slcli.model.rotation import (
    euler_to_matrix,
    matrices_to_euler,
    matrix_to_quaternion,
    quat_to_matrix,
    quaternions_to_matrices,
    rotate,
)
from slcli.model.state import OMEGA, POS, QUAT, ROTORS, VEL, quad_base, state_size
from slcli.sim.loop import simulate
from slcli.sim.system import System
from slcli.sim.trim import hover_trim

#: Cable offsets R_q,i of report eq. 37 (quadrotor body frame).
EQ37_OFFSETS = [[0.05, 0.04, -0.02], [-0.02, -0.05, -0.05], [-0.04, 0.05, -0.04]]
EQ37_OVERRIDE = "plant.team.quad_attachment_m=" + str(EQ37_OFFSETS).replace(" ", "")
NO_DISTURBANCE = np.zeros(6)
STILL_AIR = np.zeros(3)


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------


def _system(*overrides: str) -> System:
    return assemble(compose_config(["scenario=hover", "sim.progress=false", *overrides]))


def _bodies(p: PlantParams) -> list[tuple[int, float, np.ndarray]]:
    """(first state index, mass, principal inertia) of the load and of every quadrotor."""
    quads = [(quad_base(i), p.quad_mass_kg, p.quad_inertia_kgm2) for i in range(p.n_quadrotors)]
    return [(0, p.load_mass_kg, p.load_inertia_kgm2), *quads]


def _rotor_speeds(x: np.ndarray, p: PlantParams) -> np.ndarray:
    return np.stack([x[quad_base(i) + ROTORS :][:4] for i in range(p.n_quadrotors)])


def _rhs(x: np.ndarray, p: PlantParams, command: np.ndarray) -> np.ndarray:
    dx = np.zeros_like(x)
    system_rhs(x, p, command, NO_DISTURBANCE, STILL_AIR, no_faults(p.n_quadrotors), dx)
    return dx


def _integrate(
    x0: np.ndarray,
    p: PlantParams,
    command: np.ndarray,
    dt_s: float,
    duration_s: float,
    sample_every_s: float,
) -> np.ndarray:
    """RK4 (the plant's own step) with constant rotor command; states every sample_every_s."""
    x = x0.copy()
    work = np.zeros((6, x.size))
    every = round(sample_every_s / dt_s)
    samples = [x.copy()]
    for k in range(round(duration_s / dt_s)):
        rk4_step(x, p, command, NO_DISTURBANCE, STILL_AIR, no_faults(p.n_quadrotors), dt_s, work)
        if (k + 1) % every == 0:
            samples.append(x.copy())
    return np.array(samples)


def _first_trim(system: System) -> tuple[np.ndarray, np.ndarray]:
    """(trim state, allocated world forces) of simulate's first allocation period."""
    outcome = simulate(system)
    forces = outcome.log.allocated_force_N[0]
    x0, _ = hover_trim(
        system.plant,
        system.quad_controller.gains(),
        system.initial_position_m,
        system.initial_quaternion_wxyz,
        forces,
    )
    return x0, forces


def _assert_accelerations_zero(dx: np.ndarray, p: PlantParams, atol: float) -> None:
    for base, _, _ in _bodies(p):
        np.testing.assert_allclose(dx[base + VEL : base + VEL + 3], 0.0, atol=atol)
        np.testing.assert_allclose(dx[base + OMEGA : base + OMEGA + 3], 0.0, atol=atol)
    for i in range(p.n_quadrotors):
        np.testing.assert_allclose(dx[quad_base(i) + ROTORS :][:4], 0.0, atol=atol)


@pytest.fixture(scope="module")
def hover_run():
    """scenario=hover for 10 s, closed loop (LQR + allocation + geometric control)."""
    system = _system("scenario.duration_s=10")
    return system, simulate(system)


@pytest.fixture(scope="module")
def plant() -> PlantParams:
    return _system().plant


# ---------------------------------------------------------------------------------------------
# hover trim (report §5)
# ---------------------------------------------------------------------------------------------


def test_closed_loop_hover_keeps_every_body_within_1um_for_10s(hover_run):
    """§5: the hover scenario starts in equilibrium, so nothing moves (eq. 1-11 at rest)."""
    _, outcome = hover_run
    log = outcome.log
    assert outcome.status == "ok"
    assert log.t_s[-1] == pytest.approx(10.0)
    assert np.abs(log.load_position_m - log.load_position_m[0]).max() < 1e-6
    assert np.abs(log.quad_position_m - log.quad_position_m[0]).max() < 1e-6


def test_hover_cables_carry_the_load_weight_with_zero_net_moment(hover_run):
    """Eq. 8-9 at rest: sum F_i = m_l g e_z and sum rho_i x F_i = 0 at every logged sample."""
    system, outcome = hover_run
    log, p = outcome.log, system.plant
    forces = log.cable_force_on_load_N
    assert p.load_mass_kg * p.gravity_mps2 == pytest.approx(0.4 * 9.81)  # Table 2
    np.testing.assert_allclose(forces[..., 2].sum(axis=1), 0.4 * 9.81, rtol=0, atol=1e-9)
    np.testing.assert_allclose(forces[..., :2].sum(axis=1), 0.0, atol=1e-9)
    arms = np.einsum(
        "tij,nj->tni", quaternions_to_matrices(log.load_quaternion_wxyz), p.load_attachment_m
    )
    np.testing.assert_allclose(np.cross(arms, forces).sum(axis=1), 0.0, atol=1e-9)
    assert log.cable_tension_N.min() > 0.2  # every cable taut (allocation.min_tension_N)


def test_hover_thrust_balances_quadrotor_weight_plus_cable_pull(hover_run):
    """Eq. 6 at rest: thrust vector = m g e_z + F_i, so |T| = |F_i + m g e_z| for each quadrotor."""
    system, outcome = hover_run
    log, p = outcome.log, system.plant
    needed = log.cable_force_on_load_N + np.array([0.0, 0.0, p.quad_mass_kg * p.gravity_mps2])
    np.testing.assert_allclose(log.thrust_N, np.linalg.norm(needed, axis=-1), rtol=1e-9)
    body_z = quaternions_to_matrices(log.quad_quaternion_wxyz)[..., :, 2]
    np.testing.assert_allclose(
        body_z, needed / np.linalg.norm(needed, axis=-1)[..., None], atol=1e-9
    )


@pytest.mark.parametrize("overrides", [(), (EQ37_OVERRIDE,)], ids=["cables_at_cg", "eq37_offsets"])
def test_open_loop_trim_has_zero_residual_and_holds_for_1s(overrides):
    """§5 trim is an equilibrium of eq. 1-11 itself: no controller, rotor speeds held constant.

    With the eq. 37 offsets the trimmed rotor speeds must also cancel R_q x (-F_i) (eq. 7).
    """
    system = _system("scenario.duration_s=0.05", *overrides)
    p = system.plant
    x0, forces = _first_trim(system)
    assert np.linalg.norm(forces, axis=1).min() > 0.5  # the trim really hangs the load
    command = _rotor_speeds(x0, p)
    _assert_accelerations_zero(_rhs(x0, p, command), p, atol=1e-9)
    states = _integrate(x0, p, command, 0.001, 1.0, 0.1)
    for base, _, _ in _bodies(p):
        assert np.abs(states[:, base + POS : base + POS + 3] - x0[base + POS :][:3]).max() < 1e-6
    _assert_accelerations_zero(_rhs(states[-1], p, command), p, atol=1e-8)


# ---------------------------------------------------------------------------------------------
# free fall and conservation laws (eq. 1, 2, 6-11)
# ---------------------------------------------------------------------------------------------


def test_free_fall_every_body_accelerates_at_minus_g(plant):
    """Eq. 6, 8 with no thrust, no drag and slack cables: a = -g e_z for every body; the motion
    is the exact parabola, and the rotation obeys the torque-free Euler equations (eq. 7, 9)."""
    p = plant._replace(load_drag_Nspm=np.zeros(3), quad_drag_Nspm=np.zeros(3))
    rng = np.random.default_rng(1)
    x0 = np.zeros(state_size(p.n_quadrotors))
    for j, (base, _, _) in enumerate(_bodies(p)):
        x0[base + POS : base + POS + 3] = [0.0, 0.0, 1.0]
        if j > 0:  # quadrotors 1 m above their attachment points: cables slack (length 3 m)
            x0[base + POS : base + POS + 3] += p.load_attachment_m[j - 1] + [0.0, 0.0, 1.0]
        x0[base + VEL : base + VEL + 3] = 0.2 * rng.standard_normal(3)
        x0[base + QUAT : base + QUAT + 4] = matrix_to_quaternion(
            euler_to_matrix(*rng.uniform(-1, 1, 3))
        )
        x0[base + OMEGA : base + OMEGA + 3] = rng.standard_normal(3)
    command = np.zeros((p.n_quadrotors, 4))
    dx = _rhs(x0, p, command)
    for base, _, inertia in _bodies(p):
        np.testing.assert_allclose(
            dx[base + VEL : base + VEL + 3], [0, 0, -p.gravity_mps2], atol=1e-12
        )
        omega = x0[base + OMEGA : base + OMEGA + 3]
        euler = -np.cross(omega, inertia * omega) / inertia
        np.testing.assert_allclose(
            dx[base + OMEGA : base + OMEGA + 3], euler, rtol=1e-12, atol=1e-14
        )
    duration = 0.5
    states = _integrate(x0, p, command, 0.001, duration, duration)
    for i in range(p.n_quadrotors):
        assert cable_state(states[-1], p, i)[1] == 0.0  # still slack at the end
    for base, _, _ in _bodies(p):
        v0 = x0[base + VEL : base + VEL + 3]
        expected = x0[base + POS :][:3] + v0 * duration - [0, 0, 0.5 * p.gravity_mps2 * duration**2]
        np.testing.assert_allclose(states[-1, base + POS : base + POS + 3], expected, atol=1e-12)
        np.testing.assert_allclose(
            states[-1, base + VEL : base + VEL + 3],
            v0 - [0, 0, p.gravity_mps2 * duration],
            atol=1e-12,
        )


def test_linear_drag_opposes_velocity(plant):
    """Eq. 1, 8: with g = 0, no thrust and slack cables each body decelerates at -A v / m."""
    p = plant._replace(gravity_mps2=0.0)
    assert p.load_drag_Nspm.min() > 0 and p.quad_drag_Nspm.min() > 0  # Tables 1-2
    rng = np.random.default_rng(2)
    x0 = np.zeros(state_size(p.n_quadrotors))
    x0[QUAT] = 1.0
    for i in range(p.n_quadrotors):
        b = quad_base(i)
        x0[b + POS : b + POS + 3] = p.load_attachment_m[i] + [0.0, 0.0, 1.0]
        x0[b + QUAT : b + QUAT + 4] = matrix_to_quaternion(euler_to_matrix(*rng.uniform(-1, 1, 3)))
    for base, _, _ in _bodies(p):
        x0[base + VEL : base + VEL + 3] = rng.standard_normal(3)
    dx = _rhs(x0, p, np.zeros((p.n_quadrotors, 4)))
    drags = [p.load_drag_Nspm] + [p.quad_drag_Nspm] * p.n_quadrotors
    for (base, mass, _), drag in zip(_bodies(p), drags, strict=True):
        expected = -drag * x0[base + VEL : base + VEL + 3] / mass
        np.testing.assert_allclose(dx[base + VEL : base + VEL + 3], expected, rtol=1e-12)


def test_rotor_speeds_follow_first_order_motor_lag(plant):
    """Eq. 5: a step of the rotor command gives w(t) = w_c (1 - exp(-t / tau)), tau = 0.01 s."""
    p = plant
    assert p.motor_time_constant_s == pytest.approx(0.01)
    x0 = np.zeros(state_size(p.n_quadrotors))
    x0[QUAT] = 1.0
    for i in range(p.n_quadrotors):
        x0[quad_base(i) + POS : quad_base(i) + POS + 3] = p.load_attachment_m[i] + [0, 0, 1.0]
        x0[quad_base(i) + QUAT] = 1.0
    command = np.array([[300.0, 400.0, 500.0, 600.0]] * p.n_quadrotors)
    states = _integrate(x0, p, command, 0.0005, 0.03, 0.005)
    times = np.arange(len(states)) * 0.005
    expected = command[0] * (1.0 - np.exp(-times / p.motor_time_constant_s))[:, None]
    for i in range(p.n_quadrotors):
        speeds = states[:, quad_base(i) + ROTORS :][:, :4]
        np.testing.assert_allclose(speeds, expected, rtol=1e-6, atol=1e-9)


def _spinning_team() -> tuple[PlantParams, np.ndarray]:
    """A conservative plant (g = 0, no drag, undamped cables, rotors off) and a state in which
    the team spins at 2.5 rad/s about z (cables taut by the centripetal pull) plus random
    velocity and body-rate perturbations; the eq. 37 offsets make the cables twist the
    quadrotors too."""
    base_plant = _system("plant.team.layout=ring").plant
    p = base_plant._replace(
        gravity_mps2=0.0,
        load_drag_Nspm=np.zeros(3),
        quad_drag_Nspm=np.zeros(3),
        cable_damping_Nspm=0.0,
        quad_attachment_m=np.array(EQ37_OFFSETS),
    )
    rng = np.random.default_rng(7)
    spin = np.array([0.0, 0.0, 2.5])
    x = np.zeros(state_size(p.n_quadrotors))
    x[QUAT] = 1.0
    x[VEL : VEL + 3] = 0.05 * rng.standard_normal(3)
    x[OMEGA : OMEGA + 3] = spin + 0.3 * rng.standard_normal(3)
    for i in range(p.n_quadrotors):
        b = quad_base(i)
        rho = p.load_attachment_m[i]
        radial = np.array([rho[0], rho[1], 0.0]) / np.linalg.norm(rho[:2])
        radius = np.linalg.norm(rho[:2]) + p.cable_length_m[i]
        stretch = p.quad_mass_kg * (spin[2] ** 2) * radius / p.cable_stiffness_Npm
        attitude = euler_to_matrix(*(0.2 * rng.standard_normal(3)))
        position = (
            rho + (p.cable_length_m[i] + stretch) * radial - attitude @ p.quad_attachment_m[i]
        )
        x[b + POS : b + POS + 3] = position
        x[b + VEL : b + VEL + 3] = np.cross(spin, position) + 0.05 * rng.standard_normal(3)
        x[b + QUAT : b + QUAT + 4] = matrix_to_quaternion(attitude)
        x[b + OMEGA : b + OMEGA + 3] = attitude.T @ spin + 0.3 * rng.standard_normal(3)
    return p, x


def _invariants(x: np.ndarray, p: PlantParams) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(linear momentum, angular momentum about the origin (world), energy, smallest stretch)."""
    momentum, angular, energy = np.zeros(3), np.zeros(3), 0.0
    for base, mass, inertia in _bodies(p):
        r, v = x[base + POS : base + POS + 3], x[base + VEL : base + VEL + 3]
        omega = x[base + OMEGA : base + OMEGA + 3]
        attitude = quaternions_to_matrices(x[base + QUAT : base + QUAT + 4])
        momentum += mass * v
        angular += mass * np.cross(r, v) + attitude @ (inertia * omega)
        energy += 0.5 * mass * v @ v + 0.5 * omega @ (inertia * omega)
    stretches = np.array([cable_state(x, p, i)[2] for i in range(p.n_quadrotors)])
    energy += 0.5 * p.cable_stiffness_Npm * float(np.sum(np.maximum(stretches, 0.0) ** 2))
    return momentum, angular, energy, float(stretches.min())


@pytest.fixture(scope="module")
def conservative_runs():
    """2 s of the spinning team at dt = 2, 1 and 0.5 ms, sampled every 10 ms."""
    p, x0 = _spinning_team()
    command = np.zeros((p.n_quadrotors, 4))
    runs = {dt: _integrate(x0, p, command, dt, 2.0, 0.01) for dt in (0.002, 0.001, 0.0005)}
    return p, x0, runs


def test_linear_and_angular_momentum_conserved(conservative_runs):
    """No external force or moment: sum m v and sum (m r x v + R I omega) are constant.

    Cable forces act along the chord, so they cancel in both sums (eq. 6-11). RK4 keeps the
    linear invariant to round-off; the quadratic one to its truncation error, which must vanish
    as dt -> 0 (checked by the ratio between dt = 1 ms and 0.5 ms).
    """
    p, x0, runs = conservative_runs
    p0, l0, _, _ = _invariants(x0, p)
    assert np.linalg.norm(p0) > 0.01 and np.linalg.norm(l0) > 10.0  # a real test, not 0 = 0
    drift = {}
    for dt in (0.001, 0.0005):
        values = [_invariants(x, p) for x in runs[dt]]
        dp = max(np.abs(v[0] - p0).max() for v in values)
        drift[dt] = max(np.abs(v[1] - l0).max() for v in values)
        assert dp < 1e-12
        assert min(v[3] for v in values) > 0.0  # cables taut throughout
    assert drift[0.001] / np.linalg.norm(l0) < 1e-10
    assert drift[0.001] / drift[0.0005] > 8.0


def test_energy_conserved_to_rk4_accuracy(conservative_runs):
    """Kinetic + cable spring energy 1/2 K dl^2 (eq. 10, taut cables, C_d = 0) is constant.

    The state error of RK4 falls 16x per halving of dt (4th order, checked at t = 2 s). The
    energy error of RK4 on near-harmonic motion is O(dt^5) (|R(i theta)|^2 = 1 - theta^6/72):
    its drift must fall at least ~16x, and here falls ~32x, per halving.
    """
    p, x0, runs = conservative_runs
    _, _, e0, _ = _invariants(x0, p)
    drift = {}
    for dt, states in runs.items():
        values = [_invariants(x, p) for x in states]
        assert min(v[3] for v in values) > 0.0  # taut: the spring energy is smooth
        drift[dt] = max(abs(v[2] - e0) for v in values)
    assert drift[0.001] / e0 < 1e-8
    energy_ratio = drift[0.002] / drift[0.001]
    assert 10.0 < energy_ratio < 45.0, energy_ratio
    coarse = np.abs(runs[0.002][-1] - runs[0.001][-1]).max()
    fine = np.abs(runs[0.001][-1] - runs[0.0005][-1]).max()
    assert 10.0 < coarse / fine < 22.0, coarse / fine


# ---------------------------------------------------------------------------------------------
# cables (eq. 10, 11)
# ---------------------------------------------------------------------------------------------

K, C = 100.0, 10.0


@pytest.mark.parametrize("model", [DAMPING_STRETCHING_ONLY, DAMPING_WHILE_TAUT])
def test_cable_is_hookean_when_stretched_and_zero_when_slack(model):
    """Eq. 10: T = K_s dl for dl > 0 at zero stretch rate; T = 0 for dl <= 0 at any rate."""
    for stretch in (1e-4, 0.01, 0.3):
        assert cable_tension(model, K, C, stretch, 0.0) == pytest.approx(K * stretch, rel=1e-15)
    for stretch in (-0.5, -1e-6, 0.0):
        for rate in (-3.0, 0.0, 3.0):
            assert cable_tension(model, K, C, stretch, rate) == 0.0


def test_stretching_only_damping_acts_only_while_stretching():
    """Eq. 11 as printed (cable_model = 0): + C_d dl_dot when dl > 0 and dl_dot > 0, else none."""
    model = DAMPING_STRETCHING_ONLY
    assert cable_tension(model, K, C, 0.02, 0.5) == pytest.approx(K * 0.02 + C * 0.5)
    assert cable_tension(model, K, C, 0.02, -0.5) == pytest.approx(K * 0.02)
    assert cable_tension(model, K, C, 0.02, -50.0) == pytest.approx(K * 0.02)


def test_while_taut_damping_damps_both_ways_but_never_pushes():
    """Kelvin-Voigt while taut: K dl + C dl_dot, clipped at 0 (a cable cannot push)."""
    model = DAMPING_WHILE_TAUT
    assert cable_tension(model, K, C, 0.02, 0.5) == pytest.approx(K * 0.02 + C * 0.5)
    assert cable_tension(model, K, C, 0.02, -0.1) == pytest.approx(K * 0.02 - C * 0.1)
    for rate in (-0.2, -0.21, -5.0, -1e3):
        assert cable_tension(model, K, C, 0.02, rate) == 0.0


def test_cable_force_on_load_points_along_chord_with_rate_projected():
    """F_i pulls the load towards the quadrotor along the chord; only the chord component of the
    relative velocity stretches the cable (eq. 10-11)."""
    rest = 3.0
    load_point = np.array([0.1, -0.2, 1.0])
    direction = np.array([1.0, 2.0, 2.0]) / 3.0
    quad_point = load_point + (rest + 0.05) * direction
    sideways = np.cross(direction, [0.0, 0.0, 1.0])
    model = DAMPING_STRETCHING_ONLY

    def force(quad_velocity):
        return cable_force_on_load(
            model,
            K,
            C,
            rest,
            tuple(load_point),
            (0.0, 0.0, 0.0),
            tuple(quad_point),
            tuple(quad_velocity),
        )

    f, tension, stretch = force(np.zeros(3))
    assert stretch == pytest.approx(0.05, abs=1e-12)
    assert tension == pytest.approx(K * 0.05, rel=1e-9)
    np.testing.assert_allclose(f, tension * direction, rtol=1e-12)
    _, tension, _ = force(0.7 * sideways)  # perpendicular motion: no damping
    assert tension == pytest.approx(K * 0.05, rel=1e-9)
    _, tension, _ = force(0.7 * direction + 0.4 * sideways)  # moving away: damped
    assert tension == pytest.approx(K * 0.05 + C * 0.7, rel=1e-9)
    slack = cable_force_on_load(
        model,
        K,
        C,
        rest,
        tuple(load_point),
        (0.0, 0.0, 0.0),
        tuple(load_point + 2.9 * direction),
        tuple(5.0 * direction),
    )
    assert slack[1] == 0.0 and slack[0] == (0.0, 0.0, 0.0)
    assert slack[2] == pytest.approx(-0.1, abs=1e-12)


def test_cable_state_uses_body_fixed_attachment_points_and_their_velocities(plant):
    """Eq. 10-11 between the points rho_i (load) and R_q,i (quadrotor): stretch from the rotated
    offsets, stretch rate from v + R (omega x r) of both points (body rates)."""
    p = plant._replace(quad_attachment_m=np.array(EQ37_OFFSETS))
    rng = np.random.default_rng(4)
    x = np.zeros(state_size(p.n_quadrotors))
    frames = {}
    for base, _, _ in _bodies(p):
        frames[base] = euler_to_matrix(*rng.uniform(-0.5, 0.5, 3))
        x[base + QUAT : base + QUAT + 4] = matrix_to_quaternion(frames[base])
        x[base + VEL : base + VEL + 3] = 0.3 * rng.standard_normal(3)
        x[base + OMEGA : base + OMEGA + 3] = 3.0 * rng.standard_normal(3)
    x[POS : POS + 3] = [0.2, -0.1, 1.0]
    direction = np.array([0.3, 0.1, 1.0]) / math.sqrt(1.1)
    for i in range(p.n_quadrotors):
        b = quad_base(i)
        load_point = x[POS : POS + 3] + frames[0] @ p.load_attachment_m[i]
        quad_point = load_point + (p.cable_length_m[i] + 0.04) * direction
        x[b + POS : b + POS + 3] = quad_point - frames[b] @ p.quad_attachment_m[i]
    stretching = 0
    for i in range(p.n_quadrotors):
        b = quad_base(i)
        points, velocities = [], []
        for base, offset in ((0, p.load_attachment_m[i]), (b, p.quad_attachment_m[i])):
            rot, omega = frames[base], x[base + OMEGA : base + OMEGA + 3]
            points.append(x[base + POS : base + POS + 3] + rot @ offset)
            velocities.append(x[base + VEL : base + VEL + 3] + rot @ np.cross(omega, offset))
        chord = points[1] - points[0]
        unit = chord / np.linalg.norm(chord)
        stretch = np.linalg.norm(chord) - p.cable_length_m[i]
        rate = unit @ (velocities[1] - velocities[0])
        translation_only = unit @ (x[b + VEL : b + VEL + 3] - x[VEL : VEL + 3])
        assert abs(rate - translation_only) > 0.05  # the rotation matters in this state
        tension = p.cable_stiffness_Npm * stretch + p.cable_damping_Nspm * max(rate, 0.0)
        stretching += rate > 0.0
        force, t, s = cable_state(x, p, i)
        assert s == pytest.approx(stretch, abs=1e-12)
        assert t == pytest.approx(tension, rel=1e-12)
        np.testing.assert_allclose(force, tension * unit, rtol=1e-12, atol=1e-12)
    assert 0 < stretching < p.n_quadrotors  # both branches of eq. 11 are exercised


# ---------------------------------------------------------------------------------------------
# mixing (eq. 4) and rotation (eq. 3, 7)
# ---------------------------------------------------------------------------------------------


def test_mixer_times_mixer_inverse_is_identity(plant):
    """Eq. 4: (tau, T) -> omega^2 -> (tau, T) is the identity both ways."""
    np.testing.assert_allclose(plant.mixer @ plant.mixer_inverse, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(plant.mixer_inverse @ plant.mixer, np.eye(4), atol=1e-12)


def test_motor_coefficients_invert_the_x_configuration_rotor_wrench():
    """M_C of eq. 4 from Table 1: {tau, T} M_C = omega^2, where (tau, T) is the wrench of four
    rotors at (+-L/sqrt2, +-L/sqrt2) (1 FL, 2 FR, 3 RR, 4 RL), lift k w^2 along body z and drag
    torque b w^2 about z (positive for rotors 2 and 4)."""
    system = _system()
    quad = compose_config(["scenario=hover"]).plant.quadrotor
    k, b, arm = quad.lift_constant, quad.drag_constant, quad.arm_length_m
    m_c = motor_coefficients(k, b, arm)
    rotors = arm / math.sqrt(2.0) * np.array([[1, 1, 0], [1, -1, 0], [-1, -1, 0], [-1, 1, 0]])
    yaw_sign = np.array([-1.0, 1.0, -1.0, 1.0])
    rng = np.random.default_rng(3)
    for _ in range(20):
        speeds = rng.uniform(200.0, 1000.0, 4)
        lift = k * speeds**2
        moment = sum(np.cross(r, [0.0, 0.0, f]) for r, f in zip(rotors, lift, strict=True))
        moment[2] += b * yaw_sign @ speeds**2
        wrench = np.array([moment[0], moment[1], moment[2], lift.sum()])
        np.testing.assert_allclose(wrench @ m_c, speeds**2, rtol=1e-9)
        np.testing.assert_allclose(
            rotor_wrench(system.plant.mixer, *speeds), wrench, rtol=1e-9, atol=1e-12
        )
    np.testing.assert_allclose(system.plant.mixer_inverse, m_c.T, rtol=1e-15)


def test_pure_yaw_moment_spins_a_free_quadrotor_about_body_z_only(plant):
    """Eq. 4 + 7: rotor speeds for (0, 0, tau_psi, T) give r_dot = tau_psi / I_z and p = q = 0."""
    p = plant._replace(gravity_mps2=0.0)
    tau_psi, thrust = 0.005, 1.0
    speeds = np.sqrt(p.mixer_inverse @ np.array([0.0, 0.0, tau_psi, thrust]))
    x0 = np.zeros(state_size(p.n_quadrotors))
    x0[POS : POS + 3] = [0.0, 0.0, 1.0]
    x0[QUAT] = 1.0
    for i in range(p.n_quadrotors):
        b = quad_base(i)
        x0[b + POS : b + POS + 3] = x0[POS : POS + 3] + p.load_attachment_m[i] + [0, 0, 0.5]
        x0[b + QUAT] = 1.0
    b = quad_base(0)
    x0[b + ROTORS : b + ROTORS + 4] = speeds
    command = np.zeros((p.n_quadrotors, 4))
    command[0] = speeds
    duration = 0.5
    states = _integrate(x0, p, command, 0.001, duration, 0.05)
    alpha = tau_psi / p.quad_inertia_kgm2[2]
    times = np.arange(len(states)) * 0.05
    np.testing.assert_allclose(states[:, b + OMEGA : b + OMEGA + 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(states[:, b + OMEGA + 2], alpha * times, rtol=1e-9)
    euler = matrices_to_euler(quaternions_to_matrices(states[:, b + QUAT : b + QUAT + 4]))
    np.testing.assert_allclose(euler[:, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(euler[:, 2], 0.5 * alpha * times**2, rtol=1e-9, atol=1e-15)
    assert max(cable_state(states[-1], p, i)[1] for i in range(p.n_quadrotors)) == 0.0
    others = [quad_base(i) for i in range(1, p.n_quadrotors)] + [0]
    for base in others:  # the rest of the system feels nothing
        np.testing.assert_array_equal(states[-1, base : base + 13], x0[base : base + 13])


def test_euler_matrix_eq3_is_a_rotation_consistent_with_quaternions():
    """Eq. 3: D = Rz(psi) Ry(theta) Rx(phi) is orthonormal with det 1; it survives the round
    trips matrix -> quaternion -> matrix and matrix -> Euler angles (|theta| < 90 deg)."""
    rng = np.random.default_rng(5)
    angles = np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, 200),
            rng.uniform(-1.55, 1.55, 200),
            rng.uniform(-np.pi, np.pi, 200),
        ]
    )
    matrices = np.stack([euler_to_matrix(*a) for a in angles])
    for (roll, pitch, yaw), m in zip(angles, matrices, strict=True):
        cr, sr, cp, sp, cy, sy = (
            math.cos(roll),
            math.sin(roll),
            math.cos(pitch),
            math.sin(pitch),
            math.cos(yaw),
            math.sin(yaw),
        )
        rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        np.testing.assert_allclose(m, rz @ ry @ rx, atol=1e-14)
        np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(m) == pytest.approx(1.0, abs=1e-14)
        q = matrix_to_quaternion(m)
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(np.array(quat_to_matrix(tuple(q))), m, atol=1e-14)
    quats = np.stack([matrix_to_quaternion(m) for m in matrices])
    np.testing.assert_allclose(quaternions_to_matrices(quats), matrices, atol=1e-14)
    np.testing.assert_allclose(matrices_to_euler(matrices), angles, atol=1e-12)


def test_rotate_and_box_corners_match_scipy() -> None:
    """The batched rotation of body vectors (and the box corners and cable ends built on it)
    against scipy's, for random unit quaternions; vectors broadcast against quaternions."""
    rng = np.random.default_rng(3)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    scipy_rotation = Rotation.from_quat(q[:, [1, 2, 3, 0]])  # scipy is scalar-last
    np.testing.assert_allclose(quaternions_to_matrices(q), scipy_rotation.as_matrix(), atol=1e-12)
    v = rng.normal(size=(7, 3))
    expected = _apply_each(scipy_rotation, v)  # (50, 7, 3)
    np.testing.assert_allclose(rotate(q, v), expected, atol=1e-12)
    np.testing.assert_allclose(rotate(q[:, None, :], v[:, None, :])[:, :, 0], expected, atol=1e-12)
    p = rng.normal(size=(50, 3))
    size = np.array([0.8, 0.4, 0.2])
    corners = box_corners(p, q, size)
    np.testing.assert_allclose(corners, p[:, None] + rotate(q, box_offsets(size)), rtol=0)
    offsets = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    np.testing.assert_allclose(
        corners,
        p[:, None] + np.stack([scipy_rotation.apply(o * size / 2) for o in offsets], 1),
        atol=1e-12,
    )
    quad_p, quad_q = rng.normal(size=(50, 2, 3)), np.stack([q, q[::-1]], axis=1)
    rho, r = rng.normal(size=(2, 3)), rng.normal(size=(2, 3))
    ends = cable_ends(p, q, quad_p, quad_q, rho, r)  # (50, 2 cables, 2 ends, 3)
    np.testing.assert_allclose(ends[:, :, 0], p[:, None] + _apply_each(scipy_rotation, rho))
    for i in range(2):
        quad_rotation = Rotation.from_quat(quad_q[:, i][:, [1, 2, 3, 0]])
        quad_end = quad_p[:, i] + quad_rotation.apply(r[i])
        np.testing.assert_allclose(ends[:, i, 1], quad_end, atol=1e-12)


def _apply_each(rotation: Rotation, vectors: np.ndarray) -> np.ndarray:
    """Each vector rotated by every rotation: (rotations, vectors, 3)."""
    return np.stack([rotation.apply(vector) for vector in vectors], axis=1)


# ---------------------------------------------------------------------------------------------
# integration accuracy and other team sizes
# ---------------------------------------------------------------------------------------------

DISTURBED_HOVER = (
    "scenario.duration_s=10",
    "scenario.disturbance._target_=slcli.scenario.disturbance.FilteredStep",
    "+scenario.disturbance.start_time_s=1",
    "+scenario.disturbance.force_N=[0.3,0.2,-0.2]",
)


def test_halving_dt_changes_disturbed_hover_by_less_than_01mm():
    """The closed loop converges in dt: 10 s of hover with an eq. 38 filtered step of
    (0.3, 0.2, -0.2) N from t = 1 s ends within 0.1 mm (load) and 0.4 mm (quadrotors) at
    dt = 1 ms and 0.5 ms (measured 0.017 mm and 0.076 mm, ~5x; the step moves the load 0.45 m)."""
    logs = [simulate(_system(*DISTURBED_HOVER, f"sim.dt_s={dt}")).log for dt in (0.001, 0.0005)]
    coarse, fine = logs
    assert coarse.t_s[-1] == fine.t_s[-1] == pytest.approx(10.0)
    moved = np.abs(coarse.load_position_m - coarse.load_position_m[0]).max()
    assert moved > 0.1  # the disturbance really pushed the load
    assert np.linalg.norm(coarse.load_position_m[-1] - fine.load_position_m[-1]) < 1e-4
    quad_gap = np.linalg.norm(coarse.quad_position_m[-1] - fine.quad_position_m[-1], axis=1)
    assert quad_gap.max() < 4e-4


@pytest.mark.parametrize(
    "overrides",
    [
        ("plant.team.n_quadrotors=4",),
        ("plant.team.n_quadrotors=6", "sim.dt_s=0.0005"),
        (
            "plant.team.n_quadrotors=6",
            "plant.team.ring_radii_m=[0.8,0.8]",
            "allocation.safety_distance_m=1.0",
            "sim.dt_s=0.0002",
        ),
    ],
    ids=["n4", "n6", "n6_wide"],
)
def test_ring_team_trims_and_holds_hover_within_1um_for_5s(overrides):
    """§5 trim and hover for n = 4, 6 on a ring: still within 1 um, cables carry m_l g, d_s kept.

    n = 4 uses the defaults (0.4 m ring, d_s = 1.45 m). n = 6 on the same ring: the symmetric
    first split is a saddle of eq. 22; the multi-start first solve finds the cheaper in/out
    splay, which then holds. The load's roll mode damped by the cables has eigenvalue about
    -C_d sum(y_i^2) / I_lx (-2.8e3 1/s on the 0.4 m ring, -1.1e4 1/s on the 0.8 m ring), so
    these teams need smaller steps than the report's; config validation enforces it.
    """
    system = _system("plant.team.layout=ring", "scenario.duration_s=5", *overrides)
    outcome = simulate(system)
    log, p = outcome.log, system.plant
    n = int(overrides[0].rsplit("=", 1)[1])
    assert outcome.status == "ok" and p.n_quadrotors == n == log.quad_position_m.shape[1]
    assert log.t_s[-1] == pytest.approx(5.0)
    assert np.abs(log.load_position_m - log.load_position_m[0]).max() < 1e-6
    assert np.abs(log.quad_position_m - log.quad_position_m[0]).max() < 1e-6
    weight = p.load_mass_kg * p.gravity_mps2
    np.testing.assert_allclose(log.cable_force_on_load_N[..., 2].sum(axis=1), weight, atol=1e-9)
    assert log.separation_m.min() >= system.allocator.safety_distance_m - 1e-6
    assert log.cable_tension_N.min() > 0.2
