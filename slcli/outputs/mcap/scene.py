"""The 3D scene of a run for Foxglove: ``/scene`` (``foxglove.SceneUpdate``) and ``/tf``
(``foxglove.FrameTransforms``: world -> load, world -> quad_i), at ``scene_rate_hz`` (decimated
log samples), plus ``/terrain`` (:mod:`slcli.outputs.mcap.terrain_scene`) for runs with a terrain.

The entities: the load box with its attachment points and each quadrotor (hub, arms, rotor
discs) locked to their frames; in the world frame the cables (grey when slack, yellow to red with
tension) and the path trails of the last ``TRAIL_S`` seconds. The constant parts are foxglove
protobuf objects serialized once; the moving parts (cable ends and colours, trails, transforms)
are :class:`~slcli.outputs.mcap.encoder.FixedLayout` slots filled for all frames at once.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.message import Message as ProtoMessage
from google.protobuf.timestamp_pb2 import Timestamp
from mcap_protobuf.schema import build_file_descriptor_set
from numpy.lib.stride_tricks import as_strided
from numpy.typing import ArrayLike, NDArray

from slcli.model.frames import cable_ends
from slcli.outputs.mcap.channels import Channel
from slcli.outputs.mcap.encoder import (
    LEN,
    Block,
    Encoded,
    FixedLayout,
    Piece,
    Slot,
    double_field,
    nested_field,
    tag,
    varint,
)
from slcli.outputs.mcap.terrain_scene import TOPIC as TERRAIN_TOPIC
from slcli.outputs.mcap.terrain_scene import terrain_scene_messages
from slcli.sim.runlog import RunLog

#: Length of the quadrotor and load path trails in the scene (points at the scene rate; early
#: frames repeat the first point so that every frame has the same layout).
TRAIL_S = 5.0


def scene_sample_indices(t_s: ArrayLike, rate_hz: float) -> NDArray[np.intp]:
    """Log samples drawn in the scene: the sample nearest to each tick of a rate_hz clock (the
    later one on a tie; log samples sit on physics steps, within dt/2 of their own ticks).

    Ticks start at the first sample; when the log is slower than ``rate_hz`` every sample is used.
    """
    if not rate_hz > 0.0:
        raise ValueError(f"scene rate must be positive, got {rate_hz}")
    t = np.asarray(t_s, dtype=np.float64)
    if t.size == 0:
        return np.zeros(0, dtype=np.intp)
    period = 1.0 / rate_hz
    n_ticks = int(np.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1
    ticks = t[0] + period * np.arange(n_ticks)
    after = np.minimum(np.searchsorted(t, ticks - 1e-6 * period), t.size - 1)
    before = np.maximum(after - 1, 0)
    nearer_before = ticks - t[before] < t[after] - ticks - 1e-6 * period
    return np.unique(np.where(nearer_before, before, after)).astype(np.intp)


_XYZW = [1, 2, 3, 0]  # columns of a (w, x, y, z) quaternion in foxglove's (x, y, z, w) order
_IDENTITY = Pose(orientation=Quaternion(w=1.0))
_LOAD_COLOR = Color(r=0.85, g=0.55, b=0.2, a=0.9)
_QUAD_COLOR = Color(r=0.2, g=0.35, b=0.8, a=1.0)
_ROTOR_COLOR = Color(r=0.6, g=0.7, b=0.95, a=0.6)
_LOAD_TRAIL_COLOR = Color(r=0.95, g=0.6, b=0.1, a=0.8)
_QUAD_TRAIL_COLOR = Color(r=0.3, g=0.6, b=1.0, a=0.6)
#: The lines of the cables (their points and colour set per frame) and of the path trails.
CABLE_LINE = LinePrimitive(type=LinePrimitive.LINE_STRIP, pose=_IDENTITY, thickness=0.015)
LOAD_TRAIL_LINE = LinePrimitive(pose=_IDENTITY, thickness=0.01, color=_LOAD_TRAIL_COLOR)
QUAD_TRAIL_LINE = LinePrimitive(pose=_IDENTITY, thickness=0.01, color=_QUAD_TRAIL_COLOR)
LOST_TRAIL_LINE = LinePrimitive(
    pose=_IDENTITY, thickness=0.01, color=Color(r=0.9, g=0.1, b=0.1, a=0.9)
)
_SLACK_RGBA = np.array([0.55, 0.55, 0.55, 1.0])  # a cable without tension
_TAUT_LOW_RGBA = np.array([1.0, 0.85, 0.1, 1.0])  # a cable at low tension ...
_TAUT_HIGH_RGBA = np.array([0.9, 0.1, 0.1, 1.0])  # ... fading to this at the run's highest


def _number(message: type[ProtoMessage], field: str) -> int:
    """Field number of a foxglove schema field, read from its descriptor."""
    return int(message.DESCRIPTOR.fields_by_name[field].number)


def _fields_of(message: type[ProtoMessage], key: str, names: str, *index: int) -> list[Piece]:
    """Double fields ``names`` (one letter each, e.g. "xyz") of ``message``, reading successive
    columns of ``values[key][:, *index]``."""
    pieces: list[Piece] = []
    for column, name in enumerate(names):
        pieces += double_field(_number(message, name), Slot(key, (*index, column)))
    return pieces


def _point_list(key: str, count: int, *index: int) -> list[Piece]:
    """``LinePrimitive.points`` from ``values[key][:, *index, k, xyz]`` for k < count."""
    pieces: list[Piece] = []
    for k in range(count):
        pieces += nested_field(
            _number(LinePrimitive, "points"), _fields_of(Point3, key, "xyz", *index, k)
        )
    return pieces


def _line_entity(entity_id: str, line: LinePrimitive, dynamic: Sequence[Piece]) -> list[Piece]:
    """A world-frame entity with one line: constant fields plus per-frame points (and color)."""
    header = SceneEntity(frame_id="world", id=entity_id).SerializeToString()
    line_body = [line.SerializeToString(), *dynamic]
    return [header, *nested_field(_number(SceneEntity, "lines"), line_body)]


def load_entity(log: RunLog) -> SceneEntity:
    """The load box and its cable attachment points, in the "load" frame."""
    size = Vector3(
        x=float(log.load_size_m[0]), y=float(log.load_size_m[1]), z=float(log.load_size_m[2])
    )
    marker = 0.3 * float(np.min(log.load_size_m))
    spheres = [
        SpherePrimitive(
            pose=Pose(
                position=Vector3(x=float(x), y=float(y), z=float(z)), orientation=Quaternion(w=1.0)
            ),
            size=Vector3(x=marker, y=marker, z=marker),
            color=Color(r=0.1, g=0.1, b=0.1, a=1.0),
        )
        for x, y, z in log.load_attachment_m
    ]
    cube = CubePrimitive(pose=_IDENTITY, size=size, color=_LOAD_COLOR)
    return SceneEntity(frame_id="load", id="load", frame_locked=True, cubes=[cube], spheres=spheres)


def quadrotor_entity(index: int, arm_m: float) -> SceneEntity:
    """An X-configuration quadrotor in its own frame: hub, two crossed arms, four rotor discs."""
    diagonal = np.sqrt(0.5)
    arms = [
        CubePrimitive(
            pose=Pose(orientation=Quaternion(z=sign * np.sin(np.pi / 8), w=np.cos(np.pi / 8))),
            size=Vector3(x=2.0 * arm_m, y=0.1 * arm_m, z=0.05 * arm_m),
            color=_QUAD_COLOR,
        )
        for sign in (1.0, -1.0)
    ]
    hub = CubePrimitive(
        pose=_IDENTITY,
        size=Vector3(x=0.5 * arm_m, y=0.5 * arm_m, z=0.2 * arm_m),
        color=_QUAD_COLOR,
    )
    rotors = [
        CylinderPrimitive(
            pose=Pose(
                position=Vector3(x=sx * diagonal * arm_m, y=sy * diagonal * arm_m, z=0.05 * arm_m),
                orientation=Quaternion(w=1.0),
            ),
            size=Vector3(x=0.9 * arm_m, y=0.9 * arm_m, z=0.02 * arm_m),
            bottom_scale=1.0,
            top_scale=1.0,
            color=_ROTOR_COLOR,
        )
        for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))
    ]
    return SceneEntity(
        frame_id=f"quad_{index}",
        id=f"quad_{index}",
        frame_locked=True,
        cubes=[hub, *arms],
        cylinders=rotors,
    )


def cable_colors(tension_N: NDArray[np.float64]) -> NDArray[np.float64]:
    """Grey for slack cables, yellow to red with tension relative to the run's highest."""
    top = float(np.max(tension_N)) if tension_N.size else 0.0
    fraction = np.clip(tension_N / top, 0.0, 1.0) if top > 0.0 else np.zeros_like(tension_N)
    taut = _TAUT_LOW_RGBA + fraction[..., None] * (_TAUT_HIGH_RGBA - _TAUT_LOW_RGBA)
    return np.where((tension_N > 0.0)[..., None], taut, _SLACK_RGBA)


