"""MCAP log of a run, for Foxglove Studio and for scripts.

One file holds the whole :class:`~slcli.runlog.RunLog`, every channel protobuf-encoded with its
schema (a serialized ``FileDescriptorSet``) stored beside it:

============  ========================  ========================================================
topic         schema                    rate
============  ========================  ========================================================
/load         slcli.LoadState           every log sample
/quadrotors   slcli.QuadrotorArray      every log sample (``quadrotors[i]`` = quadrotor i)
/control      slcli.WrenchCommand       every log sample
/separation   slcli.Separation          every log sample (``distance_m`` in ``RunLog.pairs`` order)
/allocation   slcli.AllocationStatus    once per allocation event (``RunLog.alloc_t_s``)
/scene        foxglove.SceneUpdate      ``scene_rate_hz`` (decimated samples)
/tf           foxglove.FrameTransforms  ``scene_rate_hz``: world -> load, world -> quad_i
============  ========================  ========================================================

All slcli fields are ``double`` scalars named with their SI unit (``/load.position_x_m``), so
Foxglove plot paths read well; integer and boolean quantities of ``/allocation`` (status,
iterations, failed as 0/1) are doubles too. ``timestamp_s`` (field 1 of every slcli message) is
the sample time. Vectors are in the world frame except the body rates (``angular_velocity_*``)
and the load moment (``moment_*_Nm``), which are body-frame; angles are in degrees (ZYX roll,
pitch, yaw). Log and publish times are the sample times in integer nanoseconds, made strictly
increasing per channel. Metadata records: ``config`` (``{"yaml": ...}``) and ``run``.

Writing is vectorised: a message made only of doubles (and of nested or packed repeated doubles
of a fixed count) has the same byte layout in every sample, so each channel is encoded for all
samples at once by a :class:`FixedLayout` (constant bytes plus 8-byte double slots) instead of
building protobuf objects. The scene uses the same layouts for its moving parts (cables, trails,
transforms) and foxglove protobuf objects, serialized once, for its constant parts.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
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
from google.protobuf.descriptor_pb2 import (
    FieldDescriptorProto,
    FileDescriptorProto,
    FileDescriptorSet,
)
from google.protobuf.message import Message as ProtoMessage
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.reader import make_reader
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set
from numpy.typing import ArrayLike, NDArray

from slcli import __version__
from slcli.io.atomic import atomic_path
from slcli.runlog import RunLog

__all__ = ["FixedLayout", "Slot", "read_topic_messages", "scene_sample_indices", "write_run_mcap"]

#: Chunk compression, chosen by measurement on a 60 s, 100 Hz, 3-quadrotor run (26 407 messages):
#: NONE 15.1 MB, LZ4 4.25 MB for about +3 ms, ZSTD 2.5 MB for about +10 ms over NONE. The total
#: write time (~0.14 s) is dominated by the mcap writer's per-message cost (~4 us a message).
COMPRESSION = CompressionType.LZ4
#: Uncompressed bytes per chunk; 1 MiB (the mcap default) measured faster than 4 or 16 MiB.
CHUNK_SIZE = 1024 * 1024
#: Length of the quadrotor and load path trails in the scene (points at the scene rate; early
#: frames repeat the first point so that every frame has the same layout).
TRAIL_S = 5.0

# ----------------------------------------------------------------------------------------------
# Protobuf wire format: messages with a fixed byte layout
# ----------------------------------------------------------------------------------------------

_VARINT, _I64, _LEN = 0, 1, 2  # wire types


def _varint(value: int) -> bytes:
    """Base-128 varint of a non-negative integer."""
    out = bytearray()
    while value > 0x7F:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _tag(number: int, wire_type: int) -> bytes:
    return _varint(number << 3 | wire_type)


@dataclass(frozen=True)
class Slot:
    """A double filled, for each row, from ``values[key][row, *index]``."""

    key: str
    index: tuple[int, ...] = ()


Piece = bytes | Slot
"""A layout is a sequence of pieces: constant bytes, or an 8-byte little-endian double slot."""


def _size(pieces: Iterable[Piece]) -> int:
    return sum(8 if isinstance(piece, Slot) else len(piece) for piece in pieces)


def _double(number: int, slot: Slot) -> list[Piece]:
    """A ``double`` field (wire type I64), always present, even when zero."""
    return [_tag(number, _I64), slot]


def _packed(number: int, slots: Sequence[Slot]) -> list[Piece]:
    """A packed ``repeated double`` field: tag, byte length, the raw doubles."""
    return [_tag(number, _LEN) + _varint(8 * len(slots)), *slots]


def _nested(number: int, body: Sequence[Piece]) -> list[Piece]:
    """A message-typed field (wire type LEN) whose body is itself a fixed layout."""
    return [_tag(number, _LEN) + _varint(_size(body)), *body]


class FixedLayout:
    """Encoder of a protobuf message whose bytes are the same in every row except its doubles.

    The pieces give the constant bytes (tags, lengths, constant fields) and the slots; a proto3
    parser accepts explicitly encoded default values, so every slot is always written.
    :meth:`encode` fills the slots of all rows at once and returns the ``(rows, size)`` bytes.
    """

    def __init__(self, pieces: Iterable[Piece]) -> None:
        template = bytearray()
        offsets: list[int] = []
        slots: list[Slot] = []
        for piece in pieces:
            if isinstance(piece, Slot):
                offsets.append(len(template))
                slots.append(piece)
                template += bytes(8)
            else:
                template += piece
        self.template = np.frombuffer(bytes(template), dtype=np.uint8)
        self.slots = tuple(slots)
        # a structured view of one encoded row: field "s{j}" is slot j, at its byte offset
        self._row_dtype = np.dtype(
            {
                "names": [f"s{j}" for j in range(len(slots))],
                "formats": ["<f8"] * len(slots),
                "offsets": offsets,
                "itemsize": len(template),
            }
        )

    @property
    def size(self) -> int:
        """Encoded length of one message, in bytes."""
        return int(self.template.size)

    def encode(self, values: Mapping[str, NDArray[Any]], n_rows: int) -> NDArray[np.uint8]:
        """Encode ``n_rows`` messages; row r of the result is message r."""
        rows = np.empty((n_rows, self.size), dtype=np.uint8)
        rows[:] = self.template
        if self.slots and n_rows:
            fields = rows.view(self._row_dtype).reshape(n_rows)
            for j, slot in enumerate(self.slots):
                index: tuple[slice | int, ...] = (slice(None), *slot.index)
                fields[f"s{j}"] = values[slot.key][index]
        return rows


def _split_rows(rows: NDArray[np.uint8]) -> list[bytes]:
    """One ``bytes`` per row of an encoded ``(rows, size)`` array."""
    data = rows.tobytes()
    size = rows.shape[1]
    return [data[start : start + size] for start in range(0, len(data), size)]


# ----------------------------------------------------------------------------------------------
# slcli message schemas: one spec gives both the FileDescriptorProto and the layout
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Field:
    """A field of an slcli message; field numbers follow the declaration order from 1.

    Exactly one of: ``slot`` (a ``double``), ``repeated`` (a packed ``repeated double``, one
    value per column of ``values[repeated]``) or ``message`` (a ``repeated`` nested message, one
    per element of axis 1 of its arrays, whose slot indices are relative to that element).
    """

    name: str
    slot: Slot | None = None
    repeated: str = ""
    message: _MessageSpec | None = None


@dataclass(frozen=True)
class _MessageSpec:
    name: str
    fields: tuple[_Field, ...]

    @property
    def full_name(self) -> str:
        return f"slcli.{self.name}"

    def pieces(self, counts: Mapping[str, int], prefix: tuple[int, ...] = ()) -> list[Piece]:
        """Layout of this message; ``counts`` gives the element count of each repeated field."""
        pieces: list[Piece] = []
        for number, field in enumerate(self.fields, start=1):
            if field.slot is not None:
                pieces += _double(number, Slot(field.slot.key, prefix + field.slot.index))
            elif field.message is not None:
                for element in range(counts[field.name]):
                    body = field.message.pieces(counts, prefix + (element,))
                    pieces += _nested(number, body)
            else:
                slots = [Slot(field.repeated, prefix + (k,)) for k in range(counts[field.name])]
                pieces += _packed(number, slots)
        return pieces

    def file_descriptor_set(self) -> bytes:
        """Serialized ``FileDescriptorSet`` of a proto3 file holding this message and its parts."""
        file = FileDescriptorProto(
            name=f"slcli/{self.name}.proto", package="slcli", syntax="proto3"
        )
        done: set[str] = set()

        def add(spec: _MessageSpec) -> None:
            for field in spec.fields:
                if field.message is not None and field.message.name not in done:
                    add(field.message)
            done.add(spec.name)
            message = file.message_type.add(name=spec.name)
            for number, field in enumerate(spec.fields, start=1):
                proto = message.field.add(name=field.name, number=number)
                proto.label = (
                    FieldDescriptorProto.LABEL_OPTIONAL
                    if field.slot is not None
                    else FieldDescriptorProto.LABEL_REPEATED
                )
                if field.message is not None:
                    proto.type = FieldDescriptorProto.TYPE_MESSAGE
                    proto.type_name = f".{field.message.full_name}"
                else:
                    proto.type = FieldDescriptorProto.TYPE_DOUBLE

        add(self)
        return FileDescriptorSet(file=[file]).SerializeToString()


def _scalar(name: str, key: str, *index: int) -> _Field:
    return _Field(name, slot=Slot(key, index))


def _components(prefix: str, unit: str, key: str, labels: Sequence[str] = "xyz") -> list[_Field]:
    """``{prefix}_{label}_{unit}`` fields reading successive columns of ``values[key]``."""
    suffix = f"_{unit}" if unit else ""
    return [_scalar(f"{prefix}_{label}{suffix}", key, i) for i, label in enumerate(labels)]


def _angles(prefix: str, key: str) -> list[_Field]:
    return [
        _scalar(f"{prefix}{name}_deg", key, i) for i, name in enumerate(("roll", "pitch", "yaw"))
    ]


_TIMESTAMP = _scalar("timestamp_s", "t_s")

LOAD_STATE = _MessageSpec(
    "LoadState",
    (
        _TIMESTAMP,
        *_components("position", "m", "load_position_m"),
        *_components("velocity", "mps", "load_velocity_mps"),
        *_components("quaternion", "", "load_quaternion_wxyz", "wxyz"),
        *_angles("", "load_euler_deg"),
        *_components("angular_velocity", "radps", "load_angular_velocity_radps", "pqr"),
        *_components("acceleration", "mps2", "load_acceleration_mps2"),
        *_components("desired_position", "m", "desired_position_m"),
        *_components("desired_velocity", "mps", "desired_velocity_mps"),
        *_components("desired_acceleration", "mps2", "desired_acceleration_mps2"),
        *_angles("desired_", "desired_euler_deg"),
        *_components("position_error", "m", "position_error_m"),
        _scalar("attitude_error_deg", "attitude_error_deg"),
    ),
)

QUADROTOR = _MessageSpec(
    "Quadrotor",
    (
        *_components("position", "m", "quad_position_m"),
        *_components("velocity", "mps", "quad_velocity_mps"),
        *_components("quaternion", "", "quad_quaternion_wxyz", "wxyz"),
        *_angles("", "quad_euler_deg"),
        *_components("angular_velocity", "radps", "quad_angular_velocity_radps", "pqr"),
        *_components("rotor_speed", "radps", "rotor_speed_radps", "1234"),
        _scalar("thrust_N", "thrust_N"),
        _scalar("cable_tension_N", "cable_tension_N"),
        _scalar("cable_stretch_m", "cable_stretch_m"),
        *_components("cable_force", "N", "cable_force_on_load_N"),
        *_components("allocated_force", "N", "allocated_force_N"),
    ),
)

QUADROTOR_ARRAY = _MessageSpec(
    "QuadrotorArray", (_TIMESTAMP, _Field("quadrotors", message=QUADROTOR))
)

WRENCH_COMMAND = _MessageSpec(
    "WrenchCommand",
    (
        _TIMESTAMP,
        *(_scalar(f"force_{axis}_N", "wrench_command", i) for i, axis in enumerate("xyz")),
        *(_scalar(f"moment_{axis}_Nm", "wrench_command", 3 + i) for i, axis in enumerate("xyz")),
    ),
)

SEPARATION = _MessageSpec(
    "Separation",
    (
        _TIMESTAMP,
        _Field("distance_m", repeated="separation_m"),
        _scalar("min_distance_m", "min_separation_m"),
        _scalar("safety_distance_m", "safety_distance_m"),
    ),
)

ALLOCATION_STATUS = _MessageSpec(
    "AllocationStatus",
    (
        _scalar("timestamp_s", "alloc_t_s"),
        _scalar("status", "qp_status"),
        _scalar("iterations", "qp_iterations"),
        _scalar("solve_time_us", "qp_solve_time_us"),
        _scalar("failed", "qp_failed"),
    ),
)


# ----------------------------------------------------------------------------------------------
# Geometry helpers (vectorised over leading axes)
# ----------------------------------------------------------------------------------------------


def _rotate(q_wxyz: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotate body vectors ``v`` into the world frame by unit quaternions ``(w, x, y, z)``."""
    w = q_wxyz[..., :1]
    u = q_wxyz[..., 1:]
    t = 2.0 * np.cross(u, v)
    return np.asarray(v + w * t + np.cross(u, t), dtype=np.float64)


