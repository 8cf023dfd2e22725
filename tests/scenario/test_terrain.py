"""Issue 7: terrain plugins, the terrain-following reference, clearance rows and the scenario.

Checks: analytic gradients and Hessians against finite differences; the height map reproduces
its grid and is continuous (value and gradient) across cells; bad terrain values give one-line
ConfigErrors naming the key; z_des = h + h_AGL with consistent derivatives (and the look-ahead
envelope never below the terrain); the clearance rows' Jacobian and their effect on the
allocation; a body under the terrain ends the run ``diverged``; on flat ground the scenario is
the plain constant-altitude transport; the hills scenario's AGL error and clearances; the sweep's
heat map.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from omegaconf import OmegaConf

from slcli.analysis.sweep import write_sweep_outputs
from slcli.app.hydra_app import compose_config
from slcli.app.run import simulate_and_write
from slcli.config.build import assemble, build_terrain
from slcli.control.allocation import AllocationGeometry, NullspaceQpAllocator, SlsqpAllocator
from slcli.control.clearance import ClearanceRows
from slcli.errors import ConfigError
from slcli.outputs.figures.terrain import plot_terrain_figures
from slcli.outputs.mcap import read_topic_messages, write_run_mcap
from slcli.outputs.mcap.terrain_scene import terrain_mesh_entity
from slcli.outputs.terrain_track import run_track
from slcli.scenario.terrain.following import TerrainFollowingTrajectory
from slcli.scenario.terrain.surfaces import (
    AnalyticTerrain,
    FlatTerrain,
    HeightMapTerrain,
    TerrainValueError,
)
from slcli.scenario.trajectory import Move, PoseTrajectory
from tests.images import assert_drawn_png

QUIET = ["sim.progress=false", "logging.mcap=false", "logging.figures=false"]
RNG = np.random.default_rng(7)

HILLS = AnalyticTerrain(
    base_height_m=0.4,
    slope=(0.02, -0.01),
    hills=[
        {"center_m": [10.0, 2.0], "height_m": 2.5, "width_m": [4.0, 7.0], "angle_deg": 30.0},
        {"center_m": [-5.0, -3.0], "height_m": -1.0, "width_m": 3.0},
    ],
    waves=[{"amplitude_m": 0.4, "wavelength_m": 13.0, "direction_deg": 60.0, "phase_deg": 20.0}],
    ramps=[{"rise_m": 1.5, "start_m": -2.0, "length_m": 8.0, "direction_deg": -20.0}],
)


def _run(overrides: list[str]) -> tuple[dict[str, Any], Any]:
    return _simulate(compose_config([*QUIET, *overrides]))


def _simulate(cfg: Any) -> tuple[dict[str, Any], Any]:
    """(summary, outcome) of a composed config, no outputs written."""
    outcome, summary = simulate_and_write(cfg, assemble(cfg), None)
    return summary, outcome


def _points(n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    return RNG.uniform(-15.0, 25.0, n), RNG.uniform(-12.0, 12.0, n)


# ---------------------------------------------------------------------------------------------
# Terrain plugins
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "terrain",
    [
        FlatTerrain(1.3),
        HILLS,
        AnalyticTerrain(hills=[{"center_m": [0, 0], "height_m": 3.0, "width_m": [2.0, 5.0]}]),
        AnalyticTerrain(waves=[{"amplitude_m": 1.0, "wavelength_m": 7.0, "direction_deg": 110}]),
        AnalyticTerrain(ramps=[{"rise_m": 2.0, "start_m": -10.0, "length_m": 30.0}]),
        AnalyticTerrain(slope=(0.1, -0.3), base_height_m=-2.0),
    ],
    ids=["flat", "mixed", "hill", "wave", "ramp", "plane"],
)
def test_analytic_gradient_and_hessian_match_finite_differences(terrain: Any) -> None:
    x, y = _points()
    step = 1e-5
    grad = terrain.gradient(x, y)
    hess = terrain.hessian(x, y)
    fd_grad = np.stack(
        [
            (terrain.height(x + step, y) - terrain.height(x - step, y)) / (2 * step),
            (terrain.height(x, y + step) - terrain.height(x, y - step)) / (2 * step),
        ],
        axis=-1,
    )
    fd_hess = np.stack(
        [
            (terrain.gradient(x + step, y) - terrain.gradient(x - step, y)) / (2 * step),
            (terrain.gradient(x, y + step) - terrain.gradient(x, y - step)) / (2 * step),
        ],
        axis=-2,
    )
    np.testing.assert_allclose(grad, fd_grad, atol=1e-7)
    np.testing.assert_allclose(hess, fd_hess, atol=1e-6)
    np.testing.assert_allclose(hess, np.swapaxes(hess, -1, -2), atol=1e-12)  # symmetric


def test_analytic_terrain_values_and_broadcasting() -> None:
    hill = AnalyticTerrain(hills=[{"center_m": [1.0, 2.0], "height_m": 3.0, "width_m": 2.0}])
    assert hill.height(1.0, 2.0) == pytest.approx(3.0)
    assert hill.height(3.0, 2.0) == pytest.approx(3.0 * math.exp(-0.5))  # one sigma away
    ramp = AnalyticTerrain(ramps=[{"rise_m": 2.0, "start_m": 5.0, "length_m": 10.0}])
    np.testing.assert_allclose(ramp.height([0.0, 10.0, 20.0], 0.0), [0.0, 1.0, 2.0], atol=1e-12)
    xs, ys = np.meshgrid(np.linspace(0, 1, 4), np.linspace(0, 1, 3))
    assert HILLS.height(xs, ys).shape == (3, 4)
    assert HILLS.gradient(xs, ys).shape == (3, 4, 2)
    assert HILLS.hessian(xs, 0.0).shape == (3, 4, 2, 2)


def _grid() -> tuple[np.ndarray, tuple[float, float], tuple[float, float]]:
    heights = RNG.uniform(-1.0, 2.0, size=(9, 12))  # rows along y
    return heights, (-3.0, 5.0), (1.5, 2.0)


def test_height_map_reproduces_the_grid_and_is_continuous(tmp_path: Path) -> None:
    heights, origin, spacing = _grid()
    terrain = HeightMapTerrain(heights=heights.tolist(), origin_m=origin, spacing_m=spacing)
    ny, nx = heights.shape
    xs = origin[0] + spacing[0] * np.arange(nx)
    ys = origin[1] + spacing[1] * np.arange(ny)
    gx, gy = np.meshgrid(xs, ys)
    np.testing.assert_allclose(terrain.height(gx, gy), heights, atol=1e-10)
    # Across every interior cell boundary: value and gradient continuous (C2 spline).
    eps = 1e-7
    y_mid = ys[:-1] + 0.37 * spacing[1]
    for x_edge in xs[1:-1]:
        for f in (terrain.height, terrain.gradient):
            left, right = f(x_edge - eps, y_mid), f(x_edge + eps, y_mid)
            np.testing.assert_allclose(left, right, atol=1e-5)
    x_mid = xs[:-1] + 0.61 * spacing[0]
    for y_edge in ys[1:-1]:
        for f in (terrain.height, terrain.gradient):
            np.testing.assert_allclose(f(x_mid, y_edge - eps), f(x_mid, y_edge + eps), atol=1e-5)
    # gradient and Hessian are the derivatives of the interpolant
    x, y = RNG.uniform(xs[0], xs[-1], 50), RNG.uniform(ys[0], ys[-1], 50)
    h = 1e-5
    fd = (terrain.height(x + h, y) - terrain.height(x - h, y)) / (2 * h)
    np.testing.assert_allclose(terrain.gradient(x, y)[:, 0], fd, atol=1e-6)
    fd = (terrain.gradient(x, y + h)[:, 1] - terrain.gradient(x, y - h)[:, 1]) / (2 * h)
    np.testing.assert_allclose(terrain.hessian(x, y)[:, 1, 1], fd, atol=1e-5)
    # outside the grid the edge is extended (clamped), with no slope across the edge
    assert terrain.height(xs[0] - 10.0, ys[3]) == pytest.approx(float(terrain.height(xs[0], ys[3])))
    assert terrain.gradient(xs[-1] + 5.0, y_mid[2])[0] == 0.0
    # the same grid from .npy and .csv files
    np.save(tmp_path / "grid.npy", heights)
    np.savetxt(tmp_path / "grid.csv", heights, delimiter=",", header="test grid")
    for name in ("grid.npy", "grid.csv"):
        loaded = HeightMapTerrain(path=str(tmp_path / name), origin_m=origin, spacing_m=spacing)
        np.testing.assert_allclose(loaded.height(x, y), terrain.height(x, y), atol=1e-9)


def test_shipped_height_map_config_loads() -> None:
    setup = build_terrain(compose_config(["terrain=heightmap", "scenario=terrain_following"]))
    assert setup is not None and isinstance(setup.surface, HeightMapTerrain)
    assert setup.surface.grid.shape == (11, 37)
    assert abs(float(setup.surface.height(0.0, 0.0))) < 1e-2


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            ["terrain=heightmap", "terrain.surface.spacing_m=[0.0,4.0]"],
            "terrain.surface.spacing_m=",
        ),
        (["terrain=heightmap", "terrain.surface.spacing_m=-1"], "entries must be > 0"),
        (["terrain=heightmap", "terrain.surface.origin_m=[1.0]"], "terrain.surface.origin_m="),
        (["terrain=heightmap", "terrain.surface.path=nowhere.npy"], "terrain.surface.path="),
        (["terrain=heightmap", "terrain.surface.path=grid.txt"], "allowed file types"),
        (
            ["terrain=rolling_hills", "terrain.surface.hills.0.width_m=[0.0,3.0]"],
            "terrain.surface.hills[0].width_m=",
        ),
        (
            ["terrain=rolling_hills", "terrain.surface.waves.0.wavelength_m=0"],
            "terrain.surface.waves[0].wavelength_m=",
        ),
        (["terrain=flat", "terrain.quad_margin_m=-1"], "terrain.quad_margin_m=-1"),
        (
            ["scenario=terrain_following", "scenario.trajectory.height_agl_m=0.2"],
            "scenario.trajectory.height_agl_m=0.2",
        ),
        (
            ["scenario=terrain_following", "scenario.initial_position_m=[0.0,0.0,1.0]"],
            "scenario.initial_position_m=",
        ),
        (
            ["scenario=terrain_following", "scenario.trajectory.moves=[{target:[1,0,5,0,0,0]}]"],
            "target[2]=5",
        ),
    ],
)
def test_bad_terrain_values_name_the_key(overrides: list[str], message: str) -> None:
    with pytest.raises(ConfigError) as error:
        assemble(compose_config(overrides))
    text = str(error.value)
    assert message in text and "\n" not in text


def test_height_map_grid_validation(tmp_path: Path) -> None:
    bad = np.ones((6, 6))
    bad[2, 3] = np.nan
    cases: list[tuple[dict[str, Any], str]] = [
        ({"heights": bad.tolist()}, "non-finite"),
        ({"heights": [[1.0, 2.0, 3.0]] * 3}, "at least 4 x 4"),
        ({"heights": [1.0, 2.0, 3.0, 4.0]}, "2-D grid"),
        ({"heights": np.ones((5, 5)).tolist(), "spacing_m": [1.0, math.inf]}, "finite"),
        ({}, "exactly one of path or heights"),
    ]
    for kwargs, text in cases:
        with pytest.raises(TerrainValueError, match=text):
            HeightMapTerrain(**kwargs)
    (tmp_path / "ragged.csv").write_text("1,2,3\n4,5\n")
    with pytest.raises(TerrainValueError, match="cannot read"):
        HeightMapTerrain(path=str(tmp_path / "ragged.csv"))


# ---------------------------------------------------------------------------------------------
# Terrain-following reference
# ---------------------------------------------------------------------------------------------


def _reference(**kwargs: Any) -> TerrainFollowingTrajectory:
    base: dict[str, Any] = {
        "terrain": HILLS,
        "height_agl_m": 2.5,
        "start": (-8.0, 1.0, 0.0, 0.0, 15.0),
        "speed_mps": 2.5,
        "heading_deg": 20.0,
        "speed_start_s": 0.5,
        "speed_ramp_s": 4.0,
        "moves": [{"kind": "position", "start_time_s": 6.0, "duration_s": 5.0,
                   "target": [None, 6.0, None, 0.0, 0.0, None]}],
    }  # fmt: skip
    base.update(kwargs)
    return TerrainFollowingTrajectory(**base)


def _vertical_finite_differences(trajectory: Any, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of the reference's z and z-velocity (to check z_dot, z_ddot)."""
    h = 1e-4
    above, below = trajectory.sample(t + h), trajectory.sample(t - h)
    fd_v = (above.position_m[:, 2] - below.position_m[:, 2]) / (2 * h)
    fd_a = (above.velocity_mps[:, 2] - below.velocity_mps[:, 2]) / (2 * h)
    return fd_v, fd_a


