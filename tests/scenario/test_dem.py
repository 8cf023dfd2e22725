"""Real terrain from digital elevation models (GeoTIFF, the Jacksboro sample DEM).

The GeoTIFFs are written here with rasterio, in EPSG:4326 and in UTM zone 33N, with nodata cells:
heights at the cell centres equal the source grid, gradients match the grid's central differences
converted to metres by independent ellipsoid formulas, Hessians match finite differences of the
gradient, nodata cells take the nearest valid height and a large hole under the flight is refused
(exit 2); only the window around the flight is read (a 10 000 x 10 000 tile); lon/lat waypoints;
the Jacksboro DEM's grid and orientation; the ``terrain_following_real`` scenario with and without
look-ahead, its figures and its Foxglove mesh; a missing rasterio names the extra.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rasterio
from matplotlib import cbook
from rasterio.transform import from_origin
from rasterio.warp import transform as warp
from rasterio.windows import Window

from slcli.app.run import simulate_and_write
from slcli.config.build import assemble, build_terrain
from slcli.config.compose import compose_config
from slcli.errors import ConfigError
from slcli.files import conf_dir
from slcli.outputs.figures.terrain import plot_terrain_figures
from slcli.outputs.mcap.terrain_scene import terrain_mesh_entity
from slcli.scenario.terrain.dem import PAD_CELLS, GeoTiffTerrain, JacksboroTerrain
from slcli.scenario.terrain.following import TerrainFollowingTrajectory
from slcli.scenario.terrain.surfaces import FlatTerrain, resolve_path
from slcli.scenario.trajectory import Move
from tests.images import assert_drawn_png

QUIET = ["sim.progress=false", "logging.mcap=false", "logging.figures=false"]
A_WGS84, F_WGS84 = 6378137.0, 1 / 298.257223563
E2 = F_WGS84 * (2 - F_WGS84)


def _radii(lat_deg: Any) -> tuple[Any, Any]:
    """(metres per degree east, metres per degree north) on the WGS84 ellipsoid at lat_deg."""
    s = np.sin(np.radians(lat_deg))
    n = A_WGS84 / np.sqrt(1 - E2 * s**2)
    m = A_WGS84 * (1 - E2) / (1 - E2 * s**2) ** 1.5
    return np.radians(1.0) * n * np.cos(np.radians(lat_deg)), np.radians(1.0) * m


def _write(path: Path, grid: np.ndarray, crs: str, transform: Any, nodata: float | None) -> Path:
    with rasterio.open(
        path, "w", driver="GTiff", width=grid.shape[1], height=grid.shape[0], count=1,
        dtype="float32", crs=crs, transform=transform, nodata=nodata,
    ) as sink:  # fmt: skip
        sink.write(grid.astype(np.float32), 1)
    grid[...] = grid.astype(np.float32)  # the heights as stored
    return path


def _track(length_m: float = 300.0, heading_deg: float = 30.0, n: int = 61) -> np.ndarray:
    s = np.linspace(-0.5, 0.5, n) * length_m
    th = math.radians(heading_deg)
    return np.stack([s * math.cos(th), s * math.sin(th)], axis=1)


def _window_cells(surface: Any) -> tuple[np.ndarray, np.ndarray]:
    w = surface.window
    return np.meshgrid(
        np.arange(w.col_off, w.col_off + w.width),
        np.arange(w.row_off, w.row_off + w.height),
    )


# ---------------------------------------------------------------------------------------------
# EPSG:4326
# ---------------------------------------------------------------------------------------------

LON0, LAT0, STEP_DEG = 7.60, 45.90, 0.0005  # ~39 m east x 56 m north per cell
GEO_SHAPE = (80, 100)  # rows (north to south), columns


def _geo_field(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """A smooth field in degrees: wavelengths of 24 and 30 cells, plus a tilt."""
    u = (lon - LON0) / STEP_DEG
    v = (lat - LAT0) / STEP_DEG
    return (
        800.0 + 0.6 * u - 0.4 * v + 30.0 * np.sin(2 * np.pi * u / 24) * np.cos(2 * np.pi * v / 30)
    )


@pytest.fixture(scope="module")
def geographic_tif(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    west = LON0 - STEP_DEG * GEO_SHAPE[1] / 2
    north = LAT0 + STEP_DEG * GEO_SHAPE[0] / 2
    rows, cols = np.indices(GEO_SHAPE)
    lon = west + (cols + 0.5) * STEP_DEG
    lat = north - (rows + 0.5) * STEP_DEG
    grid = _geo_field(lon, lat)
    grid[40:42, 47:49] = -9999.0  # a 2 x 2 void under the flight (nearest-valid fill)
    grid[5, 5] = -9999.0
    path = tmp_path_factory.mktemp("dem") / "geographic.tif"
    transform = from_origin(west, north, STEP_DEG, STEP_DEG)
    return _write(path, grid, "EPSG:4326", transform, -9999.0), grid


def test_geographic_geotiff_heights_gradients_at_cell_centres(
    geographic_tif: tuple[Path, np.ndarray],
) -> None:
    path, grid = geographic_tif
    surface = GeoTiffTerrain(path=str(path))  # origin: the raster centre = (LON0, LAT0)
    assert surface.frame.origin == pytest.approx((LON0, LAT0))
    surface.read_around(_track())
    cols, rows = _window_cells(surface)
    x, y = surface.cell_centre(cols, rows)
    source = grid[rows, cols]
    valid = source != -9999.0
    # The local frame: east-north metres, matching the ellipsoid's radii near the origin.
    lon = LON0 - STEP_DEG * GEO_SHAPE[1] / 2 + (cols + 0.5) * STEP_DEG
    lat = LAT0 + STEP_DEG * GEO_SHAPE[0] / 2 - (rows + 0.5) * STEP_DEG
    east, north = _radii(LAT0)
    near = np.hypot(x, y) < 600.0
    assert np.max(np.abs(x - (lon - LON0) * _radii(lat)[0])[near]) < 0.05
    assert np.max(np.abs(y - (lat - LAT0) * north)[near]) < 0.05
    # Heights: the spline passes through every valid cell centre's value.
    h, grad, hess = surface.surface.evaluate(x, y)
    assert np.max(np.abs(h - source)[valid]) < 1e-6
    # Gradients: the grid's central differences in metres (the field's wavelengths are 24 and
    # 30 cells: the differences are within 1.2 % of the derivative; the spline closer).
    inner = valid & (cols > cols.min()) & (cols < cols.max()) & (rows > rows.min())
    inner &= rows < rows.max()
    inner &= np.abs(rows - 40.5) > 3
    inner &= np.abs(cols - 47.5) > 3
    d_east = (grid[rows, np.minimum(cols + 1, 99)] - grid[rows, cols - 1]) / (2 * STEP_DEG * east)
    d_north = (grid[rows - 1, cols] - grid[np.minimum(rows + 1, 79), cols]) / (2 * STEP_DEG * north)
    scale = float(np.max(np.abs(grad[inner])))
    assert scale > 0.15  # slopes up to 0.2 (wave) plus the tilt
    assert np.max(np.abs(grad[..., 0] - d_east)[inner]) < 0.02 * scale
    assert np.max(np.abs(grad[..., 1] - d_north)[inner]) < 0.02 * scale
    # Hessian: finite differences of the gradient, anywhere (also across cells).
    px, py = np.random.default_rng(3).uniform(-400, 400, (2, 200))
    e = 1e-3
    _, _, hess = surface.surface.evaluate(px, py)
    fd_x = (surface.gradient(px + e, py) - surface.gradient(px - e, py)) / (2 * e)
    fd_y = (surface.gradient(px, py + e) - surface.gradient(px, py - e)) / (2 * e)
    # Tight: the map's own curvature (b_u H_u + b_v H_v, ~1e-8 here) must be in it.
    assert np.max(np.abs(hess[:, 0, :] - fd_x)) < 1e-9
    assert np.max(np.abs(hess[:, 1, :] - fd_y)) < 1e-9
    assert np.max(np.abs(hess)) > 1e-4


def test_geographic_nodata_cells_take_the_nearest_valid_height(
    geographic_tif: tuple[Path, np.ndarray],
) -> None:
    path, grid = geographic_tif
    surface = GeoTiffTerrain(path=str(path))
    surface.read_around(_track())
    assert surface.filled_cells == 4  # the 2 x 2 void; the other one lies outside the window
    # Cells 39 m apart east-west and 56 m north-south: the nearest valid cell is east or west.
    for row, col, neighbour in ((40, 47, (40, 46)), (41, 48, (41, 49))):
        x, y = surface.cell_centre(col, row)
        assert float(surface.height(x, y)) == pytest.approx(float(grid[neighbour]), abs=1e-6)
    assert np.all(np.isfinite(surface.hessian(*surface.cell_centre(47.5, 40.5))))


def test_geographic_window_covers_the_flight_and_margin_only(
    geographic_tif: tuple[Path, np.ndarray],
) -> None:
    path, _ = geographic_tif
    surface = GeoTiffTerrain(path=str(path), margin_m=50.0)
    track = _track()
    surface.read_around(track)
    w = surface.window
    # Expected: the track's bounding box plus 50 m, in cells of 38.8 m x 55.6 m, plus PAD_CELLS.
    span_x = np.ptp(track[:, 0]) + 100.0
    span_y = np.ptp(track[:, 1]) + 100.0
    assert abs(w.width - (span_x / surface.cell_size_m[0] + 2 * PAD_CELLS + 1)) <= 2
    assert abs(w.height - (span_y / surface.cell_size_m[1] + 2 * PAD_CELLS + 1)) <= 2
    assert w.width < GEO_SHAPE[1] and w.height < GEO_SHAPE[0]


# ---------------------------------------------------------------------------------------------
# UTM zone 33N
# ---------------------------------------------------------------------------------------------

UTM = "EPSG:32633"
E0, N0, CELL = 500_000.0, 5_000_000.0, 30.0


def _utm_field(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(height, gradient) in local metres: tilt plus a 600-m wave."""
    k = 2 * np.pi / 600.0
    h = 250.0 + 0.08 * x - 0.05 * y + 20.0 * np.sin(k * x) * np.cos(k * y)
    gx = 0.08 + 20.0 * k * np.cos(k * x) * np.cos(k * y)
    gy = -0.05 - 20.0 * k * np.sin(k * x) * np.sin(k * y)
    return h, np.stack([gx, gy], axis=-1)


