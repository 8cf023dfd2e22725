"""Terrain surfaces under the team (issue 7): height fields z = h(x, y), world frame, z up.

Plugins implement the small :class:`Terrain` protocol, vectorised over broadcastable ``x``, ``y``:

* ``height(x, y)`` -> h, shape ``broadcast(x, y)``;
* ``gradient(x, y)`` -> (h_x, h_y), shape ``(..., 2)``;
* ``hessian(x, y)`` -> [[h_xx, h_xy], [h_xy, h_yy]], shape ``(..., 2, 2)`` (for the z-acceleration
  feed-forward of the terrain-following reference, z_dd = v^T H v + grad h . a).

Plugins: :class:`FlatTerrain`; :class:`AnalyticTerrain` (a sum of Gaussian hills, sinusoidal waves
and smooth ramps, with exact derivatives); :class:`HeightMapTerrain` (a grid from a ``.npy`` or
``.csv`` file, or inline, interpolated by a bicubic spline: value, gradient and Hessian continuous);
:class:`MappedTerrain` (a terrain given in other coordinates, composed with a smooth coordinate
map: the DEMs of :mod:`slcli.scenario.terrain.dem`, whose grids are in raster coordinates).
The clearance rows of the allocation are :mod:`slcli.control.clearance`, the below-terrain check
:mod:`slcli.sim.terrain_guard`, the logged track and its metrics :mod:`slcli.outputs.terrain_track`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from slcli.errors import show_value
from slcli.files import conf_dir
from slcli.scenario.terrain.splines import mapped_eval, spline_eval

FloatArray = NDArray[np.float64]


class TerrainValueError(ValueError):
    """A terrain parameter outside its allowed range; ``key`` is the parameter's name."""

    def __init__(self, key: str, value: Any, allowed: str) -> None:
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key}={show_value(value)}: {allowed}")