def _horizontal_pose(z_m: float, extra_moves: list[Move] | None = None) -> PoseTrajectory:
    """The horizontal motion of ``_reference()`` as a plain eq. 35 PoseTrajectory at height z."""
    heading = math.radians(20)
    speed_up = Move(
        "velocity", 0.5, 4.0, [2.5 * math.cos(heading), 2.5 * math.sin(heading), None, 0, 0, 0]
    )
    return PoseTrajectory(
        start=(-8.0, 1.0, z_m, 0.0, 0.0, 15.0), moves=[*(extra_moves or []), speed_up]
    )


def test_reference_height_follows_terrain_with_consistent_derivatives() -> None:
    trajectory = _reference()
    t = np.linspace(0.0, 14.0, 701)
    ref = trajectory.sample(t)
    x, y = ref.position_m[:, 0], ref.position_m[:, 1]
    np.testing.assert_allclose(ref.position_m[:, 2], HILLS.height(x, y) + 2.5, atol=1e-12)
    fd_v, fd_a = _vertical_finite_differences(trajectory, t)
    np.testing.assert_allclose(ref.velocity_mps[:, 2], fd_v, atol=1e-6)
    np.testing.assert_allclose(ref.acceleration_mps2[:, 2], fd_a, atol=1e-5)
    assert np.ptp(ref.position_m[:, 2]) > 1.0  # the check above is not trivial
    # The horizontal channels are the eq. 35 PoseTrajectory's.
    sideways = Move("position", 6.0, 5.0, [None, 6.0, None, 0.0, 0.0, None])
    expected = _horizontal_pose(0.0, [sideways]).sample(t)
    np.testing.assert_allclose(ref.position_m[:, :2], expected.position_m[:, :2], atol=1e-12)
    np.testing.assert_allclose(ref.euler_rad, expected.euler_rad, atol=1e-12)


