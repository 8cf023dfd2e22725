"""The terrain as a Foxglove scene entity: a triangle-list mesh in the world frame.

``terrain_mesh_entity`` triangulates the terrain over the area the team flew over (a regular grid,
two triangles per cell, vertices coloured by height; at most ``MAX_NODES`` vertices, and over a
DEM no closer than ``CELL_FRACTION`` of its cell); ``terrain_scene_messages`` gives the
``foxglove.SceneUpdate`` payloads of a ``/terrain`` topic that carries it (the same message at the
start and every ``REPEAT_S`` seconds, so a player that seeks finds it without replaying the log).
The MCAP scene (:mod:`slcli.outputs.mcap.scene`) adds the topic for runs with a terrain.
"""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.TriangleListPrimitive_pb2 import TriangleListPrimitive
from numpy.typing import NDArray

from slcli.scenario.terrain.surfaces import terrain_grid
from slcli.sim.runlog import RunLog

TOPIC = "/terrain"
REPEAT_S = 10.0
MAX_NODES = 1500  # grid vertices of the mesh (~100 kB a message)
CELL_FRACTION = 0.25  # DEMs: vertex spacing >= a quarter cell (the bicubic shape between cells)
_LOW_RGBA = np.array([0.35, 0.55, 0.25, 0.85])  # valleys: green
_HIGH_RGBA = np.array([0.62, 0.48, 0.33, 0.85])  # crests: brown


def grid_triangles(ny: int, nx: int) -> NDArray[np.uint32]:
    """Vertex indices (3 per triangle) of two triangles per cell of a row-major ny x nx grid."""
    j, i = np.meshgrid(np.arange(ny - 1), np.arange(nx - 1), indexing="ij")
    a = (j * nx + i).ravel()
    b, c, d = a + 1, a + nx, a + nx + 1
    return np.stack([a, b, d, a, d, c], axis=1).astype(np.uint32).ravel()


def terrain_mesh_entity(log: RunLog, max_nodes: int = MAX_NODES) -> SceneEntity | None:
    """The terrain under the run as a ``SceneEntity`` (id "terrain"), or None without terrain."""
    if log.terrain is None:
        return None
    surface = log.terrain.surface
    points = np.concatenate([log.load_position_m, log.quad_position_m.reshape(-1, 3)])
    finite = points[np.all(np.isfinite(points), axis=1)]
    if finite.size == 0:
        return None
    extent = finite[:, :2].max(axis=0) - finite[:, :2].min(axis=0)
    padded = extent + 2 * np.maximum(10.0, 0.1 * float(extent.max()))  # as terrain_grid pads
    ratio = float(padded.min() / padded.max())  # nodes ~ resolution^2 * ratio
    resolution = max(8, int(np.sqrt(max_nodes / ratio)))
    cell = getattr(surface, "cell_size_m", None)  # a DEM: no vertices finer than it resolves
    if cell is not None:
        spacing = CELL_FRACTION * float(min(cell))
        resolution = max(8, min(resolution, int(np.ceil(float(padded.max()) / spacing)) + 1))
    xs, ys, zs = terrain_grid(surface, finite, pad_m=10.0, resolution=resolution)
    while xs.size > max_nodes and resolution > 8:  # rounding: keep the message small
        resolution -= 1
        xs, ys, zs = terrain_grid(surface, finite, pad_m=10.0, resolution=resolution)
    span = float(np.ptp(zs))
    level = (zs.ravel() - zs.min()) / span if span > 0 else np.zeros(zs.size)
    rgba = _LOW_RGBA + level[:, None] * (_HIGH_RGBA - _LOW_RGBA)
    mesh = TriangleListPrimitive(
        pose=Pose(orientation=Quaternion(w=1.0)),
        points=[
            Point3(x=float(x), y=float(y), z=float(z))
            for x, y, z in zip(xs.ravel(), ys.ravel(), zs.ravel(), strict=True)
        ],
        colors=[Color(r=float(r), g=float(g), b=float(b), a=float(a)) for r, g, b, a in rgba],
        indices=grid_triangles(*xs.shape).tolist(),
    )
    return SceneEntity(frame_id="world", id="terrain", frame_locked=True, triangles=[mesh])


def terrain_scene_messages(
    log: RunLog, times_ns: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.uint8]] | None:
    """(message times, payload rows (M, size)) of the ``/terrain`` topic: one SceneUpdate with
    the mesh at the first of ``times_ns`` and then every ``REPEAT_S``; None without terrain."""
    entity = terrain_mesh_entity(log)
    if entity is None or len(times_ns) == 0:
        return None
    times = np.asarray(times_ns, dtype=np.int64)
    step = int(REPEAT_S * 1e9)
    picks = np.unique(
        np.searchsorted(times, times[0] + step * np.arange(1 + (times[-1] - times[0]) // step))
    )
    picks = picks[picks < times.size]
    payload = np.frombuffer(SceneUpdate(entities=[entity]).SerializeToString(), dtype=np.uint8)
    return times[picks], np.repeat(payload[None, :], picks.size, axis=0)
