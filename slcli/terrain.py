"""Terrain under the team (issue 7): surfaces, clearance constraint rows, checks and the log track.

A terrain is a height field z = h(x, y) in the world frame (z up). Plugins implement the small
:class:`Terrain` protocol, vectorised over broadcastable ``x``, ``y`` arrays:

* ``height(x, y)`` -> h, shape ``broadcast(x, y)``;
* ``gradient(x, y)`` -> (h_x, h_y), shape ``(..., 2)``;
* ``hessian(x, y)`` -> [[h_xx, h_xy], [h_xy, h_yy]], shape ``(..., 2, 2)`` (for the z-acceleration
  feed-forward of the terrain-following reference, z_dd = v^T H v + grad h . a).

Plugins: :class:`FlatTerrain`; :class:`AnalyticTerrain` (a sum of Gaussian hills, sinusoidal waves
and smooth ramps, with exact derivatives); :class:`HeightMapTerrain` (a grid from a ``.npy`` or
``.csv`` file, or inline, interpolated by a bicubic spline: value, gradient and Hessian continuous).

Around the surface, :class:`TerrainSetup` holds the clearance margins of the run and provides

* :class:`ClearanceRows`: an extra block of allocation constraint rows (one per quadrotor)
  ``margin - (p_z - h(p_x, p_y)) <= 0`` at the quadrotor position p predicted by the allocation,
  linearised with the terrain gradient (see :mod:`slcli.control.allocation`, ``ExtraRows``);
* :meth:`TerrainSetup.violation`: the per-allocation-period "body below the terrain" check;

and :func:`terrain_track` / :func:`terrain_metrics` compute the logged clearances and the summary
keys ``agl_err_rms_m``, ``agl_err_max_m``, ``clearance_min_load_m``, ``clearance_min_quad_m``,
``clearance_binding_periods``. A run without terrain is measured against flat ground at z = 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from omegaconf import DictConfig, OmegaConf

from slcli.config import ConfigError, check_non_negative, show_value
from slcli.model.rotation import quat_to_matrix, quaternions_to_matrices
from slcli.model.state import LOAD_SIZE, POS, QUAD_SIZE, QUAT

if TYPE_CHECKING:
    from slcli.control.allocation import AllocationGeometry
    from slcli.runlog import RunLog

FloatArray = NDArray[np.float64]

#: Box corner signs (8, 3) for the load's lowest-point clearance.
_BOX_SIGNS = np.array(
    [[sx, sy, sz] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0) for sz in (-1.0, 1.0)]
)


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


def _xy(x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
    xb, yb = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    return xb, yb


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
class AnalyticTerrain:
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
        xb, yb = _xy(x, y)
        shape = xb.shape
        px = np.ascontiguousarray(xb, dtype=float).ravel()
        py = np.ascontiguousarray(yb, dtype=float).ravel()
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

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        return self.evaluate(x, y, 0)[0]

    def gradient(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        grad = self.evaluate(x, y, 1)[1]
        assert grad is not None
        return grad

    def hessian(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        hess = self.evaluate(x, y, 2)[2]
        assert hess is not None
        return hess

    def height_gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        h, grad, _ = self.evaluate(x, y, 1)
        assert grad is not None
        return h, grad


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


def _resolve(path: str) -> Path:
    """``path`` as given (absolute or relative to the working directory), else relative to the
    shipped config tree (so ``conf/terrain/*.yaml`` can name maps beside them)."""
    candidate = Path(path).expanduser()
    if candidate.is_absolute() or candidate.exists():
        return candidate
    from slcli.cli import conf_dir

    shipped = conf_dir() / path
    return shipped if shipped.exists() else candidate


def load_grid(path: str) -> FloatArray:
    """A 2-D height grid from ``.npy`` or ``.csv`` (comma separated, ``#`` comments)."""
    resolved = _resolve(path)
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
class HeightMapTerrain:
    """Height grid interpolated by a bicubic spline (scipy ``RectBivariateSpline``, k = 3, s = 0).

    ``heights[j][i]`` (rows along y) is the height at (x0 + i dx, y0 + j dy) with ``origin_m`` =
    (x0, y0) and ``spacing_m`` = (dx, dy) (one number for both). Give the grid either in a file
    (``path``: ``.npy`` or ``.csv``; relative paths are tried from the working directory, then the
    config tree) or inline (``heights``). The spline passes through every grid value and has
    continuous value, gradient and Hessian across cells. Outside the grid the terrain is extended
    by clamping the query point to the grid's edge (gradient zero across the edge).
    """

    path: str | None = None
    heights: Sequence[Sequence[float]] | None = None
    origin_m: Sequence[float] = (0.0, 0.0)
    spacing_m: Sequence[float] | float = 1.0
    height_offset_m: float = 0.0
    height_scale: float = 1.0

    def __post_init__(self) -> None:
        from scipy.interpolate import RectBivariateSpline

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

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid."""
        return (
            float(self.x_nodes[0]),
            float(self.x_nodes[-1]),
            float(self.y_nodes[0]),
            float(self.y_nodes[-1]),
        )

    def _clamped(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        xb, yb = _xy(x, y)
        x0, x1, y0, y1 = self.bounds_m
        xc, yc = np.clip(xb, x0, x1), np.clip(yb, y0, y1)
        inside = np.stack([(xb >= x0) & (xb <= x1), (yb >= y0) & (yb <= y1)], axis=-1)
        return xc, yc, inside.astype(float)

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        xc, yc, _ = self._clamped(x, y)
        return np.asarray(self._spline.ev(xc, yc), dtype=float).reshape(xc.shape)

    def gradient(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        xc, yc, inside = self._clamped(x, y)
        gx = self._spline.ev(xc, yc, dx=1).reshape(xc.shape)
        gy = self._spline.ev(xc, yc, dy=1).reshape(xc.shape)
        return np.stack([gx, gy], axis=-1) * inside

    def hessian(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        xc, yc, inside = self._clamped(x, y)
        hxx = self._spline.ev(xc, yc, dx=2).reshape(xc.shape) * inside[..., 0]
        hyy = self._spline.ev(xc, yc, dy=2).reshape(xc.shape) * inside[..., 1]
        hxy = (
            self._spline.ev(xc, yc, dx=1, dy=1).reshape(xc.shape) * inside[..., 0] * inside[..., 1]
        )
        return np.stack([np.stack([hxx, hxy], -1), np.stack([hxy, hyy], -1)], axis=-2)


# --------------------------------------------------------------------------------------------
# Clearance: allocation rows and the below-terrain check
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def _predicted_world(
    forces: np.ndarray,
    rho: np.ndarray,
    offsets: np.ndarray,
    cable_length: np.ndarray,
    stiffness: float,
    load_position: np.ndarray,
    load_rotation: np.ndarray,
    world: np.ndarray,
    unit: np.ndarray,
    magnitude: np.ndarray,
) -> None:
    """p_i = x_L + R_L (rho_i + (l_i + |F_i| / K) F_i / |F_i| - o_i), with unit F_i and |F_i|."""
    for i in range(rho.shape[0]):
        f0, f1, f2 = forces[3 * i], forces[3 * i + 1], forces[3 * i + 2]
        mag = max(math.sqrt(f0 * f0 + f1 * f1 + f2 * f2), 1e-9)
        magnitude[i] = mag
        unit[i, 0], unit[i, 1], unit[i, 2] = f0 / mag, f1 / mag, f2 / mag
        reach = cable_length[i] + mag / stiffness
        for a in range(3):
            s = load_position[a]
            for b in range(3):
                s += load_rotation[a, b] * (rho[i, b] + reach * unit[i, b] - offsets[i, b])
            world[i, a] = s


@njit(cache=True)
def _clearance_fill(
    world: np.ndarray,
    unit: np.ndarray,
    magnitude: np.ndarray,
    ground: np.ndarray,
    grad: np.ndarray,
    load_rotation: np.ndarray,
    cable_length: np.ndarray,
    stiffness: float,
    margin: float,
    values: np.ndarray,
    jacobian: np.ndarray,
) -> None:
    """Rows margin - (p_z - h) and their gradient -(R_L^T n)^T dP_i/dF_i, n = (-h_x, -h_y, 1),
    dP_i/dF_i = l (I - u u^T) / |F| + I / K (block diagonal: row i touches F_i only)."""
    jacobian[:, :] = 0.0
    for i in range(world.shape[0]):
        values[i] = margin - (world[i, 2] - ground[i])
        nb = np.empty(3)
        for b in range(3):
            nb[b] = (
                -grad[i, 0] * load_rotation[0, b]
                - grad[i, 1] * load_rotation[1, b]
                + load_rotation[2, b]
            )
        along = nb[0] * unit[i, 0] + nb[1] * unit[i, 1] + nb[2] * unit[i, 2]
        for b in range(3):
            d = cable_length[i] * (nb[b] - along * unit[i, b]) / magnitude[i] + nb[b] / stiffness
            jacobian[i, 3 * i + b] = -d


@dataclass
class ClearanceRows:
    """Allocation rows ``margin - (p_z - h(p_x, p_y)) <= 0``, one per quadrotor (``ExtraRows``).

    p = x_L + R_L P(F) is the quadrotor position the allocation predicts (P of
    :mod:`slcli.control.allocation`, load body frame) with the load pose at the allocation time.
    The row's gradient is -(n^T R_L) dP_i/dF_i with n = (-h_x, -h_y, 1) at p: the terrain is
    linearised about the current iterate like the other non-convex rows of the SQP.
    """

    surface: Terrain
    load_position_m: FloatArray  # (3,) world
    load_rotation: FloatArray  # (3, 3) body -> world
    margin_m: float
    tolerance_m: float
    n_rows: int

    def __post_init__(self) -> None:
        self._world = np.empty((self.n_rows, 3))
        self._unit = np.empty((self.n_rows, 3))
        self._magnitude = np.empty(self.n_rows)

    def positions(
        self, forces: FloatArray, offsets: FloatArray, geometry: AllocationGeometry
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(predicted world positions (n, 3), unit cable directions (n, 3), |F_i| (n,))."""
        _predicted_world(
            forces, geometry.load_attachment_m, offsets, geometry.cable_length_m,
            geometry.cable_stiffness_Npm, self.load_position_m, self.load_rotation,
            self._world, self._unit, self._magnitude,
        )  # fmt: skip
        return self._world, self._unit, self._magnitude

    def evaluate(
        self,
        forces: FloatArray,
        offsets: FloatArray,
        geometry: AllocationGeometry,
        values: FloatArray,
        jacobian: FloatArray,
    ) -> None:
        world, unit, magnitude = self.positions(forces, offsets, geometry)
        ground, grad = height_gradient(self.surface, world[:, 0], world[:, 1])
        _clearance_fill(
            world, unit, magnitude, np.asarray(ground, dtype=float),
            np.ascontiguousarray(grad, dtype=float), self.load_rotation, geometry.cable_length_m,
            geometry.cable_stiffness_Npm, self.margin_m, values, jacobian,
        )  # fmt: skip

    def active(self, values: FloatArray) -> int:
        """How many rows bind (within ``tolerance_m`` of the margin) at ``values``."""
        return int(np.sum(values > -self.tolerance_m))


@dataclass
class TerrainSetup:
    """A run's terrain and its clearance margins (built from the ``terrain`` config node)."""

    surface: Terrain
    quad_margin_m: float
    load_margin_m: float
    binding_tolerance_m: float
    load_size_m: FloatArray

    def clearance_rows(
        self, load_position_m: FloatArray, load_rotation: FloatArray, n: int
    ) -> ClearanceRows:
        return ClearanceRows(
            self.surface,
            np.asarray(load_position_m, dtype=float),
            np.asarray(load_rotation, dtype=float),
            self.quad_margin_m,
            self.binding_tolerance_m,
            n,
        )

    def __post_init__(self) -> None:
        self._half_box = 0.5 * _BOX_SIGNS * np.asarray(self.load_size_m, dtype=float)  # (8, 3)

    def violation(self, x: FloatArray, n: int) -> str:
        """'' or which body is below the terrain (load: its lowest box corner; quadrotor: c.g.)."""
        points = np.empty((8 + n, 3))
        _body_points(x, self._half_box, n, points)
        clearance = points[:, 2] - self.surface.height(points[:, 0], points[:, 1])
        if clearance[:8].min() < 0.0:
            return f"load below the terrain (clearance {clearance[:8].min():.3g} m)"
        if clearance[8:].min() < 0.0:
            i = int(np.argmin(clearance[8:]))
            return f"quadrotor {i} below the terrain (clearance {clearance[8 + i]:.3g} m)"
        return ""


@njit(cache=True)
def _body_points(x: np.ndarray, half_box: np.ndarray, n: int, out: np.ndarray) -> None:
    """The load's 8 box corners, then the n quadrotor c.g. positions (world) from state x."""
    w, qx, qy, qz = x[QUAT], x[QUAT + 1], x[QUAT + 2], x[QUAT + 3]
    norm = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
    r = quat_to_matrix((w / norm, qx / norm, qy / norm, qz / norm))
    for k in range(8):
        for a in range(3):
            s = x[POS + a]
            for b in range(3):
                s += r[a][b] * half_box[k, b]
            out[k, a] = s
    for i in range(n):
        base = LOAD_SIZE + QUAD_SIZE * i + POS
        for a in range(3):
            out[8 + i, a] = x[base + a]


def load_clearance(
    position_m: FloatArray, quaternion_wxyz: FloatArray, size_m: FloatArray, surface: Terrain
) -> FloatArray:
    """Per sample (N,): min over the 8 box corners of corner z - h(corner x, y)."""
    rot = quaternions_to_matrices(np.asarray(quaternion_wxyz, dtype=float).reshape(-1, 4))
    half = 0.5 * _BOX_SIGNS * np.asarray(size_m, dtype=float)
    corners = np.asarray(position_m, dtype=float).reshape(-1, 1, 3) + np.matmul(
        rot.reshape(-1, 3, 3), half.T
    ).transpose(0, 2, 1)
    gap = corners[..., 2] - surface.height(corners[..., 0], corners[..., 1])
    return np.asarray(gap.min(axis=1), dtype=float)


def build_terrain(cfg: DictConfig) -> TerrainSetup | None:
    """The run's TerrainSetup from ``cfg.terrain`` (None when ``terrain.surface`` is null).

    Raises :class:`~slcli.config.ConfigError` naming the key (``terrain.surface.<field>``...).
    """
    from hydra.utils import instantiate

    node = OmegaConf.select(cfg, "terrain")
    if node is None:
        return None
    for key in ("quad_margin_m", "load_margin_m", "binding_tolerance_m"):
        check_non_negative(cfg, f"terrain.{key}")
    size = np.asarray(cfg.plant.load.size_m, dtype=float)
    trajectory = OmegaConf.select(cfg, "scenario.trajectory")
    if isinstance(trajectory, DictConfig) and "height_agl_m" in trajectory:
        h_agl = trajectory.height_agl_m
        least = float(node.load_margin_m) + 0.5 * float(np.linalg.norm(size))
        if not (isinstance(h_agl, int | float) and h_agl >= least):
            raise ConfigError(
                f"scenario.trajectory.height_agl_m={show_value(h_agl)}: must be >= {least:.3g} m "
                f"(terrain.load_margin_m + half the load's diagonal)"
            )
    surface_node = node.get("surface")
    if surface_node is None:
        return None
    try:
        surface = instantiate(surface_node, _convert_="all")
    except Exception as error:  # Hydra wraps constructor errors: report the cause by its key
        cause = error.__cause__ or error
        if isinstance(cause, TerrainValueError):
            raise ConfigError(f"terrain.surface.{cause}") from error
        target = surface_node.get("_target_", "?") if isinstance(surface_node, DictConfig) else "?"
        raise ConfigError(f"terrain.surface ({target}): {str(cause).splitlines()[0]}") from error
    for method in ("height", "gradient", "hessian"):
        if not callable(getattr(surface, method, None)):
            raise ConfigError(
                f"terrain.surface={type(surface).__name__}: a terrain needs a {method}(x, y) method"
            )
    return TerrainSetup(
        surface,
        float(node.quad_margin_m),
        float(node.load_margin_m),
        float(node.binding_tolerance_m),
        size,
    )


START_TOLERANCE_M = 0.01


def check_start(initial_position_m: FloatArray, trajectory: Any) -> None:
    """A terrain-following run must start where its reference starts (terrain + h_AGL), to
    within ``START_TOLERANCE_M`` (the hover trim starts at ``scenario.initial_position_m``)."""
    if getattr(trajectory, "height_agl_m", None) is None:
        return
    start = trajectory.sample(np.zeros(1)).position_m[0]
    if np.max(np.abs(start - initial_position_m)) > START_TOLERANCE_M:
        ground = start[2] - float(trajectory.height_agl_m)
        raise ConfigError(
            f"scenario.initial_position_m={np.round(initial_position_m, 6).tolist()}: must be "
            f"the reference start {np.round(start, 6).tolist()} (terrain {ground:.4g} m + "
            f"scenario.trajectory.height_agl_m)"
        )


# --------------------------------------------------------------------------------------------
# The logged terrain track and the summary metrics
# --------------------------------------------------------------------------------------------


@dataclass
class TerrainTrack:
    """Terrain seen along a run, per log sample (N) and per allocation event (M)."""

    surface: Terrain
    active: bool  # a terrain was configured (False: flat ground at z = 0, metrics only)
    ground_load_m: FloatArray  # (N,) terrain under the load c.g.
    ground_desired_m: FloatArray  # (N,) terrain under the desired load position
    ground_quads_m: FloatArray  # (N, n) terrain under each quadrotor
    agl_m: FloatArray  # (N,) load c.g. height above the terrain under it
    target_agl_m: FloatArray  # (N,) the AGL the reference asks for
    clearance_load_m: FloatArray  # (N,) lowest load box corner above the terrain under it
    clearance_quads_m: FloatArray  # (N, n) quadrotor c.g. above the terrain under it
    clearance_binding: NDArray[np.int64]  # (M,) clearance rows binding in each allocation
    quad_margin_m: float
    load_margin_m: float
    height_agl_m: float | None


def terrain_track(
    log: RunLog,
    setup: TerrainSetup | None,
    height_agl_m: float | None = None,
    clearance_binding: ArrayLike | None = None,
) -> TerrainTrack:
    """Ground, AGL and clearances along ``log`` (flat ground at z = 0 when ``setup`` is None).

    The target AGL is ``height_agl_m`` for a terrain-following reference, otherwise the desired
    height above the terrain under the desired position (so the AGL error of a run without
    terrain is its vertical position error).
    """
    surface: Terrain = FlatTerrain(0.0) if setup is None else setup.surface
    load = log.load_position_m
    desired = log.desired_position_m
    quads = log.quad_position_m
    ground_load = surface.height(load[:, 0], load[:, 1])
    ground_desired = surface.height(desired[:, 0], desired[:, 1])
    ground_quads = surface.height(quads[..., 0], quads[..., 1])
    if height_agl_m is None:
        target = desired[:, 2] - ground_desired
    else:
        target = np.full(load.shape[0], float(height_agl_m))
    binding = (
        np.zeros(log.qp_status.size, dtype=np.int64)
        if clearance_binding is None
        else np.asarray(clearance_binding, dtype=np.int64)
    )
    return TerrainTrack(
        surface=surface,
        active=setup is not None,
        ground_load_m=ground_load,
        ground_desired_m=ground_desired,
        ground_quads_m=ground_quads,
        agl_m=load[:, 2] - ground_load,
        target_agl_m=target,
        clearance_load_m=load_clearance(load, log.load_quaternion_wxyz, log.load_size_m, surface),
        clearance_quads_m=quads[..., 2] - ground_quads,
        clearance_binding=binding,
        quad_margin_m=0.0 if setup is None else setup.quad_margin_m,
        load_margin_m=0.0 if setup is None else setup.load_margin_m,
        height_agl_m=height_agl_m,
    )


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


def run_track(log: RunLog) -> TerrainTrack:
    """The run's TerrainTrack; flat ground at z = 0 for a log that has none."""
    return log.terrain if log.terrain is not None else terrain_track(log, None)


def terrain_metrics(log: RunLog) -> dict[str, Any]:
    """Summary keys of issue 7 (present for every run; flat ground at z = 0 without terrain)."""
    track = run_track(log)
    agl_error = track.agl_m - track.target_agl_m
    return {
        "agl_err_rms_m": float(np.sqrt(np.mean(agl_error**2))) if agl_error.size else 0.0,
        "agl_err_max_m": float(np.max(np.abs(agl_error))) if agl_error.size else 0.0,
        "clearance_min_load_m": float(track.clearance_load_m.min()),
        "clearance_min_quad_m": float(track.clearance_quads_m.min()),
        "clearance_binding_periods": int(np.count_nonzero(track.clearance_binding)),
    }
