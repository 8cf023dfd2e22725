"""Wind: the air velocity that the drag of the load (A_l, eq. 8) and of each quadrotor (A, eq. 1
and 6) acts against, through the relative airspeed v - w.

``NoWind`` (the default), ``ConstantWind`` (a steady world-frame vector) and ``DrydenWind``: the
steady wind plus Dryden turbulence after MIL-F-8785C / MIL-HDBK-1797, low-altitude model. The
turbulence is a frozen field advected by the mean wind (Taylor's hypothesis), generated along
the path that the load's reference traces through the air mass, s(t) = integral |v_ref - w_mean|
dt, by shaping filters driven by a seeded generator. Its axes follow the low-altitude
convention: u along the horizontal mean wind (+x when there is none), v horizontal to its left,
w vertical.

Modelling choice: the wind is sampled once per physics step at the load's reference path and
held over the step (like the disturbance wrench), and every body of the team feels that value.
The team spans ~1 m horizontally, much less than L_u = L_v (~45 m at 6 m above ground), and
following the reference instead of the flown path moves the sample point by the tracking error
(centimetres to decimetres, against length scales of metres). What it does not capture is the
decorrelation of the vertical gust w over the ~3 m between the load and the quadrotors
(L_w = h); it keeps the compiled step free of field look-ups.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Annotated, Protocol

import numpy as np
import scipy.linalg
from numba import njit

from slcli.rules import NON_NEGATIVE, Length, OneOf, Range

FT_M = 0.3048
KNOT_MPS = 0.514444
#: MIL-HDBK-1797 low-altitude intensities: the wind speed at 20 ft (6 m), W_20.
WIND_AT_6M_MPS = {"light": 15 * KNOT_MPS, "moderate": 30 * KNOT_MPS, "severe": 45 * KNOT_MPS}
#: The low-altitude model holds between 10 ft and 1000 ft above ground; outside, the values at
#: the bounds are used.
LOW_ALTITUDE_BOUNDS_M = (10 * FT_M, 1000 * FT_M)

INTENSITIES = tuple(WIND_AT_6M_MPS)
#: The shortest explicit length scale [m]: the team (~1 m across) feels one sample of the field
#: (module docstring), which stands for the gust over the team only when the gust is longer.
MIN_LENGTH_SCALE_M = 1.0
#: Peak bytes per point of the field's grid while a component is generated (noise, states,
#: series, the interpolated copy).
BYTES_PER_GRID_POINT = 100
Vector3 = Annotated[Sequence[float], Length(3)]
GroundHeight = Callable[[np.ndarray, np.ndarray], np.ndarray]


class Wind(Protocol):
    """Wind plugin interface: the air velocity (world frame, m/s) at each step, (N, 3).

    ``position_m`` / ``velocity_mps`` are the load's reference at the step times ``t_s``;
    ``ground_height`` gives the terrain height under a point (None: flat ground at z = 0).
    ``reseeded`` returns the same wind with another random realisation (studies draw one per
    sample).
    """

    def sample(
        self,
        t_s: np.ndarray,
        position_m: np.ndarray,
        velocity_mps: np.ndarray,
        ground_height: GroundHeight | None,
    ) -> np.ndarray: ...

    def reseeded(self, seed: int) -> Wind: ...


class _SteadyWind:
    """A wind without turbulence: every step sees :meth:`steady_mps` (still air unless a
    subclass gives a mean), and another seed changes nothing."""

    def steady_mps(self) -> np.ndarray:
        return np.zeros(3)

    def rise_s(self) -> float:
        """The onset [s] over which the wind rises from still air (:func:`with_onset`)."""
        return 0.0

    def sample(
        self,
        t_s: np.ndarray,
        position_m: np.ndarray,
        velocity_mps: np.ndarray,
        ground_height: GroundHeight | None,
    ) -> np.ndarray:
        steady = np.broadcast_to(self.steady_mps(), (np.asarray(t_s).size, 3)).copy()
        return with_onset(steady, t_s, self.rise_s())

    def reseeded(self, seed: int) -> Wind:
        return self


@dataclass(frozen=True)
class NoWind(_SteadyWind):
    """Still air (the default): the drag acts on the ground speed, as the report writes it."""


def _mean_vector(mean_mps: Sequence[float]) -> np.ndarray:
    return np.asarray(mean_mps, dtype=float)


def with_onset(wind_mps: np.ndarray, t_s: np.ndarray, onset_s: float) -> np.ndarray:
    """``wind_mps`` (N, 3) scaled by min(t / onset_s, 1): a wind that rises linearly from still
    air over the first ``onset_s`` [s] (0: the whole wind from t = 0). The team starts from a
    still-air trim, so without an onset it meets the wind as one step gust."""
    if onset_s > 0:
        wind_mps = wind_mps * np.clip(np.asarray(t_s, dtype=float) / onset_s, 0.0, 1.0)[:, None]
    return wind_mps


@dataclass(frozen=True)
class ConstantWind(_SteadyWind):
    """A steady wind, ``mean_mps`` in the world frame (m/s; [5, 0, 0] blows towards +x), rising
    from still air over the first ``onset_s`` [s] (:func:`with_onset`)."""

    mean_mps: Vector3 = (0.0, 0.0, 0.0)
    onset_s: Annotated[float, NON_NEGATIVE] = 0.0

    def steady_mps(self) -> np.ndarray:
        return _mean_vector(self.mean_mps)

    def rise_s(self) -> float:
        return float(self.onset_s)


@dataclass(frozen=True)
class TurbulenceScales:
    """Standard deviations (u, v, w) [m/s] and length scales (u, v, w) [m] of the turbulence."""

    sigma_mps: tuple[float, float, float]
    length_scale_m: tuple[float, float, float]


def low_altitude_scales(height_m: float, wind_at_6m_mps: float) -> TurbulenceScales:
    """MIL-F-8785C / MIL-HDBK-1797 low-altitude Dryden scales at ``height_m`` above ground.

    With h in feet: L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2, sigma_w = 0.1 W_20,
    sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4. ``height_m`` is clipped to
    10-1000 ft, the model's range.
    """
    h_ft = float(np.clip(height_m, *LOW_ALTITUDE_BOUNDS_M)) / FT_M
    factor = 0.177 + 0.000823 * h_ft
    length_uv_m = h_ft / factor**1.2 * FT_M
    sigma_w = 0.1 * wind_at_6m_mps
    sigma_uv = sigma_w / factor**0.4
    return TurbulenceScales((sigma_uv, sigma_uv, sigma_w), (length_uv_m, length_uv_m, h_ft * FT_M))


def dryden_filter(order: int, length_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State space (A, B, C) in the path coordinate s [m] of a unit-variance Dryden component.

    order 1 (longitudinal u): G(p) = 1 / (1 + L p), autocorrelation exp(-|xi|/L), integral
    scale L. order 2 (transverse v, w): G(p) = (1 + sqrt(3) L p) / (1 + L p)^2, the shape of
    MIL-F-8785C's Phi_v = sigma^2 L/pi (1 + 3 (L Omega)^2) / (1 + (L Omega)^2)^2, autocorrelation
    (1 - |xi|/(2L)) exp(-|xi|/L), integral scale L/2. Driven by unit white noise; C is scaled
    so that the stationary output variance is 1.
    """
    if order == 1:
        a = np.array([[-1.0 / length_m]])
        b = np.array([[1.0]])
        c = np.array([[1.0]])
    else:  # (1 + sqrt3 L p) / (L^2 p^2 + 2 L p + 1), controllable canonical form
        a = np.array([[0.0, 1.0], [-1.0 / length_m**2, -2.0 / length_m]])
        b = np.array([[0.0], [1.0]])
        c = np.array([[1.0 / length_m**2, math.sqrt(3.0) / length_m]])
    covariance = scipy.linalg.solve_continuous_lyapunov(a, -b @ b.T)
    variance = float((c @ covariance @ c.T)[0, 0])
    return a, b, c / math.sqrt(variance)


