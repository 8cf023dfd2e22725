"""What an animation of a run needs, read back from its log.mcap alone (``slcli render``).

The poses come from the full-rate channels (``/load``, ``/quadrotors``); the geometry from the
first frame of the Foxglove scene: the load box and its attachment points (entity ``load``), the
rotor arm (entity ``quad_0``), the quadrotor end of each cable (the cable line's second point
seen from its quadrotor's pose). A cable that was released or broke is transparent in the scene
from the frame of its fault on; the sample where its tension fell to zero for good before that
frame gives the exact time. A vehicle that left the team has a red trail (``LOST_TRAIL_LINE``).
The terrain is the ``/terrain`` mesh, where the run had one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slcli.model.rotation import quaternions_to_matrices
from slcli.outputs.mcap.container import read_messages, read_metadata, read_topic_schemas
from slcli.outputs.mcap.scene import LOST_TRAIL_LINE
from slcli.outputs.mcap.tables import channel_table
from slcli.outputs.mcap.terrain_scene import TOPIC as TERRAIN_TOPIC

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TerrainMesh:
    vertices_m: FloatArray  # (V, 3) world
    rgba: FloatArray  # (V, 4)
    triangles: NDArray[np.intp]  # (T, 3) vertex indices


@dataclass(frozen=True)
class Replay:
    """The run as the animation draws it: log samples (N) of n quadrotors, and the geometry."""

    scenario: str
    status: str
    status_reason: str
    t_s: FloatArray  # (N,)
    load_position_m: FloatArray  # (N, 3)
    load_quaternion_wxyz: FloatArray  # (N, 4)
    desired_position_m: FloatArray  # (N, 3)
    position_error_m: FloatArray  # (N,) norm of desired - actual
    min_separation_m: FloatArray  # (N,)
    quad_position_m: FloatArray  # (N, n, 3)
    quad_quaternion_wxyz: FloatArray  # (N, n, 4)
    cable_tension_N: FloatArray  # (N, n)
    load_size_m: FloatArray  # (3,)
    load_attachment_m: FloatArray  # (n, 3) load body frame
    quad_attachment_m: FloatArray  # (n, 3) quadrotor body frame
    rotor_arm_m: float
    cable_gone_s: FloatArray  # (n,) time the cable was released or broke (inf: never)
    lost: NDArray[np.bool_]  # (n,) vehicles that left the team
    terrain: TerrainMesh | None

    @property
    def n_quadrotors(self) -> int:
        return int(self.load_attachment_m.shape[0])


def _vector(message: Any) -> list[float]:
    return [message.x, message.y, message.z]


def _rgba(color: Any) -> tuple[float, float, float, float]:
    return (color.r, color.g, color.b, color.a)


def _stack(table: dict[str, FloatArray], pattern: str, labels: str) -> FloatArray:
    return np.stack([table[pattern.format(label)] for label in labels], axis=-1)


def _quads(table: dict[str, FloatArray], n: int, field: str, labels: str) -> FloatArray:
    return np.stack([_stack(table, f"quadrotors[{i}].{field}", labels) for i in range(n)], axis=1)


def _cable_gone_s(
    t_s: FloatArray, tension_N: FloatArray, frame_samples: NDArray[np.intp], alpha: FloatArray
) -> FloatArray:
    """(n,) the time each cable went (inf: never): the scene frame where it turned transparent,
    moved back to the first sample since the previous frame from which its tension stayed 0."""
    gone = np.full(tension_N.shape[1], np.inf)
    for i in range(tension_N.shape[1]):
        transparent = np.flatnonzero(alpha[:, i] == 0.0)
        if transparent.size == 0:
            continue
        frame = int(transparent[0])
        last = int(frame_samples[frame])
        first = int(frame_samples[frame - 1]) + 1 if frame > 0 else 0
        slack = tension_N[first : last + 1, i][::-1] == 0.0
        trailing = int(np.argmin(slack)) if not slack.all() else slack.size
        gone[i] = t_s[last - max(trailing, 1) + 1]
    return gone


def _terrain(messages: list[tuple[int, Any]]) -> TerrainMesh | None:
    if not messages or not messages[0][1].entities:
        return None
    mesh = messages[0][1].entities[0].triangles[0]
    return TerrainMesh(
        vertices_m=np.array([_vector(p) for p in mesh.points], dtype=np.float64).reshape(-1, 3),
        rgba=np.array([[c.r, c.g, c.b, c.a] for c in mesh.colors]).reshape(-1, 4),
        triangles=np.asarray(mesh.indices, dtype=np.intp).reshape(-1, 3),
    )


def read_replay(path: Path) -> Replay:
    """The :class:`Replay` of the log at ``path``, in one pass over the file."""
    topics = ["/load", "/quadrotors", "/separation", "/scene"]
    if TERRAIN_TOPIC in read_topic_schemas(path):
        topics.append(TERRAIN_TOPIC)
    messages = read_messages(path, topics)
    run = read_metadata(path).get("run", {})
    load = channel_table(messages["/load"])
    quads = channel_table(messages["/quadrotors"])
    separation = channel_table(messages["/separation"])
    t_s = load["timestamp_s"]
    scene = messages["/scene"]
    entities = {entity.id: entity for entity in scene[0][1].entities}
    n = sum(1 for key in entities if key.startswith("cable_"))
    quad_p = _quads(quads, n, "position_{}_m", "xyz")
    quad_q = _quads(quads, n, "quaternion_{}", "wxyz")
    tension = np.stack([quads[f"quadrotors[{i}].cable_tension_N"] for i in range(n)], axis=1)

    sample_ns = np.array([ns for ns, _ in messages["/quadrotors"]], dtype=np.int64)
    frame_samples = np.searchsorted(sample_ns, [ns for ns, _ in scene]).astype(np.intp)
    alpha = np.array(
        [[update.entities[k].lines[0].color.a for k in range(1 + n, 1 + 2 * n)]
         for _, update in scene]
    )  # fmt: skip
    # the quadrotor end of each cable in its quadrotor's frame, from the first frame it shows
    ends = np.array([_vector(entities[f"cable_{i}"].lines[0].points[1]) for i in range(n)])
    first = frame_samples[0]
    rotations = quaternions_to_matrices(quad_q[first])  # (n, 3, 3) body -> world
    quad_attachment = np.einsum("nji,nj->ni", rotations, ends - quad_p[first])
    quad_attachment[alpha[0] == 0.0] = 0.0
    load_entity = entities["load"]
    lost = np.array(
        [_rgba(entities[f"trail_quad_{i}"].lines[0].color) == _rgba(LOST_TRAIL_LINE.color)
         for i in range(n)]
    )  # fmt: skip
    return Replay(
        scenario=run.get("scenario", ""),
        status=run.get("status", ""),
        status_reason=run.get("status_reason", ""),
        t_s=t_s,
        load_position_m=_stack(load, "position_{}_m", "xyz"),
        load_quaternion_wxyz=_stack(load, "quaternion_{}", "wxyz"),
        desired_position_m=_stack(load, "desired_position_{}_m", "xyz"),
        position_error_m=np.linalg.norm(_stack(load, "position_error_{}_m", "xyz"), axis=1),
        min_separation_m=separation["min_distance_m"],
        quad_position_m=quad_p,
        quad_quaternion_wxyz=quad_q,
        cable_tension_N=tension,
        load_size_m=np.array(_vector(load_entity.cubes[0].size)),
        load_attachment_m=np.array([_vector(s.pose.position) for s in load_entity.spheres]),
        quad_attachment_m=quad_attachment,
        rotor_arm_m=0.5 * float(entities["quad_0"].cubes[1].size.x),
        cable_gone_s=_cable_gone_s(t_s, tension, frame_samples, alpha),
        lost=lost,
        terrain=_terrain(messages.get(TERRAIN_TOPIC, [])),
    )
