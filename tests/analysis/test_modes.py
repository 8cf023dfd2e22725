"""Closed-loop modes (issue 14): the linearised period map against the nonlinear loop."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from slcli.analysis.closed_loop_trim import find_trim
from slcli.analysis.frozen_allocation import FrozenActiveSetAllocator
from slcli.analysis.kick_validation import fit_mode
from slcli.analysis.modes import analyze_system
from slcli.analysis.period_map import PeriodMap, smooth_plant, steady_reference
from slcli.analysis.state_layout import StateLayout
from slcli.config.build import assemble
from slcli.errors import ConfigError
from slcli.model.cable import DAMPING_STRETCHING_ONLY, DAMPING_WHILE_TAUT
from slcli.model.frames import load_frame


@pytest.mark.parametrize("design", ["report", "physical"])
def test_kick_along_least_damped_hover_mode_decays_as_predicted(
    compose: Callable[..., object], design: str
) -> None:
    """The nonlinear loop (eq. 11 cables, warm-started PIQP allocation) kicked along the
    least-damped mode oscillates and decays at the linear model's rate to within 10 %."""
    system = assemble(compose("scenario=hover", f"load_controller.design_model={design}"))
    analysis = analyze_system(system, 30.0)
    least = analysis.modes[0]
    assert analysis.limitations == []  # the LQR declares a linear gain and an integral state
    assert all(abs(m.discrete) < 1.0 for m in analysis.modes)  # hover is stable
    assert least.damping_ratio == min(m.damping_ratio for m in analysis.modes)
    v = analysis.validation
    assert v is not None and v.relaxed_periods == 0
    assert least.frequency_hz > 0.05 and v.nonlinear_frequency_hz > 0.05  # an oscillation
    assert v.frequency_error < 0.10, v.as_dict()
    assert v.decay_error < 0.10, v.as_dict()
    # the signal did decay over the run, by about what the eigenvalue says
    amplitude = np.abs(v.signal)
    assert amplitude[-20:].max() < amplitude[:20].max()
    assert analysis.trim.residual < 1e-2
    assert analysis.trim.allocation_mismatch_N < 1e-6  # the solver converges to the frozen map
    assert all(m > 0 for m in analysis.trim.multipliers)  # strictly binding rows


def test_moving_trim_carries_the_disturbance_in_the_position_integral(
    compose: Callable[..., object],
) -> None:
    """§5.3 at 70 s: 2 m/s along x with the settled (0, 2, -1) N step. The trim found by
    Newton's method moves with the reference, and the eq. 16 integral cancels the step:
    K_pI int e_p = -d (the feed-forward covers weight and drag)."""
    system = assemble(compose("scenario=constant_velocity_disturbance"))
    reference = steady_reference(system, 70.0)
    phi = PeriodMap(system, reference, smooth_plant(system.plant))
    trim = find_trim(phi, 1e-6)
    x, integral, _ = phi.split(trim.state)
    np.testing.assert_allclose(x[3:6], [2.0, 0.0, 0.0], atol=1e-6)  # the load's velocity
    np.testing.assert_allclose(x[0:3], reference.point.position_m, atol=1e-6)  # on track
    gain = system.load_controller.integral_gain  # type: ignore[attr-defined]
    np.testing.assert_allclose(gain * integral, -reference.disturbance[:3], atol=0.02)
    after = phi(trim.state, trim.allocator)  # one period later, in the moving frame
    assert np.max(np.abs(phi.layout.local(trim.state, after))) < 1e-6


def test_state_layout_round_trip() -> None:
    """retract and local are inverse; quaternions stay unit; 3 numbers per rotation."""
    layout = StateLayout(3, 3)
    assert layout.size == 12 + 16 * 3 + 3 + 9 == len(layout.names())
    rng = np.random.default_rng(3)
    base = rng.standard_normal(layout.full_size)
    for start, _, is_quat in layout.segments():
        if is_quat:
            base[start : start + 4] /= np.linalg.norm(base[start : start + 4])
    delta = 0.3 * rng.standard_normal(layout.size)
    full = layout.retract(base, delta)
    np.testing.assert_allclose(layout.local(base, full), delta, atol=1e-12)
    for start, _, is_quat in layout.segments():
        if is_quat:
            assert abs(np.linalg.norm(full[start : start + 4]) - 1.0) < 1e-12


def test_frozen_allocation_is_the_solvers_solution_map_near_the_trim(
    compose: Callable[..., object],
) -> None:
    """A wrench 1 % off the hover trim: the frozen-active-set map and PIQP's warm-started SQP,
    converged, give the same cable forces (the active set has not changed)."""
    system = assemble(compose("scenario=hover"))
    phi = PeriodMap(system, steady_reference(system, 30.0), smooth_plant(system.plant))
    trim = find_trim(phi, 1e-6)
    real = system.allocator
    active = np.asarray(trim.active_rows)
    frozen = FrozenActiveSetAllocator(real, active, real.solution)  # type: ignore[arg-type]
    x = phi.split(trim.state)[0]
    _, offsets = load_frame(x, system.plant.quad_attachment_m)
    wrench = np.array([0.05, -0.04, 3.924 * 1.01, 0.01, -0.01, 0.005])
    for _ in range(30):
        forces_real = real.allocate(wrench, offsets).forces_body_N
    forces_frozen = frozen.allocate(wrench, offsets).forces_body_N
    assert np.max(np.abs(forces_real - forces_frozen)) < 1e-6
    assert len(trim.active_rows) == 3  # the three separation rows bind at hover


def test_smooth_plant_is_the_describing_function_of_eq11() -> None:
    """Eq. 11's one-sided damper -> a two-sided damper of half the constant; others unchanged."""
    from slcli.model.params import PlantParams

    fields = {name: 0.0 for name in PlantParams._fields}
    fields.update(cable_damping_Nspm=10.0, cable_model=DAMPING_STRETCHING_ONLY)
    plant = PlantParams(**fields)  # type: ignore[arg-type]
    smooth = smooth_plant(plant)
    assert smooth.cable_model == DAMPING_WHILE_TAUT and smooth.cable_damping_Nspm == 5.0
    assert smooth_plant(smooth) == smooth


def test_fit_mode_recovers_a_damped_oscillation() -> None:
    t = np.arange(400) * 0.05
    lam = complex(-0.2, 2 * np.pi * 0.7)
    signal = np.real(np.exp(lam * t) * (0.3 - 0.1j)) + 0.01
    fitted = fit_mode(signal, 0.05, oscillating=True)
    assert abs(fitted - lam) < 1e-9


def test_trim_time_must_be_steady(compose: Callable[..., object]) -> None:
    """§5.1 at 10 s is mid-maneuver: no trim there, and the error names analyze.time_s."""
    system = assemble(compose("scenario=nominal"))
    with pytest.raises(ConfigError, match=r"analyze\.time_s=10"):
        steady_reference(system, 10.0)