class Terrain(Protocol):
    """Terrain plugin interface: a smooth height field h(x, y), vectorised."""

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray: ...

    def gradient(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """(..., 2): dh/dx, dh/dy."""
        ...

    def hessian(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """(..., 2, 2): second derivatives."""
        ...


def height_gradient(surface: Terrain, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(h, grad h) in one call when the terrain offers ``height_gradient``, else two calls."""
    both = getattr(surface, "height_gradient", None)
    if both is not None:
        return both(x, y)
    return surface.height(x, y), surface.gradient(x, y)


def height_derivatives(
    surface: Terrain, x: ArrayLike, y: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(h, grad h, Hessian) in one pass when the terrain offers ``evaluate``, else three calls."""
    evaluate = getattr(surface, "evaluate", None)
    if evaluate is not None:
        return evaluate(x, y, 2)
    return surface.height(x, y), surface.gradient(x, y), surface.hessian(x, y)


def _xy(x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
    xb, yb = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    return xb, yb


def _points(x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray, tuple[int, ...]]:
    """(px, py, shape): the broadcast query points as contiguous flat arrays, and their shape."""
    xb, yb = _xy(x, y)
    px = np.ascontiguousarray(xb, dtype=float).ravel()
    return px, np.ascontiguousarray(yb, dtype=float).ravel(), xb.shape


class _EvaluatedTerrain(ABC):
    """A terrain whose ``evaluate`` gives value, gradient and Hessian in one pass; the
    :class:`Terrain` methods (and ``height_gradient``) are slices of it."""

    @abstractmethod
    def evaluate(
        self, x: ArrayLike, y: ArrayLike, order: int = 2
    ) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        """(h, gradient or None, Hessian or None): derivatives up to ``order`` (0, 1, 2)."""

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        return self.evaluate(x, y, 0)[0]

    def gradient(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        return self.height_gradient(x, y)[1]

    def height_gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        h, grad, _ = self.evaluate(x, y, 1)
        assert grad is not None
        return h, grad

    def hessian(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        hess = self.evaluate(x, y, 2)[2]
        assert hess is not None
        return hess


def _finite_vector(
    key: str, value: Any, length: int, positive: bool = False, scalar: bool = False
) -> FloatArray:
    """``length`` finite floats (one number stands for all of them when ``scalar``)."""
    try:
        values = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    except (TypeError, ValueError) as error:
        raise TerrainValueError(key, value, f"needs {length} numbers") from error
    if scalar and np.ndim(value) == 0 and length > 1:
        values = np.full(length, values[0])
    if values.size != length:
        raise TerrainValueError(key, value, f"needs {length} entries")
    if not np.all(np.isfinite(values)):
        raise TerrainValueError(key, value, "entries must be finite")
    if positive and not np.all(values > 0):
        raise TerrainValueError(key, value, "entries must be > 0")
    return values


def _finite(key: str, value: Any, positive: bool = False) -> float:
    ok = isinstance(value, int | float) and math.isfinite(value) and (value > 0 or not positive)
    if not ok:
        raise TerrainValueError(
            key, value, "must be a finite number" + (" > 0" if positive else "")
        )
    return float(value)


# --------------------------------------------------------------------------------------------
# Flat and analytic terrains
# --------------------------------------------------------------------------------------------


@dataclass
class FlatTerrain:
    """Level ground at ``height_m``."""

    height_m: float = 0.0

    def __post_init__(self) -> None:
        _finite("height_m", self.height_m)

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        xb, _ = _xy(x, y)
        return np.full(xb.shape, float(self.height_m))

    def gradient(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        xb, _ = _xy(x, y)
        return np.zeros(xb.shape + (2,))

    def hessian(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        xb, _ = _xy(x, y)
        return np.zeros(xb.shape + (2, 2))


@dataclass
class Hill:
    """Gaussian hill h = height exp(-d^T S d / 2), d = p - center, S = R diag(1/w^2) R^T.

    ``width_m`` are the standard deviations along the hill's own axes, the first one turned by
    ``angle_deg`` from world x. A negative height makes a hollow.
    """

    center_m: Sequence[float] = (0.0, 0.0)
    height_m: float = 1.0
    width_m: Sequence[float] | float = 5.0
    angle_deg: float = 0.0


@dataclass
class Wave:
    """Sinusoid h = amplitude sin(2 pi (e . p) / wavelength + phase), e = (cos, sin)(direction)."""

    amplitude_m: float = 0.5
    wavelength_m: float = 20.0
    direction_deg: float = 0.0
    phase_deg: float = 0.0


@dataclass
class Ramp:
    """Smooth step of ``rise_m`` over ``length_m`` along ``direction_deg``, starting where
    e . p = ``start_m``: h = rise s((e . p - start) / length), s the eq. 35 quintic (C2)."""

    rise_m: float = 1.0
    start_m: float = 0.0
    length_m: float = 10.0
    direction_deg: float = 0.0


def _as(cls: type, item: Any, key: str) -> Any:
    if isinstance(item, cls):
        return item
    if not isinstance(item, dict):
        raise TerrainValueError(key, item, f"must be a mapping of {cls.__name__} fields")
    try:
        return cls(**item)
    except TypeError as error:
        raise TerrainValueError(key, item, str(error)) from error


@dataclass
class AnalyticTerrain(_EvaluatedTerrain):
    """``base_height_m`` + plane ``slope`` . p + sum of hills, waves and ramps (exact derivatives).

    The components of each kind are evaluated together (arrays over components), so the cost of a
    call hardly depends on how many there are.
    """

    base_height_m: float = 0.0
    slope: Sequence[float] = (0.0, 0.0)
    hills: Sequence[Hill | dict[str, Any]] = field(default_factory=list)
    waves: Sequence[Wave | dict[str, Any]] = field(default_factory=list)
    ramps: Sequence[Ramp | dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        _finite("base_height_m", self.base_height_m)
        self._slope = _finite_vector("slope", self.slope, 2)
        centers, heights, metrics = [], [], []
        for k, hill_item in enumerate(self.hills):
            hill = _as(Hill, hill_item, f"hills[{k}]")
            centers.append(_finite_vector(f"hills[{k}].center_m", hill.center_m, 2))
            heights.append(_finite(f"hills[{k}].height_m", hill.height_m))
            width = _finite_vector(f"hills[{k}].width_m", hill.width_m, 2, True, True)
            angle = math.radians(_finite(f"hills[{k}].angle_deg", hill.angle_deg))
            rot = np.array(
                [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]]
            )
            metrics.append(rot @ np.diag(1.0 / width**2) @ rot.T)
        self._hill_center = np.array(centers).reshape(-1, 2)  # (H, 2)
        self._hill_height = np.array(heights, dtype=float)  # (H,)
        self._hill_metric = np.array(metrics).reshape(-1, 2, 2)  # (H, 2, 2), symmetric
        amplitudes, wavenumbers, phases = [], [], []
        for k, wave_item in enumerate(self.waves):
            wave = _as(Wave, wave_item, f"waves[{k}]")
            amplitudes.append(_finite(f"waves[{k}].amplitude_m", wave.amplitude_m))
            wavelength = _finite(f"waves[{k}].wavelength_m", wave.wavelength_m, positive=True)
            direction = math.radians(_finite(f"waves[{k}].direction_deg", wave.direction_deg))
            wavenumbers.append(
                2 * math.pi / wavelength * np.array([math.cos(direction), math.sin(direction)])
            )
            phases.append(math.radians(_finite(f"waves[{k}].phase_deg", wave.phase_deg)))
        self._wave_amplitude = np.array(amplitudes, dtype=float)  # (W,)
        self._wave_number = np.array(wavenumbers).reshape(-1, 2)  # (W, 2)
        self._wave_phase = np.array(phases, dtype=float)
        rises, starts, lengths, units = [], [], [], []
        for k, ramp_item in enumerate(self.ramps):
            ramp = _as(Ramp, ramp_item, f"ramps[{k}]")
            rises.append(_finite(f"ramps[{k}].rise_m", ramp.rise_m))
            starts.append(_finite(f"ramps[{k}].start_m", ramp.start_m))
            lengths.append(_finite(f"ramps[{k}].length_m", ramp.length_m, positive=True))
            direction = math.radians(_finite(f"ramps[{k}].direction_deg", ramp.direction_deg))
            units.append(np.array([math.cos(direction), math.sin(direction)]))
        self._ramp_rise = np.array(rises, dtype=float)  # (R,)
        self._ramp_start = np.array(starts, dtype=float)
        self._ramp_length = np.array(lengths, dtype=float)
        self._ramp_unit = np.array(units).reshape(-1, 2)  # (R, 2)

    def evaluate(
        self, x: ArrayLike, y: ArrayLike, order: int = 2
    ) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        """(h, gradient or None, Hessian or None): derivatives up to ``order`` (0, 1, 2)."""
        px, py, shape = _points(x, y)
        h = np.empty(px.size)
        grad = np.empty((px.size, 2))
        hess = np.empty((px.size, 2, 2))
        _analytic_terrain(
            px, py, order, float(self.base_height_m), self._slope,
            self._hill_center, self._hill_height, self._hill_metric,
            self._wave_amplitude, self._wave_number, self._wave_phase,
            self._ramp_rise, self._ramp_start, self._ramp_length, self._ramp_unit,
            h, grad, hess,
        )  # fmt: skip
        return (
            h.reshape(shape),
            grad.reshape(shape + (2,)) if order >= 1 else None,
            hess.reshape(shape + (2, 2)) if order >= 2 else None,
        )


@njit(cache=True)
def _analytic_terrain(
    px: np.ndarray,
    py: np.ndarray,
    order: int,
    base: float,
    slope: np.ndarray,
    hill_center: np.ndarray,
    hill_height: np.ndarray,
    hill_metric: np.ndarray,
    wave_amplitude: np.ndarray,
    wave_number: np.ndarray,
    wave_phase: np.ndarray,
    ramp_rise: np.ndarray,
    ramp_start: np.ndarray,
    ramp_length: np.ndarray,
    ramp_unit: np.ndarray,
    h: np.ndarray,
    grad: np.ndarray,
    hess: np.ndarray,
) -> None:
    """AnalyticTerrain at points (px, py): value, gradient (order >= 1), Hessian (order >= 2).

    Compiled (the allocation evaluates the terrain under 3 quadrotors a few times per period).
    Hill: v = A exp(-d^T S d / 2), grad = -v S d, H = v ((S d)(S d)^T - S).
    Wave: a sin(k . p + phi).
    Ramp: rise s(tau), tau = (e . p - start) / L, s the eq. 35 quintic clipped to [0, 1].
    """
    for n in range(px.size):
        x, y = px[n], py[n]
        value = base + slope[0] * x + slope[1] * y
        gx, gy = slope[0], slope[1]
        hxx, hxy, hyy = 0.0, 0.0, 0.0
        for k in range(hill_height.size):
            dx, dy = x - hill_center[k, 0], y - hill_center[k, 1]
            sx = hill_metric[k, 0, 0] * dx + hill_metric[k, 0, 1] * dy
            sy = hill_metric[k, 1, 0] * dx + hill_metric[k, 1, 1] * dy
            v = hill_height[k] * math.exp(-0.5 * (dx * sx + dy * sy))
            value += v
            gx -= v * sx
            gy -= v * sy
            hxx += v * (sx * sx - hill_metric[k, 0, 0])
            hxy += v * (sx * sy - hill_metric[k, 0, 1])
            hyy += v * (sy * sy - hill_metric[k, 1, 1])
        for k in range(wave_amplitude.size):
            kx, ky = wave_number[k, 0], wave_number[k, 1]
            arg = kx * x + ky * y + wave_phase[k]
            sn, cs = wave_amplitude[k] * math.sin(arg), wave_amplitude[k] * math.cos(arg)
            value += sn
            gx += cs * kx
            gy += cs * ky
            hxx -= sn * kx * kx
            hxy -= sn * kx * ky
            hyy -= sn * ky * ky
        for k in range(ramp_rise.size):
            ex, ey, length = ramp_unit[k, 0], ramp_unit[k, 1], ramp_length[k]
            u = min(max((ex * x + ey * y - ramp_start[k]) / length, 0.0), 1.0)
            s = 6 * u**5 - 15 * u**4 + 10 * u**3
            ds = (30 * u**4 - 60 * u**3 + 30 * u**2) * ramp_rise[k] / length
            dds = (120 * u**3 - 180 * u**2 + 60 * u) * ramp_rise[k] / length**2
            value += ramp_rise[k] * s
            gx += ds * ex
            gy += ds * ey
            hxx += dds * ex * ex
            hxy += dds * ex * ey
            hyy += dds * ey * ey
        h[n] = value
        if order >= 1:
            grad[n, 0], grad[n, 1] = gx, gy
        if order >= 2:
            hess[n, 0, 0], hess[n, 0, 1], hess[n, 1, 0], hess[n, 1, 1] = hxx, hxy, hxy, hyy


# --------------------------------------------------------------------------------------------
# Height map
# --------------------------------------------------------------------------------------------


def resolve_path(path: str) -> Path:
    """``path`` if absolute; a relative one against the config tree the configs come from (the
    shipped ``slcli.conf``, so ``conf/terrain/*.yaml`` name files beside them), then against
    the working directory (returned as given when neither has it, for the error message)."""
    candidate = Path(path).expanduser()
    if candidate.is_absolute():
        return candidate
    shipped = conf_dir() / candidate
    return shipped if shipped.exists() else candidate


def load_grid(path: str) -> FloatArray:
    """A 2-D height grid from ``.npy`` or ``.csv`` (comma separated, ``#`` comments)."""
    resolved = resolve_path(path)
    suffix = resolved.suffix.lower()
    if suffix not in (".npy", ".csv"):
        raise TerrainValueError("path", path, "allowed file types: .npy, .csv")
    if not resolved.is_file():
        raise TerrainValueError("path", path, "file not found")
    try:
        if suffix == ".npy":
            grid = np.load(resolved, allow_pickle=False)
        else:
            grid = np.loadtxt(resolved, delimiter=",", comments="#", ndmin=2)
    except (OSError, ValueError) as error:
        raise TerrainValueError("path", path, f"cannot read: {error}") from error
    return np.asarray(grid, dtype=float)


@dataclass
class HeightMapTerrain(_EvaluatedTerrain):
    """Height grid interpolated by a bicubic spline (scipy ``RectBivariateSpline``, k = 3, s = 0).

    ``heights[j][i]`` (rows along y) is the height at (x0 + i dx, y0 + j dy) with ``origin_m`` =
    (x0, y0) and ``spacing_m`` = (dx, dy) (one number for both). Give the grid either in a file
    (``path``: ``.npy`` or ``.csv``; relative paths are tried in the config tree, then from the
    working directory) or inline (``heights``). The spline passes through every grid value and has
    continuous value, gradient and Hessian across cells. Outside the grid the terrain is extended
    by clamping the query point to the grid's edge (gradient zero across the edge).
    """

    path: str | None = None
    heights: Sequence[Sequence[float]] | NDArray[np.floating[Any]] | None = None
    origin_m: Sequence[float] = (0.0, 0.0)
    spacing_m: Sequence[float] | float = 1.0
    height_offset_m: float = 0.0
    height_scale: float = 1.0

    def __post_init__(self) -> None:
        from scipy.interpolate import RectBivariateSpline  # lazy: start-up time

        if (self.path is None) == (self.heights is None):
            raise TerrainValueError("path", self.path, "give exactly one of path or heights")
        if self.path is not None:
            grid = load_grid(str(self.path))
            key = "path"
        else:
            try:
                grid = np.asarray(self.heights, dtype=float)
            except ValueError as error:
                raise TerrainValueError("heights", "...", "must be a rectangular grid") from error
            key = "heights"
        if grid.ndim != 2:
            raise TerrainValueError(key, f"array of shape {grid.shape}", "must be a 2-D grid")
        if min(grid.shape) < 4:
            raise TerrainValueError(
                key, f"grid of shape {grid.shape}", "needs at least 4 x 4 points (bicubic)"
            )
        bad = np.argwhere(~np.isfinite(grid))
        if bad.size:
            j, i = bad[0]
            raise TerrainValueError(
                key, f"grid with {len(bad)} non-finite values (first at row {j}, column {i})",
                "all heights must be finite",
            )  # fmt: skip
        origin = _finite_vector("origin_m", self.origin_m, 2)
        spacing = _finite_vector("spacing_m", self.spacing_m, 2, True, True)
        offset = _finite("height_offset_m", self.height_offset_m)
        scale = _finite("height_scale", self.height_scale)
        self.grid = offset + scale * grid
        ny, nx = grid.shape
        self.x_nodes = origin[0] + spacing[0] * np.arange(nx)
        self.y_nodes = origin[1] + spacing[1] * np.arange(ny)
        self._spline = RectBivariateSpline(self.x_nodes, self.y_nodes, self.grid.T, kx=3, ky=3, s=0)

        self._tx, self._ty, coefficients = self._spline.tck
        self._coefficients = np.ascontiguousarray(coefficients, dtype=float)

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid."""
        return (
            float(self.x_nodes[0]),
            float(self.x_nodes[-1]),
            float(self.y_nodes[0]),
            float(self.y_nodes[-1]),
        )

    @property
    def spline(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(x knots, y knots, coefficients) of the bicubic spline (:mod:`.splines`)."""
        return self._tx, self._ty, self._coefficients

    def evaluate(
        self, x: ArrayLike, y: ArrayLike, order: int = 2
    ) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        """(h, gradient or None, Hessian or None): derivatives up to ``order`` (0, 1, 2)."""
        px, py, shape = _points(x, y)
        out = np.empty((px.size, 6))
        spline_eval(*self.spline, px, py, out)
        return _unpack(out, shape, order)


def _unpack(
    out: FloatArray, shape: tuple[int, ...], order: int
) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
    """Rows (h, h_x, h_y, h_xx, h_xy, h_yy) -> (h, gradient, Hessian) shaped like the input."""
    grad = out[:, 1:3].reshape(shape + (2,)) if order >= 1 else None
    hess = None
    if order >= 2:
        hess = out[:, [3, 4, 4, 5]].reshape(shape + (2, 2))
    return out[:, 0].reshape(shape), grad, hess


@dataclass
class MappedTerrain(_EvaluatedTerrain):
    """A height map given in other coordinates: h(x, y) = b(u(x, y), v(x, y)).

    ``base`` is the height map b over (u, v) (e.g. a DEM's grid over raster cell indices), ``u``
    and ``v`` the coordinate map as two more height maps (their height is the coordinate; the
    map is clamped to their grid, the base to its own). Chain rule, with J = d(u, v)/d(x, y):

        grad h = J^T grad b,    H_h = J^T H_b J + b_u H_u + b_v H_v

    so value, gradient and Hessian are as smooth as the splines; evaluated compiled, in one pass.
    """

    base: HeightMapTerrain
    u: HeightMapTerrain
    v: HeightMapTerrain

    def evaluate(
        self, x: ArrayLike, y: ArrayLike, order: int = 2
    ) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        """(h, gradient or None, Hessian or None): derivatives up to ``order`` (0, 1, 2)."""
        px, py, shape = _points(x, y)
        out = np.empty((px.size, 6))
        mapped_eval(*self.base.spline, *self.u.spline, *self.v.spline, px, py, order, out)
        return _unpack(out, shape, order)


def terrain_grid(
    surface: Terrain, points: FloatArray, pad_m: float = 5.0, resolution: int = 80
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(X, Y, Z) of the terrain over the bounding box of ``points`` (..., 3) plus ``pad_m``."""
    flat = points.reshape(-1, 3)
    low, high = flat[:, :2].min(axis=0), flat[:, :2].max(axis=0)
    pad = np.maximum(pad_m, 0.1 * float(np.max(high - low)))  # at least a tenth of the span
    x0, y0 = low - pad
    x1, y1 = high + pad
    span = max(x1 - x0, y1 - y0)
    nx = max(8, round(resolution * (x1 - x0) / span))
    ny = max(8, round(resolution * (y1 - y0) / span))
    xs, ys = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny))
    return xs, ys, surface.height(xs, ys)