def _utm_tif(path: Path, hole: tuple[slice, slice] | None) -> tuple[Path, np.ndarray]:
    shape = (120, 140)
    west, north = E0 - 70 * CELL, N0 + 60 * CELL
    rows, cols = np.indices(shape)
    grid, _ = _utm_field(west + (cols + 0.5) * CELL - E0, north - (rows + 0.5) * CELL - N0)
    grid[58:61, 70] = np.nan  # a 3-cell void on the flight (nodata = NaN)
    if hole is not None:
        grid[hole] = np.nan
    return _write(path, grid, UTM, from_origin(west, north, CELL, CELL), float("nan")), grid


def test_utm_geotiff_heights_gradients_and_hessian(tmp_path: Path) -> None:
    path, grid = _utm_tif(tmp_path / "utm.tif", None)
    surface = GeoTiffTerrain(path=str(path), origin=[E0, N0], origin_crs="raster")
    assert not surface.frame.geographic
    surface.read_around(_track(heading_deg=-20.0))
    assert surface.filled_cells == 3
    cols, rows = _window_cells(surface)
    x, y = surface.cell_centre(cols, rows)
    assert np.allclose(x, (cols + 0.5) * CELL - 70 * CELL)  # easting minus the origin
    assert np.allclose(y, 60 * CELL - (rows + 0.5) * CELL)
    valid = np.isfinite(grid[rows, cols])
    h, grad, hess = surface.surface.evaluate(x, y)
    assert np.max(np.abs(h - grid[rows, cols])[valid]) < 1e-6
    _, exact = _utm_field(x, y)
    away = valid & (np.hypot(x - 15.0, y - 15.0) > 150.0)  # away from the filled void
    inner = away & (cols > cols.min() + 2) & (cols < cols.max() - 2)
    inner &= (rows > rows.min() + 2) & (rows < rows.max() - 2)
    assert np.max(np.abs(grad - exact)[inner]) < 0.003  # slopes up to 0.29
    px, py = np.random.default_rng(4).uniform(-300, 300, (2, 200))
    e = 1e-3
    _, _, hess = surface.surface.evaluate(px, py)
    fd_x = (surface.gradient(px + e, py) - surface.gradient(px - e, py)) / (2 * e)
    assert np.max(np.abs(hess[:, 0, :] - fd_x)) < 1e-7
    assert np.allclose(hess[:, 0, 1], hess[:, 1, 0])
    # Waypoints from a map: WGS84 lon/lat of a cell centre -> its local metres.
    lon, lat = warp(UTM, "EPSG:4326", [E0 + 123.0], [N0 - 45.0])
    assert np.allclose(surface.lonlat_to_local(lon, lat), ([123.0], [-45.0]), atol=1e-6)