@njit(cache=True)
def _propagate(
    transition: np.ndarray, noise_factor: np.ndarray, start: np.ndarray, noise: np.ndarray
) -> np.ndarray:
    """States x_{k+1} = Phi x_k + chol(Q_d) n_k for every row k of ``noise`` (N, m)."""
    n_rows, m = noise.shape
    states = np.empty((n_rows, m))
    for j in range(m):
        states[0, j] = start[j]
    for k in range(n_rows - 1):
        for j in range(m):
            value = 0.0
            for q in range(m):
                value += transition[j, q] * states[k, q] + noise_factor[j, q] * noise[k, q]
            states[k + 1, j] = value
    return states


def dryden_series(
    order: int, length_m: float, step_m: float, n_points: int, rng: np.random.Generator
) -> np.ndarray:
    """``n_points`` samples, ``step_m`` apart along the path, of a unit-variance Dryden component.

    Exact discretisation of :func:`dryden_filter`: with P the stationary state covariance,
    Phi = exp(A ds) and Q_d = P - Phi P Phi^T, so the series is stationary from its first sample
    (the start state is drawn from N(0, P)) and its statistics do not depend on ``step_m``.
    """
    a, b, c = dryden_filter(order, length_m)
    covariance = scipy.linalg.solve_continuous_lyapunov(a, -b @ b.T)
    transition = scipy.linalg.expm(a * step_m)
    step_covariance = covariance - transition @ covariance @ transition.T
    noise_factor = np.linalg.cholesky(step_covariance + 1e-15 * np.eye(order))
    start = np.linalg.cholesky(covariance) @ rng.standard_normal(order)
    noise = rng.standard_normal((n_points, order))
    states = _propagate(transition, noise_factor, start, noise)
    return states @ c[0]


