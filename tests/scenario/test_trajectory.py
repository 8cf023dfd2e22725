"""Tests for slcli.scenario: trajectory (eq. 35 moves) and disturbance (eq. 38 filtered step)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from slcli.scenario.disturbance import FilteredStep, NoDisturbance, second_order_step
from slcli.scenario.trajectory import Move, PoseTrajectory, min_jerk

START = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
NOMINAL_TARGET = (5.0, 3.0, 8.0, 10.0, -10.0, 70.0)  # §5.1: m and deg


def _channels(trajectory: PoseTrajectory, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(value, rate), each (N, 6) in SI units (m, rad)."""
    ref = trajectory.sample(t)
    value = np.hstack([ref.position_m, ref.euler_rad])
    rate = np.hstack([ref.velocity_mps, ref.euler_rate_radps])
    return value, rate


def _si(values: tuple[float, ...]) -> np.ndarray:
    out = np.array(values, dtype=float)
    out[3:] = np.radians(out[3:])
    return out


def _nominal(start_time_s: float = 2.0, duration_s: float = 20.0) -> PoseTrajectory:
    return PoseTrajectory(
        start=START,
        moves=[
            Move("position", start_time_s, duration_s, NOMINAL_TARGET),
        ],
    )


# ---------------------------------------------------------------------------------------------
# Eq. 35 position moves
# ---------------------------------------------------------------------------------------------


def test_min_jerk_matches_eq35_polynomial() -> None:
    """Eq. 35 written out: s = 6 ds t^5 / tf^5 - 15 ds t^4 / tf^4 + 10 ds t^3 / tf^3 + s0."""
    s0, sf, tf = 1.0, 8.0, 20.0
    t = np.linspace(0.0, tf, 401)
    trajectory = PoseTrajectory(
        start=(0, 0, s0, 0, 0, 0),
        moves=[Move("position", 0.0, tf, [None, None, sf, None, None, None])],
    )
    ds = sf - s0
    eq35 = 6 * ds * t**5 / tf**5 - 15 * ds * t**4 / tf**4 + 10 * ds * t**3 / tf**3 + s0
    np.testing.assert_allclose(trajectory.sample(t).position_m[:, 2], eq35, atol=1e-12)


def test_position_move_reaches_start_and_target_values() -> None:
    """Eq. 35 boundary values: s(t0) = s0 and s(t0 + tf) = sf on all six channels (deg -> rad)."""
    trajectory = _nominal()
    value, _ = _channels(trajectory, np.array([2.0, 22.0]))
    np.testing.assert_allclose(value[0], _si(START), atol=1e-12)
    np.testing.assert_allclose(value[1], _si(NOMINAL_TARGET), atol=1e-12)


def test_position_move_has_zero_velocity_and_acceleration_at_both_ends() -> None:
    """Eq. 35: ds/dt and d2s/dt2 vanish at t = t0 and t = t0 + tf (rest to rest)."""
    ref = _nominal().sample(np.array([2.0, 22.0]))
    for series in (ref.velocity_mps, ref.acceleration_mps2, ref.euler_rate_radps):
        np.testing.assert_allclose(series, 0.0, atol=1e-12)
    # Mid-move the derivatives are not zero (the check above can fail).
    mid = _nominal().sample(np.array([12.0]))
    np.testing.assert_allclose(mid.velocity_mps[0], 1.875 * np.array([5.0, 3.0, 7.0]) / 20.0)


def test_position_move_derivatives_match_finite_differences() -> None:
    """Closed-form first and second derivatives of eq. 35 = central differences of the value."""
    trajectory = _nominal()
    h = 1e-4
    t = np.linspace(0.25, 23.75, 48)  # avoids the jerk kinks at t0 and t0 + tf
    value_plus, rate_plus = _channels(trajectory, t + h)
    value_minus, rate_minus = _channels(trajectory, t - h)
    ref = trajectory.sample(t)
    rate = np.hstack([ref.velocity_mps, ref.euler_rate_radps])
    np.testing.assert_allclose((value_plus - value_minus) / (2 * h), rate, atol=1e-7)
    np.testing.assert_allclose(
        (rate_plus[:, :3] - rate_minus[:, :3]) / (2 * h), ref.acceleration_mps2, atol=1e-7
    )