def test_flight_over_a_large_hole_or_off_the_raster_is_refused(tmp_path: Path) -> None:
    path, _ = _utm_tif(tmp_path / "holed.tif", (slice(40, 80), slice(80, 110)))  # 1.2 x 0.9 km
    surface = GeoTiffTerrain(path=str(path), origin=[E0, N0], origin_crs="raster")
    with pytest.raises(ValueError, match=r"max_fill_m=100\.0: the flight crosses a nodata hole"):
        surface.read_around(_track(length_m=1400.0, heading_deg=0.0))
    small = GeoTiffTerrain(path=str(path), origin=[E0, N0], origin_crs="raster")
    small.read_around(_track(length_m=300.0, heading_deg=0.0))  # stays clear of the hole
    assert small.filled_cells > 100  # filled: the hole reaches into the window's margin
    with pytest.raises(ValueError, match=r"origin=\[500000.0, 5000000.0\]: the flight leaves"):
        GeoTiffTerrain(path=str(path), origin=[E0, N0], origin_crs="raster").read_around(
            _track(length_m=5000.0)
        )


def test_slcli_run_over_a_large_hole_exits_2_with_one_line(slcli: Any, tmp_path: Path) -> None:
    path, _ = _utm_tif(tmp_path / "holed.tif", (slice(40, 80), slice(80, 110)))
    args = [
        "run", "scenario=terrain_following_real", "terrain=geotiff",
        f"terrain.surface.path={path}", f"terrain.surface.origin=[{E0},{N0}]",
        "terrain.surface.origin_crs=raster",
        "scenario.trajectory.frame=local", "scenario.trajectory.start=[-700,0,0,0,0]",
        "scenario.trajectory.heading_deg=0", "params.route_m=1400", "sim.progress=false",
    ]  # fmt: skip
    done = slcli(*args)
    assert done.returncode == 2, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, done.stderr
    assert "terrain.surface.max_fill_m=100.0: the flight crosses a nodata hole" in lines[0]


