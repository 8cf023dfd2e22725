"""Terrain surfaces under the team: height fields z = h(x, y), world frame, z up.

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
        """(x knots, y knots, coefficients) of the bicubic spline, for :func:`_spline_eval`."""
        return self._tx, self._ty, self._coefficients

    def evaluate(
        self, x: ArrayLike, y: ArrayLike, order: int = 2
    ) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        """(h, gradient or None, Hessian or None): derivatives up to ``order`` (0, 1, 2)."""
        px, py, shape = _points(x, y)
        out = np.empty((px.size, 6))
        _spline_eval(*self.spline, px, py, out)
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


@njit(cache=True)
def _cubic_basis(t: np.ndarray, x: float, ders: np.ndarray, work: np.ndarray) -> int:
    """The 4 cubic B-splines of knots ``t`` that are non-zero at x, and their first and second
    derivatives, into ``ders`` (3, 4); returns the knot span (The NURBS Book, algorithms A2.1 and
    A2.3). ``x`` must lie in [t[3], t[n]], n the number of coefficients; ``work`` is scratch
    space (4, 4), (2, 4), (2, 4) stacked as (8, 4)."""
    n = t.size - 4
    if x >= t[n]:
        span = n - 1
    else:
        lo, hi = 3, n
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if x < t[mid]:
                hi = mid
            else:
                lo = mid
        span = lo
    ndu, a = work[:4], work[4:6]
    left, right = work[6], work[7]
    ndu[0, 0] = 1.0
    for j in range(1, 4):
        left[j] = x - t[span + 1 - j]
        right[j] = t[span + j] - x
        saved = 0.0
        for r in range(j):
            ndu[j, r] = right[r + 1] + left[j - r]
            temp = ndu[r, j - 1] / ndu[j, r]
            ndu[r, j] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        ndu[j, j] = saved
    for j in range(4):
        ders[0, j] = ndu[j, 3]
    for r in range(4):
        s1, s2 = 0, 1
        a[0, 0] = 1.0
        for k in range(1, 3):
            d = 0.0
            rk, pk = r - k, 3 - k
            if r >= k:
                a[s2, 0] = a[s1, 0] / ndu[pk + 1, rk]
                d = a[s2, 0] * ndu[rk, pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = k - 1 if r - 1 <= pk else 3 - r
            for j in range(j1, j2 + 1):
                a[s2, j] = (a[s1, j] - a[s1, j - 1]) / ndu[pk + 1, rk + j]
                d += a[s2, j] * ndu[rk + j, pk]
            if r <= pk:
                a[s2, k] = -a[s1, k - 1] / ndu[pk + 1, r]
                d += a[s2, k] * ndu[r, pk]
            ders[k, r] = d
            s1, s2 = s2, s1
    for j in range(4):
        ders[1, j] *= 3.0
        ders[2, j] *= 6.0
    return span


@njit(cache=True)
def _bicubic(
    tx: np.ndarray, ty: np.ndarray, c: np.ndarray, x: float, y: float, work: np.ndarray,
    out: np.ndarray,
) -> None:  # fmt: skip
    """Bicubic spline (knots tx, ty; coefficients c, x-major) at (x, y), clamped to the knots'
    range (derivatives across a clamped edge are zero): out = h, h_x, h_y, h_xx, h_xy, h_yy.
    ``work`` is scratch space (14, 4)."""
    nx, ny = tx.size - 4, ty.size - 4
    inside_x = tx[3] <= x <= tx[nx]
    inside_y = ty[3] <= y <= ty[ny]
    bx, by = work[:3], work[3:6]
    i = _cubic_basis(tx, min(max(x, tx[3]), tx[nx]), bx, work[6:])
    j = _cubic_basis(ty, min(max(y, ty[3]), ty[ny]), by, work[6:])
    for k in range(6):
        out[k] = 0.0
    for a in range(4):
        row = (i - 3 + a) * ny + j - 3
        for b in range(4):
            coef = c[row + b]
            out[0] += bx[0, a] * by[0, b] * coef
            out[1] += bx[1, a] * by[0, b] * coef
            out[2] += bx[0, a] * by[1, b] * coef
            out[3] += bx[2, a] * by[0, b] * coef
            out[4] += bx[1, a] * by[1, b] * coef
            out[5] += bx[0, a] * by[2, b] * coef
    if not inside_x:
        out[1], out[3], out[4] = 0.0, 0.0, 0.0
    if not inside_y:
        out[2], out[5], out[4] = 0.0, 0.0, 0.0


@njit(cache=True)
def _spline_eval(
    tx: np.ndarray, ty: np.ndarray, c: np.ndarray, px: np.ndarray, py: np.ndarray, out: np.ndarray
) -> None:
    """HeightMapTerrain at points (px, py): rows of out = h, h_x, h_y, h_xx, h_xy, h_yy (compiled:
    the allocation evaluates the terrain under each quadrotor in every SQP iteration)."""
    work = np.empty((14, 4))
    for n in range(px.size):
        _bicubic(tx, ty, c, px[n], py[n], work, out[n])


@njit(cache=True)
def _mapped_eval(
    base_tx: np.ndarray, base_ty: np.ndarray, base_c: np.ndarray,
    u_tx: np.ndarray, u_ty: np.ndarray, u_c: np.ndarray,
    v_tx: np.ndarray, v_ty: np.ndarray, v_c: np.ndarray,
    px: np.ndarray, py: np.ndarray, order: int, out: np.ndarray,
) -> None:  # fmt: skip
    """MappedTerrain at points (px, py), the chain rule of its docstring; rows as _spline_eval."""
    work = np.empty((14, 4))
    fu = np.empty(6)
    fv = np.empty(6)
    fb = np.empty(6)
    for n in range(px.size):
        _bicubic(u_tx, u_ty, u_c, px[n], py[n], work, fu)
        _bicubic(v_tx, v_ty, v_c, px[n], py[n], work, fv)
        _bicubic(base_tx, base_ty, base_c, fu[0], fv[0], work, fb)
        row = out[n]
        row[0] = fb[0]
        if order >= 1:  # grad h = J^T grad b, J = [[u_x, u_y], [v_x, v_y]]
            row[1] = fu[1] * fb[1] + fv[1] * fb[2]
            row[2] = fu[2] * fb[1] + fv[2] * fb[2]
        if order >= 2:  # J^T H_b J + b_u H_u + b_v H_v
            ux, uy, vx, vy = fu[1], fu[2], fv[1], fv[2]
            buu, buv, bvv = fb[3], fb[4], fb[5]
            row[3] = ux * (buu * ux + buv * vx) + vx * (buv * ux + bvv * vx)
            row[3] += fb[1] * fu[3] + fb[2] * fv[3]
            row[4] = ux * (buu * uy + buv * vy) + vx * (buv * uy + bvv * vy)
            row[4] += fb[1] * fu[4] + fb[2] * fv[4]
            row[5] = uy * (buu * uy + buv * vy) + vy * (buv * uy + bvv * vy)
            row[5] += fb[1] * fu[5] + fb[2] * fv[5]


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
        _mapped_eval(*self.base.spline, *self.u.spline, *self.v.spline, px, py, order, out)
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
