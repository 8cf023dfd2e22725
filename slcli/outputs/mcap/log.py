"""MCAP log of a run, for Foxglove Studio and for scripts.

One file holds the whole :class:`~slcli.sim.runlog.RunLog`, every channel protobuf-encoded with its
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
transforms) and foxglove protobuf objects, serialized once, for its constant parts. The MCAP
records around the messages are built in bulk too (see "MCAP file" below): the file is byte for
byte what ``mcap.writer.Writer`` would write (with its zstd level set to ours), without its
per-message cost.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Union

import lz4.frame
import numpy as np
import zstandard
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
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    McapRecord,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import LIBRARY_IDENTIFIER, MCAP0_MAGIC, CompressionType
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set
from numpy.lib.stride_tricks import as_strided
from numpy.typing import ArrayLike, NDArray

from slcli import __version__
from slcli.files import atomic_path
from slcli.model.rotation import matrices_to_euler, quaternions_to_matrices
from slcli.sim.runlog import RunLog

__all__ = [
    "Encoded",
    "FixedLayout",
    "Slot",
    "read_topic_messages",
    "scene_sample_indices",
    "write_run_mcap",
]

#: Chunk compression (ZSTD, LZ4 or NONE) and zstd level, chosen by measurement on the nominal
#: 60 s, 100 Hz, 3-quadrotor run (26 406 messages, 14.7 MB of records in 14 chunks; time to
#: compress them, compressed size): LZ4 17.7 ms, 7.64 MB; zstd level 1 25.3 ms, 5.86 MB; -1
#: 20.4 ms, 6.17 MB; -5 14.2 ms, 6.69 MB; -8 11.6 ms, 7.33 MB (faster and smaller than LZ4, and
#: faster to decompress: 6.6 ms against 9.8). Compression is still the largest part of the write.
COMPRESSION = CompressionType.ZSTD
ZSTD_LEVEL = -8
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


@dataclass(frozen=True)
class Encoded:
    """``size`` bytes filled, for each row, from the uint8 ``values[key][row, *index]``: for
    instance fields encoded beforehand by another layout."""

    key: str
    size: int
    index: tuple[int, ...] = ()


Piece = Union[bytes, Slot, Encoded, "FixedLayout"]
"""A layout is a sequence of pieces: constant bytes, an 8-byte little-endian double slot, a
block of bytes encoded beforehand, or a layout built beforehand (encoded with this one)."""


def _size(pieces: Iterable[Piece]) -> int:
    return sum(
        8 if isinstance(piece, Slot) else len(piece) if isinstance(piece, bytes) else piece.size
        for piece in pieces
    )


def _double(number: int, slot: Slot) -> list[Piece]:
    """A ``double`` field (wire type I64), always present, even when zero."""
    return [_tag(number, _I64), slot]


def _packed(number: int, slots: Sequence[Slot]) -> list[Piece]:
    """A packed ``repeated double`` field: tag, byte length, the raw doubles."""
    return [_tag(number, _LEN) + _varint(8 * len(slots)), *slots]


def _nested(number: int, body: Sequence[Piece]) -> list[Piece]:
    """A message-typed field (wire type LEN) whose body is itself a fixed layout."""
    return [_tag(number, _LEN) + _varint(_size(body)), *body]


@dataclass(frozen=True)
class _Run:
    """Consecutive slots of a layout filled by one strided assignment: slot k < ``count`` of the
    run is at byte ``offset + k * step`` of a row and reads ``values[key][:, *prefix, first + k *
    stride]`` (or ``values[key][:]`` for a run of one scalar slot, ``prefix`` None)."""

    key: str
    prefix: tuple[int, ...] | None
    first: int
    offset: int
    count: int = 1
    stride: int = 1
    step: int = 8

    def extended(self, slot: Slot, offset: int) -> _Run | None:
        """This run with ``slot`` (at byte ``offset``) appended, or None if it does not fit."""
        if slot.key != self.key or self.prefix is None or slot.index[:-1] != self.prefix:
            return None
        stride = self.stride if self.count > 1 else slot.index[-1] - self.first
        step = self.step if self.count > 1 else offset - self.offset
        if stride <= 0 or slot.index[-1] != self.first + self.count * stride:
            return None
        if offset != self.offset + self.count * step:
            return None
        return _Run(self.key, self.prefix, self.first, self.offset, self.count + 1, stride, step)

    def shifted(self, by: int) -> _Run:
        """This run, ``by`` bytes further into the row."""
        return _Run(
            self.key, self.prefix, self.first, self.offset + by, self.count, self.stride, self.step
        )

    def source(self, values: Mapping[str, NDArray[Any]]) -> NDArray[Any]:
        """The ``(rows, count)`` values of the run."""
        array = values[self.key]
        if self.prefix is None:
            return array[:, None]
        last = slice(self.first, self.first + (self.count - 1) * self.stride + 1, self.stride)
        index: tuple[slice | int, ...] = (slice(None), *self.prefix, last)
        return array[index]


class FixedLayout:
    """Encoder of a protobuf message whose bytes are the same in every row except its doubles.

    The pieces give the constant bytes (tags, lengths, constant fields), the slots and any
    blocks encoded beforehand; a proto3 parser accepts explicitly encoded default values, so
    every slot is always written.
    :meth:`encode` fills the slots of all rows at once and returns the ``(rows, size)`` bytes:
    the template in every row, then each run of slots that are equally spaced in the row and
    read equally spaced columns of one array (``position_{x,y,z}_m``, a point's x, y, z) as one
    strided assignment.
    """

    def __init__(self, pieces: Iterable[Piece]) -> None:
        template = bytearray()
        slots: list[Slot] = []
        runs: list[_Run] = []
        encoded: list[tuple[int, Encoded]] = []
        for piece in pieces:
            if isinstance(piece, FixedLayout):
                offset = len(template)
                template += piece.template.tobytes()
                slots += piece.slots
                runs += [run.shifted(offset) for run in piece._runs]
                encoded += [(offset + at, block) for at, block in piece._encoded]
            elif isinstance(piece, Encoded):
                encoded.append((len(template), piece))
                template += bytes(piece.size)
            elif isinstance(piece, Slot):
                offset = len(template)
                slots.append(piece)
                template += bytes(8)
                run = runs[-1].extended(piece, offset) if runs else None
                if run is not None:
                    runs[-1] = run
                elif piece.index:
                    runs.append(_Run(piece.key, piece.index[:-1], piece.index[-1], offset))
                else:
                    runs.append(_Run(piece.key, None, 0, offset))
            else:
                template += piece
        self.template: NDArray[np.uint8] = np.frombuffer(bytes(template), dtype=np.uint8)
        self.slots: tuple[Slot, ...] = tuple(slots)
        #: the keys of ``values`` that :meth:`encode` reads
        self.keys = frozenset(slot.key for slot in slots) | {block.key for _, block in encoded}
        self._runs: tuple[_Run, ...] = tuple(runs)
        self._encoded: tuple[tuple[int, Encoded], ...] = tuple(encoded)

    @property
    def size(self) -> int:
        """Encoded length of one message, in bytes."""
        return int(self.template.size)

    def encode(self, values: Mapping[str, NDArray[Any]], n_rows: int) -> NDArray[np.uint8]:
        """Encode ``n_rows`` messages; row r of the result is message r."""
        rows = np.empty((n_rows, self.size), dtype=np.uint8)
        rows[:] = self.template
        if n_rows:
            for run in self._runs:
                # the run's doubles in every row: an unaligned strided view into the bytes
                doubles = np.ndarray(
                    (n_rows, run.count),
                    dtype="<f8",
                    buffer=rows,
                    offset=run.offset,
                    strides=(self.size, run.step),
                )
                doubles[...] = run.source(values)
            for offset, block in self._encoded:
                index: tuple[slice | int, ...] = (slice(None), *block.index)
                rows[:, offset : offset + block.size] = values[block.key][index]
        return rows


@dataclass(frozen=True)
class _Block:
    """Encoded messages of one length: ``rows[j]`` is the payload of the channel's message
    ``index[j]``. A channel's messages are one block (a fixed layout) or several (the scene)."""

    index: NDArray[np.intp]  # increasing
    rows: NDArray[np.uint8]  # (len(index), payload size)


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


#: A ``LinePrimitive.points`` element (field tag, length, Point3) from ``values["p"][row]``.
_TRAIL_POINT = FixedLayout(
    _nested(_number(LinePrimitive, "points"), _fields_of(Point3, "p", "xyz"))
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
    return _tag(number, _LEN) + _varint(len(body)) + body


_STAMP = "stamp"  # the values key of the timestamp fields in _timestamped_items


def _timestamped_items(
    stamps: Sequence[bytes],
    item_number: int,
    items: Sequence[Sequence[Piece]],
    values: Mapping[str, NDArray[Any]],
) -> list[_Block]:
    """Messages made of repeated items (entities, transforms) that all carry the frame time.

    Item k of frame f is the frame's encoded timestamp field ``stamps[f]`` followed by the
    fixed layout ``items[k]`` of row f of ``values``. A stamp's length varies with its value,
    so frames are encoded in groups of equal stamp length, each group by one fixed layout of
    [item tag + length, stamp, item] parts: one block per group.
    """
    item_tag = _tag(item_number, _LEN)
    item_layouts = [FixedLayout(item) for item in items]
    stamp_lengths = np.array([len(stamp) for stamp in stamps], dtype=np.intp)
    blocks: list[_Block] = []
    for stamp_length in np.unique(stamp_lengths).tolist():
        group = np.flatnonzero(stamp_lengths == stamp_length)
        pieces: list[Piece] = []
        for item in item_layouts:
            header = item_tag + _varint(stamp_length + item.size)
            pieces += [header, Encoded(_STAMP, stamp_length), item]
        layout = FixedLayout(pieces)
        group_values = {key: values[key][group] for key in layout.keys - {_STAMP}}
        stamp_bytes = b"".join(stamps[f] for f in group.tolist())
        group_values[_STAMP] = np.frombuffer(stamp_bytes, dtype=np.uint8).reshape(group.size, -1)
        blocks.append(_Block(group, layout.encode(group_values, group.size)))
    return blocks


def _scene_messages(
    log: RunLog, frames: NDArray[np.intp], times_ns: Sequence[int]
) -> tuple[list[_Block], list[_Block]]:
    """The ``/scene`` and ``/tf`` messages at the sample indices ``frames``."""
    n = log.n_quadrotors
    load_p = log.load_position_m[frames]
    load_q = log.load_quaternion_wxyz[frames]
    quad_p = log.quad_position_m[frames]
    quad_q = log.quad_quaternion_wxyz[frames]
    load_attach = load_p[:, None, :] + _rotate(load_q[:, None, :], log.load_attachment_m[None])
    quad_attach = quad_p + _rotate(quad_q, np.asarray(log.quad_attachment_m)[None])
    trail = max(2, int(round(TRAIL_S * _frame_rate(log, frames))) + 1)  # points per trail
    trail_bytes = trail * _TRAIL_POINT.size
    values: dict[str, NDArray[Any]] = {
        "load_p": load_p,
        "load_q": load_q[..., _XYZW],  # foxglove order
        "quad_p": quad_p,
        "quad_q": quad_q[..., _XYZW],
        "cable": np.stack([load_attach, quad_attach], axis=2),  # (F, n, 2 ends, 3)
        "cable_rgba": _cable_colors(log.cable_tension_N[frames]),  # (F, n, 4)
        "load_trail": _trail_points(load_p, trail),  # (F, trail_bytes)
        "quad_trail": _trail_points(quad_p, trail),  # (F, n, trail_bytes)
    }

    cable_line = LinePrimitive(type=LinePrimitive.LINE_STRIP, pose=_IDENTITY, thickness=0.015)
    color_number = _number(LinePrimitive, "color")
    entities: list[list[Piece]] = [[_load_entity(log).SerializeToString()]]
    entities += [
        [_quadrotor_entity(i, float(log.rotor_arm_m)).SerializeToString()] for i in range(n)
    ]
    for i in range(n):
        dynamic = _point_list("cable", 2, i) + _nested(
            color_number, _fields_of(Color, "cable_rgba", "rgba", i)
        )
        entities.append(_line_entity(f"cable_{i}", cable_line, dynamic))
    load_line = LinePrimitive(pose=_IDENTITY, thickness=0.01, color=_LOAD_TRAIL_COLOR)
    load_trail = [Encoded("load_trail", trail_bytes)]
    entities.append(_line_entity("trail_load", load_line, load_trail))
    quad_line = LinePrimitive(pose=_IDENTITY, thickness=0.01, color=_QUAD_TRAIL_COLOR)
    for i in range(n):
        quad_trail = [Encoded("quad_trail", trail_bytes, (i,))]
        entities.append(_line_entity(f"trail_quad_{i}", quad_line, quad_trail))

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
        transforms.append(transform)

    assert _number(SceneEntity, "timestamp") == _number(FrameTransform, "timestamp")
    stamps = [_timestamp_field(_number(SceneEntity, "timestamp"), ns) for ns in times_ns]
    scene = _timestamped_items(stamps, _number(SceneUpdate, "entities"), entities, values)
    tf = _timestamped_items(stamps, _number(FrameTransforms, "transforms"), transforms, values)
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
        quad_euler_deg=np.degrees(
            matrices_to_euler(quaternions_to_matrices(np.asarray(log.quad_quaternion_wxyz)))
        ),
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
    blocks: list[_Block]  # the payloads, covering every message once

    def payload_sizes(self) -> NDArray[np.int64]:
        """Length of each message's payload, in bytes."""
        sizes = np.full(self.times_ns.size, -1, dtype=np.int64)
        for block in self.blocks:
            sizes[block.index] = block.rows.shape[1]
        assert np.all(sizes >= 0), f"{self.topic}: messages without a payload"
        return sizes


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
        block = _Block(np.arange(times_ns.size, dtype=np.intp), rows)
        schema = spec.file_descriptor_set()
        channels.append(_Channel(topic, spec.full_name, schema, times_ns, [block]))

    frames = scene_sample_indices(log.t_s, scene_rate_hz)
    frame_ns = sample_ns[frames]
    scene, tf = _scene_messages(log, frames, frame_ns.tolist())
    scene_schema = build_file_descriptor_set(SceneUpdate).SerializeToString()
    tf_schema = build_file_descriptor_set(FrameTransforms).SerializeToString()
    channels.append(
        _Channel("/scene", SceneUpdate.DESCRIPTOR.full_name, scene_schema, frame_ns, scene)
    )
    channels.append(_Channel("/tf", FrameTransforms.DESCRIPTOR.full_name, tf_schema, frame_ns, tf))
    from slcli.outputs.mcap.terrain_scene import (  # issue 7: terrain mesh
        TOPIC,
        terrain_scene_messages,
    )

    terrain = terrain_scene_messages(log, frame_ns)
    if terrain is not None:
        times, rows = terrain
        block = _Block(np.arange(times.size, dtype=np.intp), rows)
        channels.append(
            _Channel(TOPIC, SceneUpdate.DESCRIPTOR.full_name, scene_schema, times, [block])
        )
    return channels


# ----------------------------------------------------------------------------------------------
# MCAP file: mcap.records for its structure, the chunks' message records built in bulk
# ----------------------------------------------------------------------------------------------
#
# The file is laid out exactly as mcap.writer.Writer(chunk_size=CHUNK_SIZE,
# compression=COMPRESSION) lays it out (its zstd at ZSTD_LEVEL rather than its default 3) when
# it is given the schemas and channels, the metadata, then the messages in log-time order:
# tests/test_mcap_log.py compares the bytes with the Writer's. Only the Writer's per-message work
# (~4 us a message, most of the old write time) is replaced: the record offsets of all messages
# follow from their payload sizes and log-time order (a cumulative sum), so a chunk's Message
# records are laid out with numpy, a whole header array or payload block at a time, and its
# message indexes come from the same offsets.

#: The fixed leading fields of a Message record (as mcap.records.Message.write writes them),
#: packed: opcode and body length (as every record), channel id, sequence, log and publish time.
#: The payload follows.
_MESSAGE_HEADER = np.dtype(
    [
        ("opcode", "u1"),
        ("length", "<u8"),
        ("channel_id", "<u2"),
        ("sequence", "<u4"),
        ("log_time", "<u8"),
        ("publish_time", "<u8"),
    ]
)
_RECORD_PREFIX = 1 + 8  # the opcode and body length that start every record


class _ChunkBuilder:
    """The Message records of every channel in file order (log time, ties in channel order),
    after a prefix, assembled chunk by chunk: :meth:`chunk` lays the records of a chunk out in
    a scratch buffer, in one row scatter per header array and payload block (so the data is
    still in cache for the CRC and the compression).

    Channel k has id k + 1, a message's sequence number is its index in its channel, and its
    publish time is its log time. The arrays have one entry per record, in file order.
    """

    def __init__(self, channels: Sequence[_Channel], prefix: bytes) -> None:
        counts = [c.times_ns.size for c in channels]
        times = np.concatenate([c.times_ns for c in channels]).astype(np.int64)
        order = np.argsort(times, kind="stable")  # file position -> message (all channels)
        position = np.empty_like(order)  # message -> file position
        position[order] = np.arange(order.size)
        payload_sizes = np.concatenate([c.payload_sizes() for c in channels])[order]
        record_sizes = _MESSAGE_HEADER.itemsize + payload_sizes
        self.ends = len(prefix) + np.cumsum(record_sizes)  # offset just past each record
        self.starts = self.ends - record_sizes  # offset of each record (the prefix at 0)
        self.log_times = times[order]
        #: by channel, the file position of each of its messages
        self.positions = np.split(position, np.cumsum(counts)[:-1])
        self.prefix = np.frombuffer(prefix, dtype=np.uint8)

        headers = np.empty(order.size, dtype=_MESSAGE_HEADER)
        headers["opcode"] = Opcode.MESSAGE
        headers["length"] = record_sizes - _RECORD_PREFIX
        headers["channel_id"] = np.repeat(np.arange(1, len(channels) + 1), counts)[order]
        headers["sequence"] = np.concatenate([np.arange(n) for n in counts])[order]
        headers["log_time"] = headers["publish_time"] = times[order]
        # what chunk() lays out: (file positions of the rows, offset of each row, rows)
        header_rows = headers.view(np.uint8).reshape(order.size, headers.itemsize)
        self._parts = [(np.arange(order.size), self.starts, header_rows)]
        for channel, positions in zip(channels, self.positions, strict=True):
            for block in channel.blocks:
                block_positions = positions[block.index]
                assert np.all(np.diff(block_positions) > 0), "block indices must increase"
                payload_starts = self.starts[block_positions] + _MESSAGE_HEADER.itemsize
                self._parts.append((block_positions, payload_starts, block.rows))
        self._scratch = np.empty(0, dtype=np.uint8)
        self._windows: dict[int, NDArray[np.uint8]] = {}

    def chunk_ranges(self, chunk_size: int) -> list[tuple[int, int]]:
        """Records ``[first, stop)`` of each chunk, split as mcap.writer.Writer splits: a chunk
        is closed after the record that takes it past ``chunk_size`` bytes (prefix included)."""
        ranges = []
        first, begin = 0, 0
        while first < self.ends.size:
            past = int(np.searchsorted(self.ends, begin + chunk_size, side="right"))
            stop = min(past + 1, self.ends.size)
            ranges.append((first, stop))
            first, begin = stop, int(self.ends[stop - 1])
        return ranges

    def begin(self, first: int) -> int:
        """Offset in the record stream of the chunk starting at record ``first`` (the first
        chunk holds the prefix)."""
        return int(self.ends[first - 1]) if first else 0

    def chunk(self, first: int, stop: int) -> memoryview:
        """The uncompressed data of the chunk of records ``[first, stop)``; valid until the
        next call."""
        begin, end = self.begin(first), int(self.ends[stop - 1])
        if self._scratch.size < end - begin:
            self._scratch = np.empty(end - begin, dtype=np.uint8)
            self._windows.clear()
        if first == 0:
            self._scratch[: self.prefix.size] = self.prefix
        for positions, offsets, rows in self._parts:
            lo, hi = np.searchsorted(positions, [first, stop]).tolist()
            if hi > lo:
                self._scatter(offsets[lo:hi] - begin, rows[lo:hi])
        return self._scratch.data[: end - begin]

    def _scatter(self, offsets: NDArray[np.int64], rows: NDArray[np.uint8]) -> None:
        """``scratch[offsets[j] : offsets[j] + width] = rows[j]`` for every row j, in one
        assignment: through a view of the scratch buffer whose row o is the ``width`` bytes
        from offset o (rows that overlap, hence ``as_strided``). The ranges written must not
        overlap one another; offsets must be non-negative (indexing checks the upper bound)."""
        width = rows.shape[1]
        windows = self._windows.get(width)
        if windows is None:
            shape = (self._scratch.size - width + 1, width)
            windows = self._windows[width] = as_strided(self._scratch, shape, strides=(1, 1))
        windows[offsets] = rows

    def channel_message_counts(self) -> dict[int, int]:
        """Message count by channel id, in order of first appearance (as the Writer counts)."""
        present = [(p[0], k, p.size) for k, p in enumerate(self.positions, start=1) if p.size]
        return {channel_id: count for _, channel_id, count in sorted(present)}

    def message_indexes(self, first: int, stop: int) -> tuple[bytes, dict[int, int]]:
        """The MessageIndex records of the chunk of records ``[first, stop)``, and the offset of
        each channel's record in the returned bytes.

        As mcap.writer.Writer: one record per channel present, in order of first appearance,
        listing (log time, offset in the chunk's uncompressed data) of its messages in chunk
        order (the layout of mcap.records.MessageIndex.write).
        """
        begin = self.begin(first)
        present = []
        for channel_id, positions in enumerate(self.positions, start=1):
            lo, hi = np.searchsorted(positions, [first, stop]).tolist()
            if hi > lo:
                present.append((int(positions[lo]), channel_id, positions[lo:hi]))
        parts: list[bytes] = []
        where: dict[int, int] = {}
        offset = 0
        for _, channel_id, positions in sorted(present, key=lambda item: item[0]):
            pairs = np.empty((positions.size, 2), dtype="<u8")  # (log time, offset) entries
            pairs[:, 0] = self.log_times[positions]
            pairs[:, 1] = self.starts[positions] - begin
            entries = pairs.tobytes()
            head = struct.pack(
                "<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(entries), channel_id, len(entries)
            )
            where[channel_id] = offset
            parts += [head, entries]
            offset += len(head) + len(entries)
        return b"".join(parts), where


def _records(*records: McapRecord) -> bytes:
    """The serialized records, back to back."""
    builder = RecordBuilder()
    for record in records:
        record.write(builder)
    return bytes(builder.end())


Compressor = Callable[[memoryview], tuple[str, bytes]]
"""A chunk's data -> its compression name (as recorded in the Chunk record), compressed data."""


def _compressor() -> Compressor:
    """The chunk compression of a file (``COMPRESSION``; one zstd context for all chunks)."""
    if COMPRESSION == CompressionType.ZSTD:
        context = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
        return lambda data: ("zstd", context.compress(data))
    if COMPRESSION == CompressionType.LZ4:
        return lambda data: ("lz4", bytes(lz4.frame.compress(data)))
    if COMPRESSION == CompressionType.NONE:
        return lambda data: ("", bytes(data))
    raise ValueError(f"unsupported chunk compression {COMPRESSION}")


def _write_chunk(
    stream: BinaryIO, records: _ChunkBuilder, first: int, stop: int, compress: Compressor
) -> ChunkIndex:
    """Write the Chunk of records ``[first, stop)`` and its MessageIndex records; return the
    ChunkIndex of the summary."""
    uncompressed = records.chunk(first, stop)
    compression, compressed = compress(uncompressed)
    chunk = Chunk(
        compression=compression,
        data=compressed,
        message_start_time=int(records.log_times[first]),  # log times are in file order
        message_end_time=int(records.log_times[stop - 1]),
        uncompressed_crc=zlib.crc32(uncompressed),
        uncompressed_size=len(uncompressed),
    )
    chunk_start = stream.tell()
    chunk_record = _records(chunk)
    stream.write(chunk_record)
    indexes, where = records.message_indexes(first, stop)
    indexes_start = stream.tell()
    stream.write(indexes)
    return ChunkIndex(
        message_start_time=chunk.message_start_time,
        message_end_time=chunk.message_end_time,
        chunk_start_offset=chunk_start,
        chunk_length=len(chunk_record),
        message_index_offsets={k: indexes_start + offset for k, offset in where.items()},
        message_index_length=len(indexes),
        compression=compression,
        compressed_size=len(compressed),
        uncompressed_size=chunk.uncompressed_size,
    )


def _statistics(records: _ChunkBuilder, **counts: int) -> Statistics:
    """Statistics of the messages and the given record counts."""
    times = records.log_times
    return Statistics(
        message_count=int(times.size),
        channel_message_counts=records.channel_message_counts(),
        message_start_time=int(times[0]) if times.size else 0,
        message_end_time=int(times[-1]) if times.size else 0,
        **counts,
    )


def _write_summary(stream: BinaryIO, groups: Sequence[tuple[Opcode, Sequence[McapRecord]]]) -> None:
    """Write the summary section (the groups, then a SummaryOffset per group), the footer and the
    closing magic."""
    summary_start = stream.tell()
    builder = RecordBuilder()
    offsets = []
    for opcode, group in groups:
        group_start = builder.count
        for record in group:
            record.write(builder)
        offsets.append(
            SummaryOffset(opcode, summary_start + group_start, builder.count - group_start)
        )
    summary_offset_start = summary_start + builder.count
    for offset in offsets:
        offset.write(builder)
    summary = builder.end()
    # the footer's CRC covers the summary section and the footer's fields before the CRC
    footer_fields = struct.pack(
        "<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start
    )
    crc = zlib.crc32(footer_fields, zlib.crc32(summary))
    stream.write(summary)
    stream.write(_records(Footer(summary_start, summary_offset_start, crc)))
    stream.write(MCAP0_MAGIC)


def _write_mcap(
    stream: BinaryIO, channels: Sequence[_Channel], metadata: Mapping[str, dict[str, str]]
) -> None:
    """Write the MCAP file of ``channels`` and ``metadata`` records (see the section comment)."""
    schemas = [
        Schema(id=k, name=c.schema_name, encoding="protobuf", data=c.schema_data)
        for k, c in enumerate(channels, start=1)
    ]
    channel_records = [
        Channel(id=k, topic=c.topic, message_encoding="protobuf", schema_id=k, metadata={})
        for k, c in enumerate(channels, start=1)
    ]
    # the Writer puts the schemas and channels, as registered, at the head of the first chunk
    prefix = _records(*(r for pair in zip(schemas, channel_records, strict=True) for r in pair))
    records = _ChunkBuilder(channels, prefix)

    stream.write(MCAP0_MAGIC)
    stream.write(_records(Header(profile="", library=f"slcli {__version__}; {LIBRARY_IDENTIFIER}")))
    metadata_indexes = []
    for name, data in metadata.items():
        metadata_record = _records(Metadata(name=name, metadata=data))
        metadata_indexes.append(MetadataIndex(stream.tell(), len(metadata_record), name))
        stream.write(metadata_record)
    compress = _compressor()
    chunk_indexes = [
        _write_chunk(stream, records, first, stop, compress)
        for first, stop in records.chunk_ranges(CHUNK_SIZE)
    ]
    stream.write(_records(DataEnd(data_section_crc=0)))  # as the Writer: no data section CRC
    statistics = _statistics(
        records,
        schema_count=len(schemas),
        channel_count=len(channel_records),
        attachment_count=0,
        metadata_count=len(metadata_indexes),
        chunk_count=len(chunk_indexes),
    )
    _write_summary(
        stream,
        [
            (Opcode.SCHEMA, schemas),
            (Opcode.CHANNEL, channel_records),
            (Opcode.STATISTICS, [statistics]),
            (Opcode.CHUNK_INDEX, chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, []),
            (Opcode.METADATA_INDEX, metadata_indexes),
        ],
    )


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
    metadata = {"config": {"yaml": config_yaml}, "run": dict(run_metadata)}
    with atomic_path(path) as tmp, open(tmp, "wb") as stream:
        _write_mcap(stream, channels, metadata)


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