def test_huge_tile_reads_only_the_window_around_the_flight(tmp_path: Path) -> None:
    """A 10 000 x 10 000 tile (1e8 cells; a sparse GeoTIFF: only the flight's blocks written)."""
    size, block = 10_000, 256
    west, north = E0 - size / 2 * CELL, N0 + size / 2 * CELL
    path = tmp_path / "huge.tif"
    with rasterio.open(
        path, "w", driver="GTiff", width=size, height=size, count=1, dtype="float32",
        crs=UTM, transform=from_origin(west, north, CELL, CELL), nodata=-9999.0,
        tiled=True, blockxsize=block, blockysize=block, sparse_ok=True,
    ) as sink:  # fmt: skip
        off = (size // 2 // block - 1) * block
        rows, cols = np.indices((3 * block, 3 * block))
        x = west + (off + cols + 0.5) * CELL - E0
        y = north - (off + rows + 0.5) * CELL - N0
        sink.write(_utm_field(x, y)[0].astype(np.float32), 1, window=Window(off, off, 768, 768))
    assert path.stat().st_size < 5_000_000
    surface = GeoTiffTerrain(path=str(path), origin=[E0, N0], origin_crs="raster")
    assert surface.raster_shape == (size, size)
    track = _track(length_m=400.0)
    surface.read_around(track)
    w = surface.window
    assert w.width * w.height < 40 * 40  # cells read: (400 m + 2 x 100 m) / 30 m + 2 x 8 pad
    h, _ = _utm_field(track[:, 0], track[:, 1])
    assert np.max(np.abs(surface.height(track[:, 0], track[:, 1]) - h)) < 0.05


# ---------------------------------------------------------------------------------------------
# Jacksboro, configs and the scenario
# ---------------------------------------------------------------------------------------------


def test_jacksboro_dem_grid_orientation_and_heights() -> None:
    dem = cbook.get_sample_data("jacksboro_fault_dem.npz")
    elevation = np.asarray(dem["elevation"])
    assert elevation.shape == (344, 403) and (elevation.min(), elevation.max()) == (236, 1076)
    surface = JacksboroTerrain()
    lon0, lat0 = surface.frame.origin
    assert (lon0, lat0) == pytest.approx(((-84.41375 - 84.07792) / 2, (36.73292 + 36.44625) / 2))
    north_x, north_y = surface.cell_centre(200, 0)
    south_x, south_y = surface.cell_centre(200, 343)
    assert north_y > 15_000 > -15_000 > south_y  # row 0 is the north edge, 344 x 93 m apart
    surface.read_around(_track(length_m=600.0))
    assert surface.cell_size_m == pytest.approx((74.4, 92.5), abs=0.3)
    cols, rows = _window_cells(surface)
    x, y = surface.cell_centre(cols, rows)
    assert np.max(np.abs(surface.height(x, y) - elevation[rows, cols])) < 1e-6


def test_configs_refer_only_to_shipped_files_and_resolve_there_first(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pattern = re.compile(r"^\s*path:\s*([^\s#]+)", re.MULTILINE)
    refs = [
        (yaml, m.group(1))
        for yaml in conf_dir().rglob("*.yaml")
        for m in pattern.finditer(yaml.read_text())
    ]
    assert ("terrain/maps/valley.csv" in {ref for _, ref in refs}) and refs
    for yaml, ref in refs:
        resolved = resolve_path(ref)
        assert resolved.is_file() and conf_dir() in resolved.parents, (yaml, ref)
        assert resolved.suffix in (".yaml", ".csv", ".tif"), "package-data: *.yaml, *.csv, *.tif"
    # The config tree first, then the working directory.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "terrain" / "maps").mkdir(parents=True)
    (tmp_path / "terrain" / "maps" / "valley.csv").write_text("0,0\n")
    (tmp_path / "mine.tif").write_text("")
    assert resolve_path("terrain/maps/valley.csv") == conf_dir() / "terrain/maps/valley.csv"
    assert resolve_path("mine.tif").resolve() == tmp_path / "mine.tif"


def test_shipped_geotiff_is_the_jacksboro_grid_through_a_file() -> None:
    """terrain=geotiff's default file: a cut of the Jacksboro DEM; same heights both ways."""
    cfg = compose_config([*QUIET, "scenario=terrain_following_real", "terrain=geotiff"])
    from_file = build_terrain(cfg)
    in_memory = build_terrain(compose_config([*QUIET, "scenario=terrain_following_real"]))
    assert from_file is not None and in_memory is not None
    assert isinstance(from_file.surface, GeoTiffTerrain)
    assert from_file.surface.raster_shape == (36, 34)
    x, y = np.random.default_rng(5).uniform(-200.0, 200.0, (2, 100)) - [[0.0], [200.0]]
    assert np.allclose(from_file.surface.height(x, y), in_memory.surface.height(x, y), atol=1e-6)


def test_lonlat_waypoints_fly_to_their_local_metres() -> None:
    surface = JacksboroTerrain(origin=[-84.27834, 36.57974])
    target_lonlat = (-84.27700, 36.57800)
    reference = TerrainFollowingTrajectory(
        terrain=surface, frame="lonlat", start=(-84.27834, 36.57974, 0.0, 0.0, 0.0),
        moves=[Move("position", 1.0, 30.0, [*target_lonlat, None, None, None, None])],
    )  # fmt: skip
    t = np.array([0.0, 40.0])
    track = reference.horizontal_track(t)
    assert np.allclose(track[0], 0.0, atol=1e-6)
    east, north = _radii(36.579)
    expected = ((target_lonlat[0] + 84.27834) * east, (target_lonlat[1] - 36.57974) * north)
    assert np.allclose(track[1], expected, atol=0.05)  # 120 m east, 193 m south
    surface.read_around(track)
    z = reference.sample(t).position_m[:, 2]
    assert np.allclose(z, surface.height(track[:, 0], track[:, 1]) + 3.0)
    with pytest.raises(ValueError, match=r"scenario.trajectory.frame=lonlat: needs a terrain"):
        TerrainFollowingTrajectory(terrain=FlatTerrain(0.0), frame="lonlat")


def test_real_scenario_config_builds_one_dem_read_under_the_route() -> None:
    cfg = compose_config([*QUIET, "scenario=terrain_following_real"])
    system = assemble(cfg)
    surface = system.terrain.surface
    assert surface is system.trajectory.surface  # one DEM instance, one read
    start = system.initial_position_m
    assert np.allclose(start[:2], 0.0, atol=1e-6)
    assert start[2] == pytest.approx(float(surface.height(0.0, 0.0)) + 3.0)
    assert 900.0 < start[2] < 910.0  # the ridge's flank at 903 m
    end = system.trajectory.horizontal_track(np.array([cfg.scenario.duration_s]))[0]
    assert np.hypot(*end) == pytest.approx(400.0, abs=0.01)
    for speed in (1.0, 4.0):  # the sweep flies the same 400 m at every speed
        swept = compose_config([*QUIET, "+sweep=terrain_real", f"params.speed_mps={speed}"])
        reference = assemble(swept).trajectory
        end = reference.horizontal_track(np.array([swept.scenario.duration_s]))[0]
        assert np.hypot(*end) == pytest.approx(400.0, abs=0.01)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["scenario.trajectory.heading_deg=90", "params.route_m=20000"], "the flight leaves"),
        (["terrain.surface.margin_m=-1"], "terrain.surface.margin_m=-1: must be a finite"),
        (
            ["terrain=geotiff", "terrain.surface.path=nowhere.tif"],
            "terrain.surface.path=nowhere.tif: file not found",
        ),
    ],
)
def test_bad_dem_configs_name_the_key(overrides: list[str], message: str) -> None:
    cfg = compose_config([*QUIET, "scenario=terrain_following_real", *overrides])
    with pytest.raises(ConfigError, match=re.escape(message)):
        build_terrain(cfg)