def test_reference_on_flat_ground_is_a_constant_altitude_pose_trajectory() -> None:
    t = np.linspace(0.0, 30.0, 301)
    for terrain in (None, FlatTerrain(0.0)):
        ref = _reference(terrain=terrain, moves=[]).sample(t)
        pose = _horizontal_pose(2.5).sample(t)
        for field in ("position_m", "velocity_mps", "acceleration_mps2", "euler_rad"):
            np.testing.assert_array_equal(getattr(ref, field), getattr(pose, field))


def test_lookahead_envelope_stays_above_the_terrain_and_is_smooth() -> None:
    lookahead = {"enabled": True, "lookahead_s": 2.0, "smoothing_s": 1.0, "grid_dt_s": 0.01}
    trajectory = _reference(lookahead=lookahead)
    t = np.linspace(0.0, 14.0, 2801)
    ref = trajectory.sample(t)
    ground = trajectory.ground_profile(t)
    agl = ref.position_m[:, 2] - ground
    assert agl.min() >= 2.5 - 1e-3  # S(t) >= g(t): never below terrain + h_AGL
    assert agl.max() > 2.5 + 0.2  # and it does lift the load before the hills
    fd_v, fd_a = _vertical_finite_differences(trajectory, t)
    np.testing.assert_allclose(ref.velocity_mps[:, 2], fd_v, atol=1e-5)
    np.testing.assert_allclose(ref.acceleration_mps2[:, 2], fd_a, atol=1e-3)
    # sampling a sub-range gives the same values (deterministic grid alignment)
    part = trajectory.sample(t[1000:1100])
    np.testing.assert_allclose(part.position_m, ref.position_m[1000:1100], atol=1e-9)
    # rough ground (3-m bumps at 2.5 m/s): the envelope removes most of the vertical acceleration
    rough = AnalyticTerrain(waves=[{"amplitude_m": 0.3, "wavelength_m": 3.0, "direction_deg": 20}])
    plain = _reference(terrain=rough, moves=[]).sample(t)
    smooth = _reference(terrain=rough, moves=[], lookahead=lookahead).sample(t)
    late = t > 6.0  # at full speed
    peak_plain = np.abs(plain.acceleration_mps2[late, 2]).max()
    assert peak_plain > 5.0
    assert np.abs(smooth.acceleration_mps2[late, 2]).max() < 0.1 * peak_plain
    # flat terrain: the envelope is the flat ground
    flat = _reference(terrain=FlatTerrain(0.7), lookahead=lookahead).sample(t)
    np.testing.assert_allclose(flat.position_m[:, 2], 3.2, atol=1e-9)
    np.testing.assert_allclose(flat.acceleration_mps2[:, 2], 0.0, atol=1e-7)