#: A ``LinePrimitive.points`` element (field tag, length, Point3) from ``values["p"][row]``.
_TRAIL_POINT = FixedLayout(
    nested_field(_number(LinePrimitive, "points"), _fields_of(Point3, "p", "xyz"))
)


def _trail_points(positions: NDArray[np.float64], length: int) -> NDArray[np.uint8]:
    """The encoded ``points`` of the trails of ``positions`` (frames, ..., 3), as a read-only
    ``(frames, ..., length * point size)`` view: for each frame, its ``length`` most recent
    positions, oldest first, the first repeated before the start. Each position is encoded
    once, frame after frame (after ``length - 1`` copies of the first), so that a frame's trail
    is a window of that history."""
    n_frames, *middle = positions.shape[:-1]
    points = _TRAIL_POINT.encode({"p": positions.reshape(-1, 3)}, positions[..., 0].size)
    points = points.reshape(n_frames, *middle, _TRAIL_POINT.size)
    points = np.moveaxis(points, 0, -2)  # (..., F, size)
    before = np.repeat(points[..., :1, :], length - 1, axis=-2)
    history = np.concatenate([before, points], axis=-2)  # (..., length - 1 + F, size)
    shape = (n_frames, *middle, length * _TRAIL_POINT.size)
    strides = (_TRAIL_POINT.size, *history.strides[:-2], 1)
    return as_strided(history, shape, strides, writeable=False)


