"""Terrain seen along a run: ground, AGL and clearances per log sample, and the summary
keys ``agl_err_rms_m``, ``agl_err_max_m``, ``clearance_min_load_m``, ``clearance_min_quad_m``,
``clearance_binding_periods``. A run without terrain is measured against flat ground at z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from slcli.model.frames import box_corners
from slcli.scenario.terrain.surfaces import FlatTerrain, Terrain
from slcli.sim.runlog import RunLog
from slcli.sim.terrain_guard import TerrainSetup

FloatArray = NDArray[np.float64]


def load_clearance(
    position_m: FloatArray, quaternion_wxyz: FloatArray, size_m: FloatArray, surface: Terrain
) -> FloatArray:
    """Per sample (N,): min over the 8 box corners of corner z - h(corner x, y)."""
    corners = box_corners(position_m, quaternion_wxyz, size_m)  # (N, 8, 3)
    gap = corners[..., 2] - surface.height(corners[..., 0], corners[..., 1])
    return np.asarray(gap.min(axis=1), dtype=float)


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


def run_track(log: RunLog) -> TerrainTrack:
    """The run's TerrainTrack; flat ground at z = 0 for a log that has none."""
    return terrain_track(log, log.terrain, log.height_agl_m, log.clearance_binding)


def terrain_metrics(log: RunLog) -> dict[str, Any]:
    """The terrain summary keys (present for every run; flat ground at z = 0 without terrain)."""
    track = run_track(log)
    agl_error = track.agl_m - track.target_agl_m
    return {
        "agl_err_rms_m": float(np.sqrt(np.mean(agl_error**2))) if agl_error.size else 0.0,
        "agl_err_max_m": float(np.max(np.abs(agl_error))) if agl_error.size else 0.0,
        "clearance_min_load_m": float(track.clearance_load_m.min()),
        "clearance_min_quad_m": float(track.clearance_quads_m.min()),
        "clearance_binding_periods": int(np.count_nonzero(track.clearance_binding)),
    }