# ---------------------------------------------------------------------------------------------
# Clearance rows in the allocation
# ---------------------------------------------------------------------------------------------

RHO = np.array([[0.4, 0.2, 0.1], [0.4, -0.2, 0.1], [-0.4, 0.0, 0.1]])


def _geometry(extra_rows: int) -> AllocationGeometry:
    return AllocationGeometry(RHO, np.full(3, 3.0), 100.0, extra_rows)


def _rotation(yaw_deg: float, roll_deg: float) -> np.ndarray:
    from slcli.model.rotation import euler_to_matrix

    return np.asarray(euler_to_matrix(math.radians(roll_deg), 0.0, math.radians(yaw_deg)))


def test_clearance_rows_jacobian_matches_finite_differences() -> None:
    geometry = _geometry(3)
    rows = ClearanceRows(HILLS, np.array([8.0, 1.0, 4.0]), _rotation(35.0, 8.0), 1.0, 0.01, 3)
    forces = np.array([0.4, 0.3, 1.1, 0.2, -0.5, 0.9, -0.6, 0.1, 2.0])
    offsets = np.array([[0.01, 0.0, -0.02], [0.0, 0.02, 0.0], [-0.01, -0.01, 0.01]])
    values, jacobian = np.zeros(3), np.zeros((3, 9))
    rows.evaluate(forces, offsets, geometry, values, jacobian)
    world, _, _ = rows.positions(forces, offsets, geometry)
    np.testing.assert_allclose(values, 1.0 - (world[:, 2] - HILLS.height(world[:, 0], world[:, 1])))
    step = 1e-6
    fd = np.zeros_like(jacobian)
    for k in range(9):
        up, down = forces.copy(), forces.copy()
        up[k] += step
        down[k] -= step
        v_up, v_down, scratch = np.zeros(3), np.zeros(3), np.zeros((3, 9))
        rows.evaluate(up, offsets, geometry, v_up, scratch)
        rows.evaluate(down, offsets, geometry, v_down, scratch)
        fd[:, k] = (v_up - v_down) / (2 * step)
    np.testing.assert_allclose(jacobian, fd, atol=1e-6)