def _euler_zyx_deg(q_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
    """ZYX (roll, pitch, yaw) in degrees of unit quaternions ``(w, x, y, z)``, report eq. 3."""
    w, x, y, z = np.moveaxis(q_wxyz, -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.degrees(np.stack([roll, pitch, yaw], axis=-1))


def _log_times_ns(t_s: ArrayLike) -> NDArray[np.int64]:
    """Nanosecond times, rounded, then bumped by 1 ns where needed to be strictly increasing."""
    t = np.asarray(t_s, dtype=np.float64)
    if t.size and (not np.all(np.isfinite(t)) or t.min() < 0.0):
        raise ValueError("log times must be finite and non-negative")
    ns = np.round(t * 1e9).astype(np.int64)
    steps = np.arange(ns.size, dtype=np.int64)
    return np.maximum.accumulate(ns - steps) + steps


def scene_sample_indices(t_s: ArrayLike, rate_hz: float) -> NDArray[np.intp]:
    """Log samples drawn in the scene: the first sample at or after each tick of a rate_hz clock.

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
    indices = np.searchsorted(t, ticks - 1e-6 * period)
    return np.unique(np.minimum(indices, t.size - 1)).astype(np.intp)


# ----------------------------------------------------------------------------------------------
# Scene and transforms
# ----------------------------------------------------------------------------------------------

_XYZW = [1, 2, 3, 0]  # columns of a (w, x, y, z) quaternion in foxglove's (x, y, z, w) order
_IDENTITY = Pose(orientation=Quaternion(w=1.0))
_LOAD_COLOR = Color(r=0.85, g=0.55, b=0.2, a=0.9)
_QUAD_COLOR = Color(r=0.2, g=0.35, b=0.8, a=1.0)
_ROTOR_COLOR = Color(r=0.6, g=0.7, b=0.95, a=0.6)
_LOAD_TRAIL_COLOR = Color(r=0.95, g=0.6, b=0.1, a=0.8)
_QUAD_TRAIL_COLOR = Color(r=0.3, g=0.6, b=1.0, a=0.6)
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
        pieces += _double(_number(message, name), Slot(key, (*index, column)))
    return pieces


def _point_list(key: str, count: int, *index: int) -> list[Piece]:
    """``LinePrimitive.points`` from ``values[key][:, *index, k, xyz]`` for k < count."""
    pieces: list[Piece] = []
    for k in range(count):
        pieces += _nested(
            _number(LinePrimitive, "points"), _fields_of(Point3, key, "xyz", *index, k)
        )
    return pieces


def _line_entity(entity_id: str, line: LinePrimitive, dynamic: Sequence[Piece]) -> list[Piece]:
    """A world-frame entity with one line: constant fields plus per-frame points (and color)."""
    header = SceneEntity(frame_id="world", id=entity_id).SerializeToString()
    line_body = [line.SerializeToString(), *dynamic]
    return [header, *_nested(_number(SceneEntity, "lines"), line_body)]


def _load_entity(log: RunLog) -> SceneEntity:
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


def _quadrotor_entity(index: int, arm_m: float) -> SceneEntity:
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


def _cable_colors(tension_N: NDArray[np.float64]) -> NDArray[np.float64]:
    """Grey for slack cables, yellow to red with tension relative to the run's highest."""
    top = float(np.max(tension_N)) if tension_N.size else 0.0
    fraction = np.clip(tension_N / top, 0.0, 1.0) if top > 0.0 else np.zeros_like(tension_N)
    taut = _TAUT_LOW_RGBA + fraction[..., None] * (_TAUT_HIGH_RGBA - _TAUT_LOW_RGBA)
    return np.where((tension_N > 0.0)[..., None], taut, _SLACK_RGBA)


def _trail_indices(n_frames: int, length: int) -> NDArray[np.intp]:
    """For each frame, the ``length`` most recent frames, oldest first, clamped at frame 0."""
    back = np.arange(length - 1, -1, -1)
    return np.clip(np.arange(n_frames)[:, None] - back[None, :], 0, None).astype(np.intp)


_SECONDS_TAG = _tag(_number(Timestamp, "seconds"), _VARINT)
_NANOS_TAG = _tag(_number(Timestamp, "nanos"), _VARINT)


def _timestamp_field(number: int, ns: int) -> bytes:
    """A ``google.protobuf.Timestamp`` field (default zeros omitted, as protobuf does)."""
    seconds, nanos = divmod(ns, 1_000_000_000)
    body = b""
    if seconds:
        body += _SECONDS_TAG + _varint(seconds)
    if nanos:
        body += _NANOS_TAG + _varint(nanos)
    return _tag(number, _LEN) + _varint(len(body)) + body


def _timestamped_items(
    stamps: Sequence[bytes], item_number: int, bodies: Sequence[NDArray[np.uint8]]
) -> list[bytes]:
    """Messages made of repeated items (entities, transforms) that all carry the frame time.

    Item k of frame f is ``bodies[k][f]`` (a ``(frames, size)`` array, or ``(1, size)`` for a
    constant item) preceded by the frame's encoded timestamp field ``stamps[f]``. A stamp's
    length varies with its value, so frames are encoded in groups of equal stamp length, each
    group being a fixed layout of [item tag + length, stamp, body] blocks.
    """
    item_tag = _tag(item_number, _LEN)
    stamp_lengths = np.array([len(stamp) for stamp in stamps], dtype=np.intp)
    messages: list[bytes] = [b""] * len(stamps)
    for stamp_length in np.unique(stamp_lengths).tolist():
        group = np.flatnonzero(stamp_lengths == stamp_length)
        stamp_bytes = b"".join(stamps[f] for f in group.tolist())
        stamp_block = np.frombuffer(stamp_bytes, dtype=np.uint8).reshape(group.size, -1)
        blocks: list[NDArray[np.uint8]] = []
        for body in bodies:
            header = item_tag + _varint(stamp_length + body.shape[1])
            header_block = np.frombuffer(header, dtype=np.uint8)[None, :]
            body_block = body[group] if body.shape[0] > 1 else body
            blocks += [header_block, stamp_block, body_block]
        rows = np.concatenate([np.broadcast_to(b, (group.size, b.shape[1])) for b in blocks], 1)
        for f, message in zip(group.tolist(), _split_rows(rows), strict=True):
            messages[f] = message
    return messages


def _scene_messages(
    log: RunLog, frames: NDArray[np.intp], times_ns: Sequence[int]
) -> tuple[list[bytes], list[bytes]]:
    """The ``/scene`` and ``/tf`` messages at the sample indices ``frames``."""
    n, n_frames = log.n_quadrotors, frames.size
    load_p = log.load_position_m[frames]
    load_q = log.load_quaternion_wxyz[frames]
    quad_p = log.quad_position_m[frames]
    quad_q = log.quad_quaternion_wxyz[frames]
    load_attach = load_p[:, None, :] + _rotate(load_q[:, None, :], log.load_attachment_m[None])
    quad_attach = quad_p + _rotate(quad_q, np.asarray(log.quad_attachment_m)[None])
    trail = _trail_indices(n_frames, max(2, int(round(TRAIL_S * _frame_rate(log, frames))) + 1))
    values: dict[str, NDArray[Any]] = {
        "load_p": load_p,
        "load_q": load_q[..., _XYZW],  # foxglove order
        "quad_p": quad_p,
        "quad_q": quad_q[..., _XYZW],
        "cable": np.stack([load_attach, quad_attach], axis=2),  # (F, n, 2 ends, 3)
        "cable_rgba": _cable_colors(log.cable_tension_N[frames]),  # (F, n, 4)
        "load_trail": load_p[trail],  # (F, K, 3)
        "quad_trail": np.moveaxis(quad_p[trail], 2, 1),  # (F, n, K, 3)
    }
    length = trail.shape[1]

    def rows(pieces: list[Piece]) -> NDArray[np.uint8]:
        return FixedLayout(pieces).encode(values, n_frames)

    def constant(entity: SceneEntity) -> NDArray[np.uint8]:
        return np.frombuffer(entity.SerializeToString(), dtype=np.uint8)[None, :]

    cable_line = LinePrimitive(type=LinePrimitive.LINE_STRIP, pose=_IDENTITY, thickness=0.015)
    color_number = _number(LinePrimitive, "color")
    entities = [constant(_load_entity(log))]
    entities += [constant(_quadrotor_entity(i, float(log.rotor_arm_m))) for i in range(n)]
    for i in range(n):
        dynamic = _point_list("cable", 2, i) + _nested(
            color_number, _fields_of(Color, "cable_rgba", "rgba", i)
        )
        entities.append(rows(_line_entity(f"cable_{i}", cable_line, dynamic)))
    load_line = LinePrimitive(pose=_IDENTITY, thickness=0.01, color=_LOAD_TRAIL_COLOR)
    entities.append(rows(_line_entity("trail_load", load_line, _point_list("load_trail", length))))
    quad_line = LinePrimitive(pose=_IDENTITY, thickness=0.01, color=_QUAD_TRAIL_COLOR)
    for i in range(n):
        pieces = _line_entity(f"trail_quad_{i}", quad_line, _point_list("quad_trail", length, i))
        entities.append(rows(pieces))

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
        transform += _nested(translation, _fields_of(Vector3, position, "xyz", *index))
        transform += _nested(rotation, _fields_of(Quaternion, quaternion, "xyzw", *index))
        transforms.append(rows(transform))

    assert _number(SceneEntity, "timestamp") == _number(FrameTransform, "timestamp")
    stamps = [_timestamp_field(_number(SceneEntity, "timestamp"), ns) for ns in times_ns]
    scene = _timestamped_items(stamps, _number(SceneUpdate, "entities"), entities)
    tf = _timestamped_items(stamps, _number(FrameTransforms, "transforms"), transforms)
    return scene, tf


def _frame_rate(log: RunLog, frames: NDArray[np.intp]) -> float:
    """Mean rate of the scene frames (1 Hz if there is a single frame)."""
    if frames.size < 2:
        return 1.0
    span = float(log.t_s[frames[-1]] - log.t_s[frames[0]])
    return (frames.size - 1) / span if span > 0.0 else 1.0


# ----------------------------------------------------------------------------------------------
# Writing and reading
# ----------------------------------------------------------------------------------------------


def _sample_values(log: RunLog) -> dict[str, NDArray[Any]]:
    """Every array the slcli channels read: the RunLog's own arrays plus derived ones."""
    values = {name: v for name, v in vars(log).items() if isinstance(v, np.ndarray)}
    separation = np.asarray(log.separation_m, dtype=np.float64).reshape(log.t_s.size, -1)
    values.update(
        load_euler_deg=np.degrees(log.load_euler_rad),
        desired_euler_deg=np.degrees(log.desired_euler_rad),
        attitude_error_deg=np.degrees(log.attitude_error_rad),
        quad_euler_deg=_euler_zyx_deg(np.asarray(log.quad_quaternion_wxyz)),
        separation_m=separation,
        min_separation_m=(
            separation.min(axis=1) if separation.shape[1] else np.full(log.t_s.size, np.nan)
        ),
        safety_distance_m=np.full(log.t_s.size, float(log.safety_distance_m)),
    )
    return values


@dataclass
class _Channel:
    topic: str
    schema_name: str
    schema_data: bytes  # serialized FileDescriptorSet
    times_ns: NDArray[np.int64]
    payloads: list[bytes]


def _channels(log: RunLog, scene_rate_hz: float) -> list[_Channel]:
    """Every channel of the file with its encoded messages, in the file's channel order."""
    values = _sample_values(log)
    sample_ns = _log_times_ns(log.t_s)
    counts = {"quadrotors": log.n_quadrotors, "distance_m": values["separation_m"].shape[1]}
    channels = []
    for topic, spec, times_ns in [
        ("/load", LOAD_STATE, sample_ns),
        ("/quadrotors", QUADROTOR_ARRAY, sample_ns),
        ("/control", WRENCH_COMMAND, sample_ns),
        ("/separation", SEPARATION, sample_ns),
        ("/allocation", ALLOCATION_STATUS, _log_times_ns(log.alloc_t_s)),
    ]:
        rows = FixedLayout(spec.pieces(counts)).encode(values, times_ns.size)
        schema = spec.file_descriptor_set()
        channels.append(_Channel(topic, spec.full_name, schema, times_ns, _split_rows(rows)))

    frames = scene_sample_indices(log.t_s, scene_rate_hz)
    frame_ns = sample_ns[frames]
    scene, tf = _scene_messages(log, frames, frame_ns.tolist())
    for topic, name, message_class, payloads in [
        ("/scene", SceneUpdate.DESCRIPTOR.full_name, SceneUpdate, scene),
        ("/tf", FrameTransforms.DESCRIPTOR.full_name, FrameTransforms, tf),
    ]:
        schema = build_file_descriptor_set(message_class).SerializeToString()
        channels.append(_Channel(topic, name, schema, frame_ns, payloads))
    return channels


def write_run_mcap(
    path: Path,
    log: RunLog,
    *,
    config_yaml: str,
    run_metadata: dict[str, str],
    scene_rate_hz: float = 10.0,
) -> None:
    """Write the run as an MCAP file (see the module docstring for its channels).

    The file appears under ``path`` only once complete (written beside it, then renamed).
    Messages of all channels are interleaved in log-time order, in chunks of ``CHUNK_SIZE``.
    """
    channels = _channels(log, scene_rate_hz)
    times = np.concatenate([c.times_ns for c in channels])
    channel_ids = np.concatenate([np.full(c.times_ns.size, k + 1) for k, c in enumerate(channels)])
    sequences = np.concatenate([np.arange(c.times_ns.size) for c in channels])
    payloads = [payload for c in channels for payload in c.payloads]
    order = np.argsort(times, kind="stable")  # ties keep the channel order

    with atomic_path(path) as tmp, open(tmp, "wb") as stream:
        writer = Writer(stream, chunk_size=CHUNK_SIZE, compression=COMPRESSION)
        writer.start(library=f"slcli {__version__}; {LIBRARY_IDENTIFIER}")
        for k, channel in enumerate(channels):
            schema_id = writer.register_schema(channel.schema_name, "protobuf", channel.schema_data)
            channel_id = writer.register_channel(channel.topic, "protobuf", schema_id)
            assert channel_id == k + 1
        writer.add_metadata("config", {"yaml": config_yaml})
        writer.add_metadata("run", dict(run_metadata))
        add_message = writer.add_message
        for channel_id, ns, sequence, index in zip(
            channel_ids[order].tolist(),
            times[order].tolist(),
            sequences[order].tolist(),
            order.tolist(),
            strict=True,
        ):
            add_message(channel_id, ns, payloads[index], ns, sequence)
        writer.finish()


def read_topic_messages(path: Path, topic: str) -> list[tuple[int, Any]]:
    """All messages of ``topic`` as ``(log_time_ns, decoded protobuf message)``, CRCs checked.

    Raises ``KeyError`` if the file has no such topic.
    """
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()} if summary is not None else set()
        if summary is not None and topic not in topics:
            raise KeyError(f"{path} has no topic {topic!r}; topics: {sorted(topics)}")
        return [
            (message.log_time, decoded)
            for _, _, message, decoded in reader.iter_decoded_messages(topics=[topic])
        ]