def air_path_m(t_s: np.ndarray, velocity_mps: np.ndarray, mean_mps: np.ndarray) -> np.ndarray:
    """Distance travelled through the frozen field, s(t) = integral |v - w_mean| dt (trapezoid)."""
    speed = np.linalg.norm(np.asarray(velocity_mps, dtype=float) - mean_mps, axis=1)
    steps = 0.5 * (speed[1:] + speed[:-1]) * np.diff(t_s)
    return np.concatenate([[0.0], np.cumsum(steps)])


def turbulence_axes(mean_mps: np.ndarray) -> np.ndarray:
    """World directions of the turbulence components as columns (u, v, w): u along the
    horizontal mean wind (+x when it has none), v horizontal to its left, w up."""
    horizontal = np.array([mean_mps[0], mean_mps[1], 0.0])
    norm = float(np.linalg.norm(horizontal))
    u = horizontal / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
    w = np.array([0.0, 0.0, 1.0])
    return np.column_stack([u, np.cross(w, u), w])


@dataclass(frozen=True)
class DrydenWind:
    """Steady wind ``mean_mps`` plus Dryden turbulence (MIL-F-8785C low-altitude model).

    Scales: ``intensity`` (``light`` / ``moderate`` / ``severe``: W_20 = 15 / 30 / 45 kt) or
    ``wind_at_6m_mps`` set W_20, and the low-altitude formulas give sigma and L at
    ``height_m`` above ground (null: the mean height of the load's reference above the ground);
    ``sigma_mps`` and ``length_scale_m`` (u, v, w) replace them when given. ``seed`` picks the
    realisation; ``points_per_length`` sets the field's grid (points per shortest length scale;
    the field is interpolated linearly between them). The whole wind, mean and turbulence,
    rises from still air over the first ``onset_s`` [s] (:func:`with_onset`).
    """

    mean_mps: Vector3 = (0.0, 0.0, 0.0)
    intensity: Annotated[str, OneOf(*INTENSITIES)] | None = "moderate"
    wind_at_6m_mps: Annotated[float, NON_NEGATIVE] | None = None
    height_m: Annotated[float, NON_NEGATIVE] | None = None
    sigma_mps: Annotated[Sequence[float], Length(3), NON_NEGATIVE] | None = None
    length_scale_m: Annotated[Sequence[float], Length(3), Range(MIN_LENGTH_SCALE_M)] | None = None
    seed: Annotated[int, NON_NEGATIVE] = 0
    points_per_length: Annotated[float, Range(2.0)] = 20.0
    onset_s: Annotated[float, NON_NEGATIVE] = 0.0

    def __post_init__(self) -> None:
        if self.intensity is None and self.wind_at_6m_mps is None and self.sigma_mps is None:
            raise ValueError(
                "intensity=None: needs one of intensity, wind_at_6m_mps or sigma_mps "
                f"(intensity allowed: {', '.join(INTENSITIES)})"
            )

    def field_bytes(self, t_s: np.ndarray, velocity_mps: np.ndarray) -> float:
        """Peak memory of the turbulence field along the reference (times ``t_s``, velocities
        ``velocity_mps``): the grid over the air path at the shortest length scale this wind
        can have (the explicit ones, or the low-altitude model's at its lowest height)."""
        path_m = air_path_m(t_s, velocity_mps, _mean_vector(self.mean_mps))[-1]
        shortest = (
            min(self.length_scale_m)
            if self.length_scale_m is not None
            else min(low_altitude_scales(0.0, 1.0).length_scale_m)
        )
        return (path_m * self.points_per_length / shortest + 2) * BYTES_PER_GRID_POINT

    def scales(self, height_m: float) -> TurbulenceScales:
        """Sigma and L at ``height_m`` above ground, with any explicit values taking over."""
        w20 = self.wind_at_6m_mps
        if w20 is None:
            w20 = WIND_AT_6M_MPS.get(str(self.intensity), 0.0)
        table = low_altitude_scales(height_m, w20)
        sigma = table.sigma_mps if self.sigma_mps is None else self.sigma_mps
        length = table.length_scale_m if self.length_scale_m is None else self.length_scale_m
        return TurbulenceScales(
            (float(sigma[0]), float(sigma[1]), float(sigma[2])),
            (float(length[0]), float(length[1]), float(length[2])),
        )

    def sample(
        self,
        t_s: np.ndarray,
        position_m: np.ndarray,
        velocity_mps: np.ndarray,
        ground_height: GroundHeight | None,
    ) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        mean = _mean_vector(self.mean_mps)
        height = self.height_m
        if height is None:
            position = np.asarray(position_m, dtype=float)
            ground = 0.0 if ground_height is None else ground_height(position[:, 0], position[:, 1])
            height = float(np.mean(position[:, 2] - ground))
        scales = self.scales(height)
        path = air_path_m(t, velocity_mps, mean)
        step = min(scales.length_scale_m) / self.points_per_length
        n_points = int(math.ceil(path[-1] / step)) + 2
        grid = np.arange(n_points) * step
        # one stream per component: the field along s does not depend on how far the run goes
        streams = np.random.SeedSequence(self.seed).spawn(3)
        components = np.empty((t.size, 3))
        for k, order in enumerate((1, 2, 2)):
            rng = np.random.default_rng(streams[k])
            series = dryden_series(order, scales.length_scale_m[k], step, n_points, rng)
            components[:, k] = scales.sigma_mps[k] * np.interp(path, grid, series)
        return with_onset(mean + components @ turbulence_axes(mean).T, t, self.onset_s)

    def reseeded(self, seed: int) -> DrydenWind:
        return replace(self, seed=seed)