def test_clearance_rows_bind_and_hold_the_margin_in_the_allocation() -> None:
    """A steep slope under the team: without the rows one quadrotor flies lower than the margin;
    with them it is kept at the margin and the binding is reported."""
    wrench = np.array([0.0, 0.0, 0.4 * 9.81, 0.0, 0.0, 0.0])
    offsets = np.zeros((3, 3))
    slope = AnalyticTerrain(slope=(0.6, 0.0))
    load_position, rotation = np.array([0.0, 0.0, 0.0]), np.eye(3)

    def clearances(forces_body: np.ndarray, rows: ClearanceRows) -> np.ndarray:
        world, _, _ = rows.positions(forces_body.ravel(), offsets, _geometry(3))
        return np.asarray(world[:, 2] - slope.height(world[:, 0], world[:, 1]))

    plain = NullspaceQpAllocator()
    plain.reset(_geometry(0))
    free = plain.allocate(wrench, offsets)
    probe = ClearanceRows(slope, load_position, rotation, 0.0, 0.01, 3)
    lowest = float(clearances(free.forces_body_N, probe).min())
    margin = lowest + 0.15
    rows = ClearanceRows(slope, load_position, rotation, margin, 0.01, 3)
    constrained = NullspaceQpAllocator()
    constrained.reset(_geometry(3))
    result = constrained.allocate(wrench, offsets, rows)
    assert not result.failed
    assert clearances(result.forces_body_N, rows).min() >= margin - 1e-6
    assert result.extra_active == 2 and free.extra_active == 0  # the two uphill quadrotors
    np.testing.assert_allclose(_geometry(0).g @ result.forces_body_N.ravel(), wrench, atol=1e-12)
    reference = SlsqpAllocator()  # exact constraints: the same optimum
    reference.reset(_geometry(3))
    np.testing.assert_allclose(
        reference.allocate(wrench, offsets, rows).forces_body_N, result.forces_body_N, atol=1e-6
    )
    # a margin the separation constraint cannot allow: reported infeasible, not crashed
    too_high = ClearanceRows(slope, load_position, rotation, lowest + 0.3, 0.01, 3)
    failing = NullspaceQpAllocator()
    failing.reset(_geometry(3))
    assert failing.allocate(wrench, offsets, too_high).failed
    # Extra rows configured but no clearance given: the same allocation as without them.
    idle = NullspaceQpAllocator()
    idle.reset(_geometry(3))
    np.testing.assert_allclose(
        idle.allocate(wrench, offsets).forces_body_N, free.forces_body_N, atol=1e-9
    )