def _timestamp_field(number: int, ns: int) -> bytes:
    """A ``google.protobuf.Timestamp`` field (its body serialized by protobuf, which omits the
    default zeros)."""
    seconds, nanos = divmod(ns, 1_000_000_000)
    body = Timestamp(seconds=seconds, nanos=nanos).SerializeToString()
    return tag(number, LEN) + varint(len(body)) + body


_STAMP = "stamp"  # the values key of the timestamp fields in _timestamped_items


def _timestamped_items(
    stamps: Sequence[bytes],
    item_number: int,
    items: Sequence[Sequence[Piece]],
    values: Mapping[str, NDArray[Any]],
) -> list[Block]:
    """Messages made of repeated items (entities, transforms) that all carry the frame time.

    Item k of frame f is the frame's encoded timestamp field ``stamps[f]`` followed by the
    fixed layout ``items[k]`` of row f of ``values``. A stamp's length varies with its value,
    so frames are encoded in groups of equal stamp length, each group by one fixed layout of
    [item tag + length, stamp, item] parts: one block per group.
    """
    item_tag = tag(item_number, LEN)
    item_layouts = [FixedLayout(item) for item in items]
    stamp_lengths = np.array([len(stamp) for stamp in stamps], dtype=np.intp)
    blocks: list[Block] = []
    for stamp_length in np.unique(stamp_lengths).tolist():
        group = np.flatnonzero(stamp_lengths == stamp_length)
        pieces: list[Piece] = []
        for item in item_layouts:
            header = item_tag + varint(stamp_length + item.size)
            pieces += [header, Encoded(_STAMP, stamp_length), item]
        layout = FixedLayout(pieces)
        group_values = {key: values[key][group] for key in layout.keys - {_STAMP}}
        stamp_bytes = b"".join(stamps[f] for f in group.tolist())
        group_values[_STAMP] = np.frombuffer(stamp_bytes, dtype=np.uint8).reshape(group.size, -1)
        blocks.append(Block(group, layout.encode(group_values, group.size)))
    return blocks