def test_position_move_holds_target_after_tf() -> None:
    """After t0 + tf the reference holds s_f with zero rate and acceleration (and before t0
    it holds s_0)."""
    trajectory = _nominal()
    after = trajectory.sample(np.linspace(22.0, 100.0, 50))
    np.testing.assert_allclose(after.position_m, np.tile([5.0, 3.0, 8.0], (50, 1)), atol=1e-12)
    np.testing.assert_allclose(
        after.euler_rad, np.tile(np.radians([10.0, -10.0, 70.0]), (50, 1)), atol=1e-12
    )
    for series in (after.velocity_mps, after.acceleration_mps2, after.euler_rate_radps):
        np.testing.assert_allclose(series, 0.0, atol=1e-12)
    before = trajectory.sample(np.linspace(-5.0, 2.0, 20))
    np.testing.assert_allclose(before.position_m, np.tile([0.0, 0.0, 1.0], (20, 1)), atol=1e-12)


def test_null_target_leaves_channel_unchanged() -> None:
    """A ``None`` target entry leaves that channel at its start value."""
    trajectory = PoseTrajectory(
        start=(1.0, 2.0, 3.0, 4.0, 5.0, 6.0),
        moves=[Move("position", 0.0, 5.0, [9.0, None, None, None, None, None])],
    )
    value, rate = _channels(trajectory, np.linspace(0.0, 10.0, 21))
    np.testing.assert_allclose(value[:, 1:], np.tile(_si((1, 2, 3, 4, 5, 6))[1:], (21, 1)))
    np.testing.assert_allclose(rate[:, 1:], 0.0, atol=1e-15)
    assert value[-1, 0] == pytest.approx(9.0)


# ---------------------------------------------------------------------------------------------
# Velocity moves and composition
# ---------------------------------------------------------------------------------------------