# ---------------------------------------------------------------------------------------------
# Runs
# ---------------------------------------------------------------------------------------------

TIMING_KEYS = (
    "wall_time_s",
    "realtime_factor",
    "qp_solve_time_median_us",
    "control_time_median_us",
    "config_hash",
)


def _comparable(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS and k != "scenario"}


def test_flat_terrain_reduces_to_constant_altitude_transport() -> None:
    """terrain_following over no terrain / flat ground = a PoseTrajectory doing the same
    horizontal motion at constant z (same summary metrics)."""
    common = ["scenario=terrain_following", "scenario.duration_s=12"]
    pose_cfg = compose_config([*QUIET, *common, "terrain=none"])
    OmegaConf.update(pose_cfg, "scenario.initial_position_m", [0.0, 0.0, 3.0], merge=False)
    OmegaConf.update(
        pose_cfg,
        "scenario.trajectory",
        {
            "_target_": "slcli.scenario.trajectory.PoseTrajectory",
            "start": [0.0, 0.0, 3.0, 0.0, 0.0, 0.0],
            "moves": [{"kind": "velocity", "start_time_s": 1.0, "duration_s": 6.0,
                       "target": [2.0, 0.0, None, 0.0, 0.0, 0.0]}],
        },
        merge=False,
    )  # fmt: skip
    pose, pose_outcome = _simulate(pose_cfg)
    none, _ = _run([*common, "terrain=none"])
    flat, flat_outcome = _run([*common, "terrain=flat"])
    assert pose["status"] == none["status"] == flat["status"] == "ok"
    assert _comparable(none) == _comparable(pose)  # no terrain: bit for bit
    for key, value in _comparable(pose).items():  # flat: inactive clearance rows only
        if isinstance(value, float | list):
            np.testing.assert_allclose(flat[key], value, rtol=1e-6, atol=1e-8, err_msg=key)
        else:
            assert flat[key] == value, key
    assert flat["clearance_binding_periods"] == 0
    assert flat["agl_err_max_m"] < 0.05 and flat["clearance_min_load_m"] > 2.5
    assert flat_outcome.log.terrain is not None and pose_outcome.log.terrain is None