def test_missing_rasterio_exits_2_naming_the_extra() -> None:
    import subprocess

    code = (
        "import sys; sys.modules['rasterio'] = None\n"
        "from slcli.app.cli import main\n"
        "sys.exit(main(['run', 'scenario=terrain_following_real', 'sim.progress=false']))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, done.stderr
    assert "needs rasterio" in lines[0] and "pip install 'slcli[dem]'" in lines[0]


@pytest.mark.slow
@pytest.mark.parametrize("lookahead", [False, True])
def test_terrain_following_real_scenario(lookahead: bool, tmp_path: Path) -> None:
    cfg = compose_config(
        [*QUIET, "scenario=terrain_following_real",
         f"scenario.trajectory.lookahead.enabled={str(lookahead).lower()}"]
    )  # fmt: skip
    system = assemble(cfg)
    outcome, summary = simulate_and_write(cfg, system, None)
    assert summary["status"] == "ok" and summary["qp_failures"] == 0
    assert summary["clearance_min_load_m"] > cfg.terrain.load_margin_m + 2.0
    assert summary["clearance_min_quad_m"] > cfg.terrain.quad_margin_m + 4.0
    if lookahead:  # flies higher on purpose, never lower than h_AGL by more than the lag
        assert summary["agl_err_rms_m"] > 0.1
    else:
        assert summary["agl_err_rms_m"] < 0.03 and summary["agl_err_max_m"] < 0.2
    log = outcome.log
    figures = plot_terrain_figures(log, tmp_path)
    assert {p.name for p in figures.values()} == {"terrain_profile.png", "terrain_3d.png"}
    for png in figures.values():
        assert_drawn_png(png)
    entity = terrain_mesh_entity(log)
    assert entity is not None
    points = np.array([(p.x, p.y, p.z) for p in entity.triangles[0].points])
    assert len(points) <= 1500
    spacing = np.diff(np.unique(points[:, 0]))  # decimated to the DEM: >= a quarter cell
    assert spacing.min() >= 0.25 * min(system.terrain.surface.cell_size_m) - 1e-9
    assert np.allclose(points[:, 2], system.terrain.surface.height(points[:, 0], points[:, 1]))
    path = log.load_position_m[:, :2]
    assert np.all(points[:, :2].min(axis=0) < path.min(axis=0))  # covers the flight
    assert np.all(points[:, :2].max(axis=0) > path.max(axis=0))
    assert points[:, 2].min() < 888.0 and points[:, 2].max() > 952.0  # the ridge and its foot
