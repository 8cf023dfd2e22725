"""Disturbance observer (slcli.control.disturbance_observer): the exact first-order convergence
to a constant external force, its sign, the wind through the drag model, its state, and the
closed-form steady cable force and tilt of a load held in a constant wind with the estimate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slcli.control.disturbance_observer import (
    DisturbanceObserver,
    steady_cable_force_N,
    steady_quadrotor_force_N,
    wind_from_drag_force,
)

MASS_KG, GRAVITY, DRAG = 0.4, 9.81, np.array([0.3, 0.3, 0.3])  # the report's load (Table 2)


def test_converges_to_a_constant_force_with_the_designed_time_constant() -> None:
    """Exact discrete model v_{k+1} = v_k + T (u_k + d) / M with arbitrary known u_k: the error
    after k samples is exp(-k T / tau) of the initial one (1/e at t = tau)."""
    dt, tau, d = 0.05, 0.5, np.array([[0.6, -0.2, 0.1], [0.25, 0.0, -0.05]])
    inertia = np.array([MASS_KG, 0.468])
    observer = DisturbanceObserver(inertia, tau, dt)
    rng = np.random.default_rng(1)
    v = rng.standard_normal((2, 3))
    observer.update(v, np.zeros((2, 3)))
    for k in range(1, 31):
        u = rng.standard_normal((2, 3))
        v = v + dt * (u + d) / inertia[:, None]
        estimate = observer.update(v, u)
        np.testing.assert_allclose(estimate - d, -d * math.exp(-k * dt / tau), atol=1e-12)
    assert observer.gain == pytest.approx(1 - math.exp(-0.1))


def test_a_push_along_plus_x_reads_plus_x_and_a_wind_reads_as_its_velocity() -> None:
    """A load at rest pushed by a 2 m/s wind along +x (drag A_l (w - v)), the model's drag on
    the ground velocity -A_l v known: the estimate is +A_l w, and through the drag model w."""
    dt, wind = 0.001, np.array([2.0, 0.0, 0.0])
    observer = DisturbanceObserver(np.array([MASS_KG]), 0.2, dt)
    v = np.zeros(3)
    hold = np.array([0.0, 0.0, MASS_KG * GRAVITY])
    for _ in range(3000):
        known = hold - DRAG * v - np.array([0.0, 0.0, MASS_KG * GRAVITY])
        v = v + dt * (known + DRAG * wind) / MASS_KG
        observer.update(v[None], known[None])
    estimate = observer.estimate[0]
    assert estimate[0] > 0.5
    np.testing.assert_allclose(estimate, DRAG * wind, atol=1e-3)
    np.testing.assert_allclose(wind_from_drag_force(estimate, DRAG), wind, atol=1e-2)


def test_state_round_trip_reproduces_the_next_estimate() -> None:
    observer = DisturbanceObserver(np.array([1.0]), 0.3, 0.05)
    observer.update(np.zeros((1, 3)), np.zeros((1, 3)))
    observer.update(np.ones((1, 3)), np.zeros((1, 3)))
    saved = observer.state
    first = observer.update(np.full((1, 3), 1.5), np.zeros((1, 3)))
    observer.state = saved
    np.testing.assert_array_equal(observer.update(np.full((1, 3), 1.5), np.zeros((1, 3))), first)


def _hold_load_in_wind(sign: float, wind: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A load point mass in a steady wind, held at the origin by F = m_l g e_z - sign * d + PD
    (the estimate in the load wrench, as eq. 16's feed-forward would carry it). Returns the
    final (position, force)."""
    dt, kp, kd = 0.01, 0.5, 1.0  # eq. 36's position gain: without the estimate a metre per N
    observer = DisturbanceObserver(np.array([MASS_KG]), 1.0, dt)
    x, v = np.zeros(3), np.zeros(3)
    weight = np.array([0.0, 0.0, MASS_KG * GRAVITY])
    observer.update(v[None], np.zeros((1, 3)))
    force = np.zeros(3)
    for _ in range(8000):
        force = (
            steady_cable_force_N(MASS_KG, GRAVITY, sign * observer.estimate[0]) - kp * x - kd * v
        )
        known = force - weight - DRAG * v  # the model: drag on the ground velocity only
        v = v + dt * (force - weight - DRAG * (v - wind)) / MASS_KG
        x = x + dt * v
        observer.update(v[None], known[None])
    return x, force


def test_converged_estimate_holds_the_load_at_the_closed_form_tension_and_tilt() -> None:
    """At rest in wind w the cables must carry m_l g e_z - A_l w: tension
    sqrt((m_l g)^2 + |A_l w|^2), tilted upwind by atan(|A_l w| / (m_l g)), with no position
    error. Without the estimate the PD alone leaves |A_l w| / k_p; with its sign flipped, twice."""
    wind = np.array([3.0, -1.0, 0.0])
    x, force = _hold_load_in_wind(1.0, wind)
    drag_force = DRAG * wind
    np.testing.assert_allclose(x, 0.0, atol=1e-4)
    assert np.linalg.norm(force) == pytest.approx(
        math.hypot(MASS_KG * GRAVITY, float(np.linalg.norm(drag_force))), rel=1e-4
    )
    tilt = math.atan2(float(np.linalg.norm(force[:2])), float(force[2]))
    assert tilt == pytest.approx(
        math.atan2(np.linalg.norm(drag_force), MASS_KG * GRAVITY), abs=1e-4
    )
    upwind = -drag_force[:2] / np.linalg.norm(drag_force[:2])
    np.testing.assert_allclose(force[:2] / np.linalg.norm(force[:2]), upwind, atol=1e-4)
    off, _ = _hold_load_in_wind(0.0, wind)
    np.testing.assert_allclose(off[:2], drag_force[:2] / 0.5, rtol=1e-3)
    flipped, _ = _hold_load_in_wind(-1.0, wind)
    assert np.linalg.norm(flipped[:2]) > 1.9 * np.linalg.norm(off[:2])


def test_quadrotor_thrust_with_its_estimate_keeps_the_allocated_cable_force() -> None:
    """A quadrotor at rest in wind w with its estimate A w: the thrust F_i + m g e_z - A w
    balances gravity, its drag and the cable pulling back with F_i (sum of forces zero)."""
    mass, drag, wind = 0.468, np.array([0.25, 0.25, 0.25]), np.array([4.0, 2.0, 0.0])
    allocated = np.array([[-0.4, 0.3, 1.3], [-0.2, -0.3, 2.0]])
    thrust = steady_quadrotor_force_N(allocated, mass, GRAVITY, np.tile(drag * wind, (2, 1)))
    residual = thrust + drag * wind - allocated - np.array([0.0, 0.0, mass * GRAVITY])
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)
    assert np.all(thrust[:, 0] < allocated[:, 0])  # the quadrotor leans into the wind
