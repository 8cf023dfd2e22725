"""Wind (issue 16): the Dryden generator against its own spectrum, the MIL-F-8785C low-altitude
scales, and the steady state of a hovering team in a constant wind (drag on the airspeed)."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import trapezoid

from slcli.model.rotation import quaternions_to_matrices
from slcli.scenario.wind import (
    FT_M,
    KNOT_MPS,
    MIN_LENGTH_SCALE_M,
    ConstantWind,
    DrydenWind,
    NoWind,
    dryden_series,
    low_altitude_scales,
)

MEAN_MPS = 5.0


def hover_wind(wind: DrydenWind, duration_s: float, dt_s: float) -> np.ndarray:
    """The turbulence (wind minus mean) seen by a team hovering at the origin."""
    t = np.arange(0.0, duration_s, dt_s)
    still = np.zeros((t.size, 3))
    return wind.sample(t, still, still, None) - np.asarray(wind.mean_mps)


def integral_time_scale(x: np.ndarray, dt_s: float, max_lag_s: float) -> float:
    """Integral of the normalised autocorrelation of ``x`` from lag 0 to ``max_lag_s``."""
    x = x - x.mean()
    n = x.size
    spectrum = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(spectrum * np.conj(spectrum))[:n] / np.arange(n, 0, -1)
    lags = int(max_lag_s / dt_s)
    return float(trapezoid(acf[: lags + 1] / acf[0], dx=dt_s))


@pytest.mark.parametrize("seed", [1, 2])
def test_dryden_matches_its_spectrum(seed: int) -> None:
    """Over 3000 L_u/V: each component's std within 10 % of its sigma; the integral time scale
    within 20 % of L_u/V for u (autocorrelation exp(-V tau/L)) and of L/(2V) for v and w (the
    transverse Dryden form (1 - V tau/2L) exp(-V tau/L) integrates to L/2V)."""
    wind = DrydenWind(mean_mps=(MEAN_MPS, 0.0, 0.0), intensity="moderate", height_m=6.0, seed=seed)
    scales = wind.scales(6.0)
    dt_s = 0.1
    turbulence = hover_wind(wind, 3000 * scales.length_scale_m[0] / MEAN_MPS, dt_s)
    for k in range(3):
        time_scale = scales.length_scale_m[k] / MEAN_MPS
        assert turbulence[:, k].std() == pytest.approx(scales.sigma_mps[k], rel=0.10)
        expected = time_scale if k == 0 else 0.5 * time_scale
        measured = integral_time_scale(turbulence[:, k], dt_s, 6.0 * time_scale)
        assert measured == pytest.approx(expected, rel=0.20), k


@pytest.mark.parametrize("length_m", [MIN_LENGTH_SCALE_M, 45.0])
def test_a_dryden_series_has_unit_variance_down_to_the_shortest_length_scale(
    length_m: float,
) -> None:
    """At the bound (1 m) the discretised filters keep the unit variance of their output."""
    rng = np.random.default_rng(4)
    for order in (1, 2):
        series = dryden_series(order, length_m, length_m / 20.0, 200_000, rng)
        assert series.std() == pytest.approx(1.0, rel=0.05), order


def test_turbulence_axes_follow_the_mean_wind() -> None:
    """Low-altitude axes: u along the horizontal mean wind, v across it, w vertical; a wind
    from the south-west (blowing to +x +y) puts the large u variance on the diagonal."""
    wind = DrydenWind(
        mean_mps=(3.0, 3.0, 0.0), sigma_mps=(2.0, 0.5, 0.1), length_scale_m=(20, 20, 5)
    )
    turbulence = hover_wind(wind, 4000.0, 0.1)
    along = turbulence @ np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    across = turbulence @ np.array([-1.0, 1.0, 0.0]) / math.sqrt(2)
    assert along.std() == pytest.approx(2.0, rel=0.10)
    assert across.std() == pytest.approx(0.5, rel=0.10)
    assert turbulence[:, 2].std() == pytest.approx(0.1, rel=0.10)


def test_low_altitude_scales_of_the_handbook() -> None:
    """MIL-F-8785C: at 1000 ft the low-altitude model is isotropic (L = h, sigma_u = sigma_w);
    sigma_w = 0.1 W_20 with W_20 = 30 kt for moderate; below 10 ft the 10-ft values hold."""
    top = low_altitude_scales(1000 * FT_M, 30 * KNOT_MPS)
    assert top.length_scale_m == pytest.approx((304.8, 304.8, 304.8), rel=1e-12)
    assert top.sigma_mps == pytest.approx((1.5433, 1.5433, 1.5433), rel=1e-4)
    at_20ft = low_altitude_scales(20 * FT_M, 30 * KNOT_MPS)
    assert at_20ft.length_scale_m[2] == pytest.approx(20 * FT_M)
    assert at_20ft.length_scale_m[0] == pytest.approx(20 / 0.19346**1.2 * FT_M, rel=1e-4)
    assert at_20ft.sigma_mps[0] == pytest.approx(1.5433 / 0.19346**0.4, rel=1e-4)
    assert low_altitude_scales(0.5, 10.0) == low_altitude_scales(10 * FT_M, 10.0)


def test_same_seed_same_field_and_the_path_through_it() -> None:
    """A seed fixes the realisation; flying with the wind freezes it (Taylor: the team drifts
    with the air mass), flying against it runs through the field faster."""
    wind = DrydenWind(mean_mps=(4.0, 0.0, 0.0), intensity="light", height_m=10.0, seed=7)
    t = np.arange(0.0, 60.0, 0.01)
    still = np.zeros((t.size, 3))
    first = wind.sample(t, still, still, None)
    assert np.array_equal(first, wind.sample(t, still, still, None))
    assert not np.array_equal(first, wind.reseeded(8).sample(t, still, still, None))
    drifting = wind.sample(t, still, np.tile([4.0, 0.0, 0.0], (t.size, 1)), None)
    assert np.allclose(drifting, drifting[0])
    against = wind.sample(t, still, np.tile([-4.0, 0.0, 0.0], (t.size, 1)), None)
    assert np.allclose(against[: t.size // 2], first[::2][: t.size // 2])


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["wind=dryden", "wind.intensity=stormy"], "wind.intensity=stormy: allowed: light"),
        (
            ["wind=dryden", "wind.length_scale_m=[10,0,5]"],
            "wind.length_scale_m=[10, 0, 5]: entries",
        ),
        (["wind=constant", "wind.mean_mps=[1,2]"], "wind.mean_mps=[1, 2]: needs a list of 3"),
        (["wind=dryden", "wind.intensity=null"], "intensity=None: needs one of intensity"),
    ],
)
def test_bad_wind_values_name_the_key(compose, overrides: list[str], message: str) -> None:
    from slcli.config.build import assemble
    from slcli.errors import ConfigError

    with pytest.raises(ConfigError, match=re.escape(message)):
        assemble(compose(*overrides))


def test_onset_raises_the_whole_wind_linearly_from_still_air() -> None:
    """onset_s = 4: zero at t = 0, half at 2 s, the whole wind from 4 s; the same for the
    turbulence; onset_s = 0 (the default) is the wind from t = 0."""
    t = np.array([0.0, 1.0, 2.0, 4.0, 9.0])
    still = np.zeros((t.size, 3))
    scale = np.array([0.0, 0.25, 0.5, 1.0, 1.0])[:, None]
    mean = np.array([2.0, -1.0, 0.5])
    steady = ConstantWind(mean_mps=tuple(mean), onset_s=4.0).sample(t, still, still, None)
    np.testing.assert_allclose(steady, scale * mean, rtol=1e-12)
    assert np.array_equal(ConstantWind(mean_mps=tuple(mean)).sample(t, still, still, None)[0], mean)
    gusty = DrydenWind(mean_mps=(3.0, 0.0, 0.0), intensity="light", height_m=10.0, seed=3)
    full = gusty.sample(t, still, still, None)
    rising = replace(gusty, onset_s=4.0).sample(t, still, still, None)
    np.testing.assert_allclose(rising, scale * full, rtol=1e-12)


def test_still_air_samples_zero() -> None:
    assert not NoWind().sample(np.zeros(4), np.zeros((4, 3)), np.zeros((4, 3)), None).any()


@pytest.mark.slow
def test_constant_wind_on_a_hovering_team_gives_the_expected_tilt_and_tension() -> None:
    """A steady wind W on a team hovering at rest: every body sees the airspeed -W, so the drag
    pushes the load with A_l W and each quadrotor with A W. At rest (derived from eq. 1/6 and 8,
    not from the code): the cables pull the load with sum F_i = m_l g e_z - A_l W (so the
    resultant tilts upwind by atan(A_l |W| / m_l g) and grows by sqrt(1 + (A_l|W|/m_l g)^2)),
    and the team's total thrust is (m_l + n m) g e_z - (A_l + n A) W."""
    from slcli.app.experiment import run_experiment

    wind = np.array([0.3, 0.4, 0.0])  # 0.5 m/s towards +x +y
    experiment = run_experiment(
        [
            "scenario=hover",
            "scenario.duration_s=60",
            "load_controller.design_model=physical",  # the well-damped design settles
            "wind=constant",
            f"wind.mean_mps=[{wind[0]},{wind[1]},{wind[2]}]",
            "logging.mcap=false",
            "logging.figures=false",
        ],
        None,
    )
    log, cfg = experiment.outcome.log, experiment.cfg
    assert experiment.summary["status"] == "ok"
    assert experiment.summary["wind_speed_rms_mps"] == pytest.approx(0.5)
    assert np.abs(log.load_velocity_mps[-1]).max() < 1e-4  # at rest
    m_l, m_q, g = cfg.plant.load.mass_kg, cfg.plant.quadrotor.mass_kg, cfg.plant.gravity_mps2
    a_l, a_q, n = cfg.plant.load.drag_Nspm[0], cfg.plant.quadrotor.drag_Nspm[0], 3
    cable_sum = log.cable_force_on_load_N[-1].sum(axis=0)
    assert cable_sum == pytest.approx(np.array([0, 0, m_l * g]) - a_l * wind, abs=2e-4)
    tilt = math.degrees(math.atan2(np.linalg.norm(cable_sum[:2]), cable_sum[2]))
    assert tilt == pytest.approx(math.degrees(math.atan(a_l * 0.5 / (m_l * g))), abs=0.01)
    rotations = quaternions_to_matrices(log.quad_quaternion_wxyz[-1])
    thrust = (log.thrust_N[-1][:, None] * rotations[:, :, 2]).sum(axis=0)
    expected = np.array([0, 0, (m_l + n * m_q) * g]) - (a_l + n * a_q) * wind
    assert thrust == pytest.approx(expected, abs=5e-4)
    # the resultant points upwind: against W
    assert float(np.dot(cable_sum[:2], wind[:2])) < 0
