"""Digital elevation models under the team (issue 18): GeoTIFF tiles and the Jacksboro sample DEM.

A DEM is a raster of elevations in some coordinate reference system (CRS). The run's horizontal
frame is a local east-north frame in metres around an ``origin`` (:class:`LocalFrame`):

* geographic rasters (lon/lat degrees): a transverse Mercator projection centred on the origin
  (scale 1 there, on the raster's own datum), i.e. east and north metres of the tangent plane to
  within 1 ppm inside 9 km (the scale grows as 1 + d^2 / 2R^2);
* projected rasters (UTM, national grids): the raster's own easting and northing minus the origin,
  converted to metres by the CRS's unit factor (US survey feet and the like).

Heights z are the raster's elevations (times ``height_scale`` plus ``height_offset_m``), not
reduced by the tangent plane's drop d^2 / 2R (7 mm at 300 m): the terrain-following reference and
the clearances depend on heights above the ground only. Coordinates are transformed by PROJ through
rasterio (``rasterio.warp.transform``), once per window: the run itself evaluates splines.

**Window.** Only the part of the raster the flight needs is read: ``read_around(track)`` takes the
horizontal track of the load (local metres; :func:`slcli.config.build.build_trajectory` passes the
reference's), and reads the cells covering its bounding box plus ``margin_m`` plus ``PAD_CELLS``
(so the spline there does not feel the window's edge), so a 10 000 x 10 000 tile costs what the
flight covers. A flight that leaves the raster is refused (``TerrainValueError``: exit 2).

**Surface.** The window's elevations are interpolated by the bicubic spline of
:class:`~slcli.scenario.terrain.surfaces.HeightMapTerrain` over cell indices (it passes through
every cell centre's value; value, gradient and Hessian are continuous across cells); the map from
local metres to cell indices is fitted by the same spline on a grid of ``MAP_NODES`` x
``MAP_NODES`` points transformed by PROJ (exact for projected rasters, whose map is affine; for
geographic ones within 1e-9 cells of PROJ over a few km); :class:`MappedTerrain` composes them
with the chain rule. Outside the window the terrain is extended by clamping (as HeightMapTerrain).

**Nodata.** Cells equal to the raster's nodata value (or not finite) are filled with the value of
the nearest valid cell (Euclidean distance in metres). A flight whose track passes over a filled
cell farther than ``max_fill_m`` from valid data is refused (exit 2): it would fly over invented
ground. Small voids (the typical SRTM holes of a few cells) are flown over filled.

rasterio is the optional extra ``slcli[dem]`` (it bundles GDAL and PROJ, ~25 MB, which runs
without terrain do not need); without it these plugins refuse with a one-line message naming it.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from slcli.rules import memory_budget_bytes
from slcli.scenario.terrain.surfaces import (
    HeightMapTerrain,
    MappedTerrain,
    TerrainValueError,
    resolve_path,
)

FloatArray = NDArray[np.float64]
EXTRA = "slcli[dem]"
PAD_CELLS = 8  # cells read beyond the margin: the spline there is within ~1e-5 of the full grid's
MAP_NODES = 17  # per axis, the grid on which the local-metres -> cell-index map is fitted
WGS84 = "EPSG:4326"
ORIGIN_CRS = ("lonlat", "raster")
MIN_CELLS = 4  # per axis: the bicubic spline's least grid (HeightMapTerrain)
#: Peak bytes per cell of the window while it is read and fitted: the raster's values and
#: mask, the float grid, the nearest-valid fill (indices and distances), the spline.
BYTES_PER_CELL = 80


def _rasterio(target: str) -> Any:
    """The rasterio module, or a TerrainValueError naming the extra that brings it."""
    try:
        import rasterio  # lazy: an optional extra, slow to import (GDAL, PROJ)
        import rasterio.warp  # noqa: F401  # lazy: the transform used below
    except ImportError as error:
        raise TerrainValueError(
            "_target_", target, f"needs rasterio, not installed: pip install '{EXTRA}'"
        ) from error
    return rasterio


def _transform(src: Any, dst: Any, xs: ArrayLike, ys: ArrayLike) -> tuple[FloatArray, FloatArray]:
    from rasterio.warp import transform  # lazy: optional extra, slow to import

    x = np.asarray(xs, dtype=float)
    y = np.asarray(ys, dtype=float)
    out_x, out_y = transform(src, dst, x.ravel().tolist(), y.ravel().tolist())
    return np.asarray(out_x).reshape(x.shape), np.asarray(out_y).reshape(y.shape)


@dataclass
class LocalFrame:
    """Local east-north metres <-> the raster's CRS, about ``origin`` (in the raster's CRS units:
    lon, lat degrees for a geographic raster, easting, northing for a projected one)."""

    crs: Any  # rasterio.crs.CRS of the raster
    origin: tuple[float, float]

    def __post_init__(self) -> None:
        from rasterio.crs import CRS  # lazy: optional extra, slow to import

        self.geographic = bool(self.crs.is_geographic)
        if self.geographic:
            geodetic = {k: v for k, v in self.crs.to_dict().items() if k not in ("init", "proj")}
            lon0, lat0 = self.origin
            self.local_crs = CRS.from_dict(
                {**geodetic, "proj": "tmerc", "lat_0": lat0, "lon_0": lon0, "k_0": 1.0,
                 "x_0": 0.0, "y_0": 0.0, "units": "m"}
            )  # fmt: skip
            self.unit_m = 1.0
        else:
            self.local_crs = None
            self.unit_m = float(self.crs.linear_units_factor[1])

    def to_local(self, X: ArrayLike, Y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Raster CRS coordinates -> local east, north [m]."""
        if self.geographic:
            return _transform(self.crs, self.local_crs, X, Y)
        x0, y0 = self.origin
        return (
            (np.asarray(X, dtype=float) - x0) * self.unit_m,
            (np.asarray(Y, dtype=float) - y0) * self.unit_m,
        )

    def to_raster(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Local east, north [m] -> raster CRS coordinates."""
        if self.geographic:
            return _transform(self.local_crs, self.crs, x, y)
        x0, y0 = self.origin
        return (
            x0 + np.asarray(x, dtype=float) / self.unit_m,
            y0 + np.asarray(y, dtype=float) / self.unit_m,
        )

    def lonlat_to_local(self, lon: ArrayLike, lat: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """WGS84 longitude, latitude [deg] (what a map shows) -> local east, north [m]."""
        return self.to_local(*_transform(WGS84, self.crs, lon, lat))


def _vector2(key: str, value: Any) -> tuple[float, float]:
    try:
        pair = [float(v) for v in value]
    except (TypeError, ValueError) as error:
        raise TerrainValueError(key, value, "needs 2 numbers") from error
    if len(pair) != 2 or not all(math.isfinite(v) for v in pair):
        raise TerrainValueError(key, value, "needs 2 finite numbers")
    return pair[0], pair[1]


def _positive(key: str, value: Any) -> float:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise TerrainValueError(key, value, "must be a finite number > 0")
    return float(value)


@dataclass
class RasterTerrain(ABC):
    """A DEM raster as a terrain (module docstring); subclasses say where the raster comes from.

    ``origin`` (None: the raster's centre) fixes the local frame, known as soon as the plugin is
    built (``frame``, ``lonlat_to_local``: for waypoints); it is WGS84 longitude, latitude with
    ``origin_crs: lonlat`` (what a map shows, whatever the raster's CRS), or in the raster's own
    CRS units with ``origin_crs: raster``; it must lie on the raster. The heights exist after
    ``read_around(track)``; before, ``height``/``gradient``/``hessian`` raise. The window read
    is bounded by this machine's memory (``BYTES_PER_CELL`` a cell).
    """

    origin: Sequence[float] | None = None
    origin_crs: str = "lonlat"
    margin_m: float = 100.0
    max_fill_m: float = 100.0
    band: int = 1
    height_scale: float = 1.0
    height_offset_m: float = 0.0

    def __post_init__(self) -> None:
        _rasterio(type(self).__name__)
        _positive("margin_m", self.margin_m)
        _positive("max_fill_m", self.max_fill_m)
        for key in ("height_scale", "height_offset_m"):
            value = getattr(self, key)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise TerrainValueError(key, value, "must be a finite number")
        if self.origin_crs not in ORIGIN_CRS:
            raise TerrainValueError(
                "origin_crs", self.origin_crs, f"allowed: {', '.join(ORIGIN_CRS)}"
            )
        with self._open() as dataset:
            if dataset.crs is None:
                raise TerrainValueError("path", self._name, "the raster has no CRS")
            if not (isinstance(self.band, int) and 1 <= self.band <= dataset.count):
                raise TerrainValueError("band", self.band, f"allowed: 1..{dataset.count}")
            self.raster_shape: tuple[int, int] = (int(dataset.height), int(dataset.width))
            if min(self.raster_shape) < MIN_CELLS:
                raise TerrainValueError(
                    "path", self._name,
                    f"the raster has {dataset.height} x {dataset.width} cells; a terrain needs at "
                    f"least {MIN_CELLS} x {MIN_CELLS} (bicubic)",
                )  # fmt: skip
            self.raster_transform = dataset.transform
            self.nodata = dataset.nodatavals[self.band - 1]
            centre = dataset.transform @ (dataset.width / 2, dataset.height / 2)
            origin = centre if self.origin is None else self._origin_in_raster_crs(dataset.crs)
            self.frame = LocalFrame(dataset.crs, (float(origin[0]), float(origin[1])))
        if self.origin is not None:
            col, row = ~self.raster_transform @ self.frame.origin
            ny, nx = self.raster_shape
            if not (0.0 <= col <= nx and 0.0 <= row <= ny):
                crs = "WGS84 lon, lat" if self.origin_crs == "lonlat" else "the raster's CRS units"
                raise TerrainValueError(
                    "origin", list(self.origin),
                    f"outside the raster {self._name} (cell column {col:.4g}, row {row:.4g} of "
                    f"{nx} x {ny}; origin is read as {crs}, origin_crs: {self.origin_crs})",
                )  # fmt: skip

    def _origin_in_raster_crs(self, crs: Any) -> tuple[float, float]:
        """``origin`` in the raster's CRS (from lon/lat unless ``origin_crs: raster``)."""
        lon, lat = _vector2("origin", self.origin)
        if self.origin_crs == "raster" or crs == WGS84:
            return lon, lat
        if not (-180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
            raise TerrainValueError(
                "origin", [lon, lat],
                "not a longitude, latitude in degrees (for the raster's own CRS units set "
                "origin_crs: raster)",
            )  # fmt: skip
        x, y = _transform(WGS84, crs, [lon], [lat])
        return float(x[0]), float(y[0])
        self.window: Any = None  # rasterio Window read, after read_around
        self._surface: MappedTerrain | None = None

    # -- where the raster comes from --------------------------------------------------------

    @property
    @abstractmethod
    def _name(self) -> str:
        """The raster's name in messages."""

    @abstractmethod
    def _open(self) -> AbstractContextManager[Any]:
        """The raster as an open rasterio dataset (a context manager)."""

    # -- coordinates ------------------------------------------------------------------------

    def lonlat_to_local(self, lon: ArrayLike, lat: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """WGS84 longitude, latitude [deg] -> local east, north [m] (waypoints from a map)."""
        return self.frame.lonlat_to_local(lon, lat)

    def cell_index(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Local metres -> (column, row) of the full raster, cell centres at whole numbers."""
        col, row = ~self.raster_transform @ self.frame.to_raster(x, y)
        return np.asarray(col) - 0.5, np.asarray(row) - 0.5

    def cell_centre(self, col: ArrayLike, row: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(column, row) of the full raster -> local metres of the cell centre."""
        c = np.asarray(col, dtype=float) + 0.5
        r = np.asarray(row, dtype=float) + 0.5
        return self.frame.to_local(*(self.raster_transform @ (c, r)))

    # -- reading the window -----------------------------------------------------------------

    def read_around(self, track_m: ArrayLike) -> None:
        """Read the cells under ``track_m`` ((N, 2) local metres) plus the margin; build the spline.

        Raises TerrainValueError when the track leaves the raster or crosses a nodata hole
        farther than ``max_fill_m`` from valid data.
        """
        from rasterio.windows import Window  # lazy: optional extra, slow to import

        track = np.asarray(track_m, dtype=float).reshape(-1, 2)
        track = track[np.all(np.isfinite(track), axis=1)]
        if track.size == 0:
            raise TerrainValueError("origin", self.frame.origin, "no finite flight track")
        ny, nx = self.raster_shape
        col, row = self.cell_index(track[:, 0], track[:, 1])
        outside = (col < -0.5) | (col > nx - 0.5) | (row < -0.5) | (row > ny - 0.5)
        if np.any(outside):
            k = int(np.argmax(outside))
            raise TerrainValueError(
                "origin", list(self.frame.origin),
                f"the flight leaves the raster at x={track[k, 0]:.1f} m, y={track[k, 1]:.1f} m "
                f"(cell column {col[k]:.1f}, row {row[k]:.1f} of {nx} x {ny})",
            )  # fmt: skip
        low = track.min(axis=0) - self.margin_m
        high = track.max(axis=0) + self.margin_m
        edge = np.linspace(0.0, 1.0, 33)
        bx = np.concatenate([edge, np.ones_like(edge), edge, np.zeros_like(edge)])
        by = np.concatenate([np.zeros_like(edge), edge, np.ones_like(edge), edge])
        box_col, box_row = self.cell_index(
            low[0] + bx * (high - low)[0], low[1] + by * (high - low)[1]
        )
        c0 = max(0, math.floor(box_col.min()) - PAD_CELLS)
        c1 = min(nx, math.ceil(box_col.max()) + PAD_CELLS + 1)
        r0 = max(0, math.floor(box_row.min()) - PAD_CELLS)
        r1 = min(ny, math.ceil(box_row.max()) + PAD_CELLS + 1)
        cells, budget = (c1 - c0) * (r1 - r0), memory_budget_bytes()
        if cells * BYTES_PER_CELL > budget:
            raise TerrainValueError(
                "margin_m", self.margin_m,
                f"the window of {self._name} around the flight plus the margin has {c1 - c0} x "
                f"{r1 - r0} cells, about {cells * BYTES_PER_CELL / 2**30:.3g} GiB; at most "
                f"{budget / 2**30:.3g} GiB (half of this machine's) allowed, i.e. "
                f"{int(budget // BYTES_PER_CELL)} cells (a smaller margin_m, or a coarser DEM)",
            )  # fmt: skip
        self.window = Window(c0, r0, c1 - c0, r1 - r0)
        rasterio = _rasterio(type(self).__name__)
        with self._open() as dataset:
            try:
                data = dataset.read(self.band, window=self.window, masked=True)
            except rasterio.errors.RasterioError as error:  # a truncated or corrupt file
                message = str(error).splitlines()[0]
                raise TerrainValueError("path", self._name, f"cannot read: {message}") from error
        grid = np.asarray(np.ma.getdata(data), dtype=float)
        missing = np.ma.getmaskarray(data) | ~np.isfinite(grid)
        if self.nodata is not None and math.isfinite(self.nodata):
            missing |= grid == self.nodata
        # Cell size [m] at the track's centre: the map's scale along columns and rows.
        mid_col, mid_row = float(np.mean(col)), float(np.mean(row))
        cx, cy = self.cell_centre([mid_col, mid_col + 1, mid_col], [mid_row, mid_row, mid_row + 1])
        self.cell_size_m = (float(np.hypot(cx[1] - cx[0], cy[1] - cy[0])),
                            float(np.hypot(cx[2] - cx[0], cy[2] - cy[0])))  # fmt: skip
        grid, self.fill_distance_m = self._fill(grid, missing)
        j = np.clip(np.rint(row).astype(int) - r0, 0, grid.shape[0] - 1)
        i = np.clip(np.rint(col).astype(int) - c0, 0, grid.shape[1] - 1)
        far = self.fill_distance_m[j, i] > self.max_fill_m
        if np.any(far):
            k = int(np.argmax(far))
            raise TerrainValueError(
                "max_fill_m", self.max_fill_m,
                f"the flight crosses a nodata hole of {self._name} at x={track[k, 0]:.1f} m, "
                f"y={track[k, 1]:.1f} m, {self.fill_distance_m[j[k], i[k]]:.0f} m from valid data "
                "(fill the DEM's voids or raise max_fill_m)",
            )  # fmt: skip
        self.filled_cells = int(np.count_nonzero(missing))
        base = HeightMapTerrain(
            heights=grid, origin_m=(c0, r0), spacing_m=1.0,
            height_offset_m=self.height_offset_m, height_scale=self.height_scale,
        )  # fmt: skip
        # The map from local metres to cell indices, over the window's footprint in metres.
        edge_col, edge_row = c0 - 0.5 + bx * (c1 - c0), r0 - 0.5 + by * (r1 - r0)
        foot_x, foot_y = self.cell_centre(edge_col, edge_row)
        xs = np.linspace(foot_x.min(), foot_x.max(), MAP_NODES)
        ys = np.linspace(foot_y.min(), foot_y.max(), MAP_NODES)
        gx, gy = np.meshgrid(xs, ys)  # rows along y, as HeightMapTerrain expects
        map_col, map_row = self.cell_index(gx, gy)
        spacing = (float(xs[1] - xs[0]), float(ys[1] - ys[0]))
        self._surface = MappedTerrain(
            base,
            HeightMapTerrain(heights=map_col, origin_m=(xs[0], ys[0]), spacing_m=spacing),
            HeightMapTerrain(heights=map_row, origin_m=(xs[0], ys[0]), spacing_m=spacing),
        )

    def _fill(self, grid: FloatArray, missing: NDArray[np.bool_]) -> tuple[FloatArray, FloatArray]:
        """(grid with every missing cell set to its nearest valid cell's value, distance [m])."""
        if not np.any(missing):
            return grid, np.zeros(grid.shape)
        if np.all(missing):
            raise TerrainValueError(
                "origin",
                list(self.frame.origin),
                f"no valid elevation under the flight in {self._name}",
            )
        distance, (jj, ii) = ndimage.distance_transform_edt(
            missing, sampling=(self.cell_size_m[1], self.cell_size_m[0]), return_indices=True
        )
        return grid[jj, ii], np.asarray(distance, dtype=float)

    # -- the Terrain protocol ---------------------------------------------------------------

    @property
    def surface(self) -> MappedTerrain:
        if self._surface is None:
            raise RuntimeError(
                f"{type(self).__name__}: no heights read yet; call read_around(track) first"
            )
        return self._surface

    def evaluate(
        self, x: ArrayLike, y: ArrayLike, order: int = 2
    ) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
        """(h, gradient or None, Hessian or None), as :meth:`MappedTerrain.evaluate`."""
        return self.surface.evaluate(x, y, order)

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        return self.surface.height(x, y)

    def gradient(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        return self.surface.gradient(x, y)

    def height_gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray]:
        return self.surface.height_gradient(x, y)

    def hessian(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        return self.surface.hessian(x, y)


@dataclass
class GeoTiffTerrain(RasterTerrain):
    """A GeoTIFF DEM (any CRS rasterio reads; module docstring). ``path``: absolute, or relative
    to the config tree, then to the working directory."""

    path: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.path, str) or not self.path:
            raise TerrainValueError("path", self.path, "needs the GeoTIFF's file name")
        self._resolved = resolve_path(self.path)
        if not self._resolved.is_file():
            raise TerrainValueError("path", self.path, "file not found")
        super().__post_init__()

    @property
    def _name(self) -> str:
        return str(self.path)

    @contextmanager
    def _open(self) -> Iterator[Any]:
        rasterio = _rasterio(type(self).__name__)
        try:
            dataset = rasterio.open(self._resolved)
        except rasterio.errors.RasterioIOError as error:
            raise TerrainValueError("path", self.path, f"cannot read: {error}") from error
        with dataset:
            yield dataset


JACKSBORO_FILE = "jacksboro_fault_dem.npz"


@dataclass
class JacksboroTerrain(RasterTerrain):
    """The USGS elevation model of the Jacksboro fault (Tennessee) in matplotlib's sample data.

    ``jacksboro_fault_dem.npz``: ``elevation`` int16 (344 rows x 403 columns, 236..1076 m),
    ``dx`` = ``dy`` = 1/1200 deg (3 arc-seconds: 74 m east x 93 m north at 36.6 deg N), ``xmin``,
    ``xmax`` the west and east edges (-84.41375, -84.07792), and ``ymin`` = 36.73292, ``ymax`` =
    36.44625 the latitudes of the first and last row's outer edges: row 0 is the north edge (the
    hill-shaded grid shows the Jacksboro fault running NW-SE with Pine Mountain to its NE only
    that way up). Taken as WGS84 lon/lat (the source grid's NAD83 differs by ~1 m) and served as
    an in-memory GeoTIFF through the same code as :class:`GeoTiffTerrain`.
    """

    @property
    def _name(self) -> str:
        return JACKSBORO_FILE

    @contextmanager
    def _open(self) -> Iterator[Any]:
        from matplotlib import cbook  # lazy: start-up time
        from rasterio.io import MemoryFile  # lazy: optional extra, slow to import
        from rasterio.transform import from_origin  # lazy: optional extra

        sample: Any = cbook.get_sample_data(JACKSBORO_FILE)  # numpy's NpzFile
        with sample as dem:
            elevation = np.asarray(dem["elevation"])
            west, north = float(dem["xmin"]), float(dem["ymin"])
            transform = from_origin(west, north, float(dem["dx"]), float(dem["dy"]))
        ny, nx = elevation.shape
        with MemoryFile() as memory:
            with memory.open(
                driver="GTiff", width=nx, height=ny, count=1, dtype=elevation.dtype.name,
                crs=WGS84, transform=transform,
            ) as sink:  # fmt: skip
                sink.write(elevation, 1)
            with memory.open() as dataset:
                yield dataset