def test_terrain_keys_for_a_run_without_terrain() -> None:
    summary, _ = _run(["scenario=hover", "scenario.duration_s=2"])
    assert summary["clearance_min_load_m"] == pytest.approx(0.9, abs=1e-6)  # 1 m - half height
    assert summary["clearance_min_quad_m"] > 3.5
    assert summary["agl_err_max_m"] < 1e-6
    assert summary["clearance_binding_periods"] == 0


def test_body_below_the_terrain_ends_the_run_diverged() -> None:
    summary, outcome = _run(
        ["scenario=hover", "scenario.duration_s=2", "terrain=flat", "terrain.surface.height_m=0.95"]
    )
    assert summary["status"] == "diverged"
    assert "load below the terrain" in summary["status_reason"]
    assert summary["clearance_min_load_m"] < 0
    assert outcome.sim_time_s < 0.1


@pytest.fixture(scope="module")
def hills_run() -> tuple[dict[str, Any], Any]:
    return _run(["scenario=terrain_following"])


def test_hills_scenario_tracks_the_terrain(
    hills_run: tuple[dict[str, Any], Any], tmp_path: Path
) -> None:
    """The 70-s rolling-hills scenario: AGL error, clearances, no QP failures, figures."""
    summary, outcome = hills_run
    report = {k: summary[k] for k in summary if k.startswith(("agl_", "clearance_", "qp_f"))}
    print("terrain_following:", json.dumps(report))
    assert summary["status"] == "ok", summary["status_reason"]
    assert summary["sim_time_s"] >= 60.0
    assert summary["qp_failures"] == 0
    assert summary["agl_err_rms_m"] < 0.03
    assert summary["agl_err_max_m"] < 0.1
    assert summary["clearance_min_load_m"] > 0.3  # load margin
    assert summary["clearance_min_quad_m"] > 1.0  # quadrotor margin
    track = run_track(outcome.log)
    assert np.ptp(track.ground_load_m) > 3.0  # the load did go over hills
    written = plot_terrain_figures(outcome.log, tmp_path)
    assert sorted(written) == ["terrain_3d", "terrain_profile"]
    for png in written.values():
        assert_drawn_png(png)