def test_velocity_move_reaches_target_rate_and_position_keeps_integrating() -> None:
    """§5.3 reference: x-rate 0 -> 2 m/s in 6 s from t = 1 s by eq. 35; afterwards the rate
    holds 2 m/s with zero acceleration and x = 2 (6 / 2 + t - 7) (integral of eq. 35)."""
    trajectory = PoseTrajectory(
        start=START, moves=[Move("velocity", 1.0, 6.0, [2.0, None, None, None, None, None])]
    )
    t = np.linspace(7.0, 70.0, 64)
    ref = trajectory.sample(t)
    np.testing.assert_allclose(ref.velocity_mps[:, 0], 2.0, atol=1e-12)
    np.testing.assert_allclose(ref.acceleration_mps2[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(ref.position_m[:, 0], 2.0 * (3.0 + t - 7.0), atol=1e-12)
    np.testing.assert_allclose(ref.position_m[:, 1:], np.tile([0.0, 1.0], (64, 1)), atol=1e-12)
    # During the ramp, the closed-form position is the integral of the rate.
    fine = np.linspace(0.0, 10.0, 100001)
    ramp = trajectory.sample(fine)
    integral = np.concatenate(
        [[0.0], np.cumsum(0.5 * (ramp.velocity_mps[1:, 0] + ramp.velocity_mps[:-1, 0]))]
    ) * (fine[1] - fine[0])
    np.testing.assert_allclose(ramp.position_m[:, 0], integral, atol=1e-8)
    rate_fd = np.gradient(ramp.velocity_mps[:, 0], fine)
    np.testing.assert_allclose(rate_fd[1:-1], ramp.acceleration_mps2[1:-1, 0], atol=1e-6)


def test_two_sequential_position_moves_compose() -> None:
    """Move 2 starts from where move 1 left the channel: x 0 -> 5 m in [0, 10] s, then -> 2 m
    in [15, 20] s; holds 5 m in between and 2 m after."""
    trajectory = PoseTrajectory(
        start=START,
        moves=[
            Move("position", 15.0, 5.0, [2.0, None, None, None, None, None]),  # unsorted on purpose
            Move("position", 0.0, 10.0, [5.0, None, None, None, None, None]),
        ],
    )
    x = trajectory.sample(np.array([0.0, 5.0, 10.0, 12.5, 15.0, 17.5, 20.0, 30.0])).position_m[:, 0]
    np.testing.assert_allclose(x, [0.0, 2.5, 5.0, 5.0, 5.0, 3.5, 2.0, 2.0], atol=1e-12)


def test_velocity_then_stop_move_composes_into_a_hold() -> None:
    """Rate 0 -> 1 m/s in [0, 4] s, cruise, then 1 -> 0 m/s in [10, 14] s: the position stops
    at 1 (4/2 + 6 + 4/2) = 10 m and holds, with zero rate."""
    trajectory = PoseTrajectory(
        start=START,
        moves=[
            Move("velocity", 0.0, 4.0, [1.0, None, None, None, None, None]),
            Move("velocity", 10.0, 4.0, [0.0, None, None, None, None, None]),
        ],
    )
    ref = trajectory.sample(np.array([7.0, 14.0, 20.0, 50.0]))
    np.testing.assert_allclose(ref.velocity_mps[:, 0], [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(ref.position_m[:, 0], [5.0, 10.0, 10.0, 10.0], atol=1e-12)


def test_simultaneous_moves_on_different_channels_superpose() -> None:
    """A yaw position move and an x velocity move at once act on their own channels only."""
    both = PoseTrajectory(
        start=START,
        moves=[
            Move("position", 0.0, 5.0, [None, None, None, None, None, 90.0]),
            Move("velocity", 0.0, 5.0, [1.0, None, None, None, None, None]),
        ],
    )
    yaw_only = PoseTrajectory(start=START, moves=[both.moves[0]])
    x_only = PoseTrajectory(start=START, moves=[both.moves[1]])
    t = np.linspace(0.0, 8.0, 33)
    combined, separate_yaw, separate_x = both.sample(t), yaw_only.sample(t), x_only.sample(t)
    np.testing.assert_allclose(combined.euler_rad, separate_yaw.euler_rad, atol=1e-12)
    np.testing.assert_allclose(combined.position_m, separate_x.position_m, atol=1e-12)
    assert combined.euler_rad[-1, 2] == pytest.approx(math.pi / 2)


def test_min_jerk_integral_continues_linearly_past_one() -> None:
    """Integral of the normalised eq. 35: 1/2 at tau = 1, then tau - 1/2."""
    integral, value, d1, d2 = min_jerk(np.array([0.0, 1.0, 3.0]))
    np.testing.assert_allclose(integral, [0.0, 0.5, 2.5], atol=1e-15)
    np.testing.assert_allclose(value, [0.0, 1.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(d1, 0.0, atol=1e-15)
    np.testing.assert_allclose(d2, 0.0, atol=1e-15)


# ---------------------------------------------------------------------------------------------
# Disturbances (eq. 38)
# ---------------------------------------------------------------------------------------------


def test_filtered_step_is_zero_before_start() -> None:
    """Eq. 38 disturbance is off before ``start_time_s`` (and at exactly the start)."""
    disturbance = FilteredStep(start_time_s=35.0, force_N=(0.0, 2.0, -1.0), moment_Nm=(0.1, 0, 0))
    wrench = disturbance.sample(np.array([0.0, 10.0, 34.999, 35.0]))
    np.testing.assert_allclose(wrench, 0.0, atol=1e-15)
    assert np.abs(disturbance.sample(np.array([35.05]))).max() > 1e-3


def test_filtered_step_has_unit_dc_gain() -> None:
    """H_f(0) = 225 / 225 = 1: long after the start the wrench equals the step amplitude."""
    disturbance = FilteredStep(start_time_s=35.0, force_N=(0.0, 2.0, -1.0), moment_Nm=(0.1, 0, 0))
    wrench = disturbance.sample(np.array([45.0, 70.0]))
    np.testing.assert_allclose(wrench, np.tile([0.0, 2.0, -1.0, 0.1, 0.0, 0.0], (2, 1)), atol=1e-12)


def test_filtered_step_matches_scipy_step_of_eq38() -> None:
    """Eq. 38: the response is the unit step of 225 / (s^2 + 21 s + 225) (w = 15, zeta = 0.7),
    scaled by the amplitude and delayed to the start, to 1e-6."""
    start = 35.0
    disturbance = FilteredStep(start_time_s=start, force_N=(0.0, 2.0, -1.0))
    tau = np.linspace(0.0, 3.0, 3001)
    _, step = scipy.signal.step(([225.0], [1.0, 21.0, 225.0]), T=tau)
    wrench = disturbance.sample(start + tau)
    np.testing.assert_allclose(wrench[:, 1], 2.0 * step, atol=1e-6)
    np.testing.assert_allclose(wrench[:, 2], -1.0 * step, atol=1e-6)
    np.testing.assert_allclose(wrench[:, [0, 3, 4, 5]], 0.0, atol=1e-15)
    assert step.max() > 1.04  # zeta = 0.7 overshoots by ~4.6%: the comparison is not trivial


@pytest.mark.parametrize("damping_ratio", [0.3, 1.0, 1.5])
def test_second_order_step_matches_scipy_for_every_damping_regime(damping_ratio: float) -> None:
    """Under-, critically and over-damped branches of H_f agree with scipy.signal.step."""
    w = 15.0
    tau = np.linspace(0.0, 3.0, 1501)
    _, step = scipy.signal.step(([w * w], [1.0, 2 * damping_ratio * w, w * w]), T=tau)
    np.testing.assert_allclose(second_order_step(tau, w, damping_ratio), step, atol=1e-9)


def test_no_disturbance_is_zero_wrench() -> None:
    """NoDisturbance gives a (N, 6) zero wrench."""
    wrench = NoDisturbance().sample(np.linspace(0.0, 1.0, 7))
    assert wrench.shape == (7, 6)
    assert not wrench.any()