def _scene_messages(
    log: RunLog, frames: NDArray[np.intp], times_ns: Sequence[int]
) -> tuple[list[Block], list[Block]]:
    """The ``/scene`` and ``/tf`` messages at the sample indices ``frames``."""
    n = log.n_quadrotors
    load_p = log.load_position_m[frames]
    load_q = log.load_quaternion_wxyz[frames]
    quad_p = log.quad_position_m[frames]
    quad_q = log.quad_quaternion_wxyz[frames]
    cables = cable_ends(
        load_p, load_q, quad_p, quad_q, log.load_attachment_m, log.quad_attachment_m
    )  # (F, n, 2 ends, 3)
    gone = log.cable_gone()[frames]  # a released or broken cable shrinks to its load end
    cables[..., 1, :] = np.where(gone[..., None], cables[..., 0, :], cables[..., 1, :])
    trail = trail_length(log, frames)
    trail_bytes = trail * _TRAIL_POINT.size
    values: dict[str, NDArray[Any]] = {
        "load_p": load_p,
        "load_q": load_q[..., _XYZW],  # foxglove order
        "quad_p": quad_p,
        "quad_q": quad_q[..., _XYZW],
        "cable": cables,
        "cable_rgba": np.where(
            gone[..., None], 0.0, cable_colors(log.cable_tension_N[frames])
        ),  # (F, n, 4), transparent once gone
        "load_trail": _trail_points(load_p, trail),  # (F, trail_bytes)
        "quad_trail": _trail_points(quad_p, trail),  # (F, n, trail_bytes)
    }

    color_number = _number(LinePrimitive, "color")
    entities: list[list[Piece]] = [[load_entity(log).SerializeToString()]]
    entities += [
        [quadrotor_entity(i, float(log.rotor_arm_m)).SerializeToString()] for i in range(n)
    ]
    for i in range(n):
        dynamic = _point_list("cable", 2, i) + nested_field(
            color_number, _fields_of(Color, "cable_rgba", "rgba", i)
        )
        entities.append(_line_entity(f"cable_{i}", CABLE_LINE, dynamic))
    load_trail = [Encoded("load_trail", trail_bytes)]
    entities.append(_line_entity("trail_load", LOAD_TRAIL_LINE, load_trail))
    lost = log.lost()  # the trail of a vehicle that left the team is red
    for i in range(n):
        quad_trail = [Encoded("quad_trail", trail_bytes, (i,))]
        line = LOST_TRAIL_LINE if lost[i] else QUAD_TRAIL_LINE
        entities.append(_line_entity(f"trail_quad_{i}", line, quad_trail))

    translation, rotation = (
        _number(FrameTransform, "translation"),
        _number(FrameTransform, "rotation"),
    )
    transforms = []
    for child, position, quaternion, index in [
        ("load", "load_p", "load_q", ()),
        *((f"quad_{i}", "quad_p", "quad_q", (i,)) for i in range(n)),
    ]:
        header = FrameTransform(parent_frame_id="world", child_frame_id=child).SerializeToString()
        transform: list[Piece] = [header]
        transform += nested_field(translation, _fields_of(Vector3, position, "xyz", *index))
        transform += nested_field(rotation, _fields_of(Quaternion, quaternion, "xyzw", *index))
        transforms.append(transform)

    assert _number(SceneEntity, "timestamp") == _number(FrameTransform, "timestamp")
    stamps = [_timestamp_field(_number(SceneEntity, "timestamp"), ns) for ns in times_ns]
    scene = _timestamped_items(stamps, _number(SceneUpdate, "entities"), entities, values)
    tf = _timestamped_items(stamps, _number(FrameTransforms, "transforms"), transforms, values)
    return scene, tf


def trail_length(log: RunLog, frames: NDArray[np.intp]) -> int:
    """Points per path trail: ``TRAIL_S`` at the mean rate of the scene frames (1 Hz for a
    single frame), at least two."""
    rate_hz = 1.0
    if frames.size >= 2:
        span = float(log.t_s[frames[-1]] - log.t_s[frames[0]])
        rate_hz = (frames.size - 1) / span if span > 0.0 else 1.0
    return max(2, int(round(TRAIL_S * rate_hz)) + 1)


def scene_channels(
    log: RunLog, sample_ns: NDArray[np.int64], scene_rate_hz: float
) -> list[Channel]:
    """``/scene`` and ``/tf`` at ``scene_rate_hz`` (``sample_ns``: the log samples' times), and
    ``/terrain`` for a run with a terrain."""
    frames = scene_sample_indices(log.t_s, scene_rate_hz)
    frame_ns = sample_ns[frames]
    scene, tf = _scene_messages(log, frames, frame_ns.tolist())
    scene_schema = build_file_descriptor_set(SceneUpdate).SerializeToString()
    tf_schema = build_file_descriptor_set(FrameTransforms).SerializeToString()
    channels = [
        Channel("/scene", SceneUpdate.DESCRIPTOR.full_name, scene_schema, frame_ns, scene),
        Channel("/tf", FrameTransforms.DESCRIPTOR.full_name, tf_schema, frame_ns, tf),
    ]
    terrain = terrain_scene_messages(log, frame_ns)
    if terrain is not None:
        times, rows = terrain
        block = Block(np.arange(times.size, dtype=np.intp), rows)
        channels.append(
            Channel(TERRAIN_TOPIC, SceneUpdate.DESCRIPTOR.full_name, scene_schema, times, [block])
        )
    return channels