def test_terrain_mesh_in_the_mcap_scene(
    hills_run: tuple[dict[str, Any], Any], tmp_path: Path
) -> None:
    """Foxglove: the terrain as a triangle-list entity on /terrain (only for terrain runs)."""
    _, outcome = hills_run
    entity = terrain_mesh_entity(outcome.log)
    assert entity is not None and entity.id == "terrain" and entity.frame_id == "world"
    mesh = entity.triangles[0]
    assert 500 <= len(mesh.points) <= 1500 and len(mesh.colors) == len(mesh.points)
    indices = np.asarray(mesh.indices)
    assert indices.size % 3 == 0 and indices.max() == len(mesh.points) - 1
    z = np.array([p.z for p in mesh.points])
    xy = np.array([[p.x, p.y] for p in mesh.points])
    np.testing.assert_allclose(z, outcome.log.terrain.surface.height(xy[:, 0], xy[:, 1]))
    path = tmp_path / "log.mcap"
    write_run_mcap(path, outcome.log, config_yaml="{}", run_metadata={}, scene_rate_hz=10.0)
    messages = read_topic_messages(path, "/terrain")
    assert len(messages) == 8  # at 0 s and every 10 s of the 70-s run
    assert messages[0][0] == 0 and messages[0][1].entities[0].id == "terrain"
    _, flat_outcome = _run(["scenario=hover", "scenario.duration_s=1"])
    assert terrain_mesh_entity(flat_outcome.log) is None


def test_clearance_rows_bind_in_a_run_and_are_counted() -> None:
    """A cross slope of 0.3: the uphill quadrotor is held at a 5.85-m margin by shifting the
    team downhill (every period binds); with the default 1-m margin nothing binds."""
    summaries = {}
    for margin in (1.0, 5.85):
        cfg = compose_config(
            [*QUIET, "scenario=terrain_following", "scenario.duration_s=10",
             f"terrain.quad_margin_m={margin}"]
        )  # fmt: skip
        OmegaConf.update(
            cfg,
            "terrain.surface",
            {"_target_": "slcli.scenario.terrain.surfaces.AnalyticTerrain", "slope": [0.0, 0.3]},
            merge=False,
        )
        summaries[margin] = _simulate(cfg)[0]
    low, high = summaries[1.0], summaries[5.85]
    assert low["status"] == high["status"] == "ok"
    assert low["clearance_binding_periods"] == 0 and low["clearance_min_quad_m"] < 5.8
    assert high["clearance_binding_periods"] == high["qp_solves"]
    assert high["clearance_min_quad_m"] > 5.8  # the margin, less what the hold period costs
    assert high["qp_failures"] == 0


def test_terrain_sweep_config_and_heat_map(tmp_path: Path) -> None:
    cfg = compose_config(["+sweep=terrain", "params.speed_mps=3", "params.hill_height_m=4"])
    assert cfg.scenario.trajectory.speed_mps == 3
    assert cfg.terrain.surface.waves[0].amplitude_m == pytest.approx(2.0)
    plots = OmegaConf.to_container(cfg.sweep_plots, resolve=True)
    assert isinstance(plots, list) and plots[0]["metric"] == "agl_err_rms_m"
    for job, (speed, height) in enumerate([(1.0, 0.0), (1.0, 2.0), (3.0, 0.0), (3.0, 2.0)]):
        job_dir = tmp_path / str(job)
        (job_dir / ".hydra").mkdir(parents=True)
        (job_dir / ".hydra" / "overrides.yaml").write_text(
            f"- params.speed_mps={speed}\n- params.hill_height_m={height}\n"
        )
        metrics = {"status": "ok", "status_reason": "", "agl_err_rms_m": 0.001 * speed * height}
        metrics |= {"agl_err_max_m": 0.003 * speed * height, "clearance_min_quad_m": 5.0}
        (job_dir / "summary.json").write_text(json.dumps(metrics))
    table = write_sweep_outputs(tmp_path, plots)
    assert len(table) == 4 and {"params.speed_mps", "params.hill_height_m"} <= set(table)
    for spec in plots:
        assert_drawn_png(tmp_path / f"{spec['name']}.png")
    assert (tmp_path / "sweep_summary.csv").exists()
