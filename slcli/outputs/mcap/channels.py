"""The slcli time-series channels: message specs (schema and layout from one spec) and values.

============  ========================  ========================================================
topic         schema                    rate
============  ========================  ========================================================
/load         slcli.LoadState           every log sample
/quadrotors   slcli.QuadrotorArray      every log sample (``quadrotors[i]`` = quadrotor i)
/control      slcli.WrenchCommand       every log sample
/separation   slcli.Separation          every log sample (``distance_m`` in ``RunLog.pairs`` order)
/allocation   slcli.AllocationStatus    once per allocation event (``RunLog.alloc_t_s``)
/wind         slcli.WindVelocity        every log sample, runs with wind only
============  ========================  ========================================================

All fields are ``double`` scalars named with their SI unit (``/load.position_x_m``), so Foxglove
plot paths read well; integer and boolean quantities of ``/allocation`` (status, iterations,
failed as 0/1) are doubles too. ``timestamp_s`` (field 1 of every message) is the sample time.
Vectors are in the world frame except the body rates (``angular_velocity_*``) and the load
moment (``moment_*_Nm``), which are body-frame; angles are in degrees (ZYX roll, pitch, yaw).
Log and publish times are the sample times in integer nanoseconds, made strictly increasing per
channel.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from google.protobuf.descriptor_pb2 import (
    FieldDescriptorProto,
    FileDescriptorProto,
    FileDescriptorSet,
)
from numpy.typing import ArrayLike, NDArray

from slcli.model.rotation import matrices_to_euler, quaternions_to_matrices
from slcli.outputs.mcap.encoder import (
    Block,
    FixedLayout,
    Piece,
    Slot,
    double_field,
    nested_field,
    packed_field,
)
from slcli.sim.runlog import RunLog


@dataclass
class Channel:
    """A channel of the file with its encoded messages."""

    topic: str
    schema_name: str
    schema_data: bytes  # serialized FileDescriptorSet
    times_ns: NDArray[np.int64]
    blocks: list[Block]  # the payloads, covering every message once

    def payload_sizes(self) -> NDArray[np.int64]:
        """Length of each message's payload, in bytes."""
        sizes = np.full(self.times_ns.size, -1, dtype=np.int64)
        for block in self.blocks:
            sizes[block.index] = block.rows.shape[1]
        assert np.all(sizes >= 0), f"{self.topic}: messages without a payload"
        return sizes


@dataclass(frozen=True)
class Field:
    """A field of an slcli message; field numbers follow the declaration order from 1.

    Exactly one of: ``slot`` (a ``double``), ``repeated`` (a packed ``repeated double``, one
    value per column of ``values[repeated]``) or ``message`` (a ``repeated`` nested message, one
    per element of axis 1 of its arrays, whose slot indices are relative to that element).
    """

    name: str
    slot: Slot | None = None
    repeated: str = ""
    message: MessageSpec | None = None


@dataclass(frozen=True)
class MessageSpec:
    name: str
    fields: tuple[Field, ...]

    @property
    def full_name(self) -> str:
        return f"slcli.{self.name}"

    def pieces(self, counts: Mapping[str, int], prefix: tuple[int, ...] = ()) -> list[Piece]:
        """Layout of this message; ``counts`` gives the element count of each repeated field."""
        pieces: list[Piece] = []
        for number, field in enumerate(self.fields, start=1):
            if field.slot is not None:
                pieces += double_field(number, Slot(field.slot.key, prefix + field.slot.index))
            elif field.message is not None:
                for element in range(counts[field.name]):
                    body = field.message.pieces(counts, prefix + (element,))
                    pieces += nested_field(number, body)
            else:
                slots = [Slot(field.repeated, prefix + (k,)) for k in range(counts[field.name])]
                pieces += packed_field(number, slots)
        return pieces

    def file_descriptor_set(self) -> bytes:
        """Serialized ``FileDescriptorSet`` of a proto3 file holding this message and its parts."""
        file = FileDescriptorProto(
            name=f"slcli/{self.name}.proto", package="slcli", syntax="proto3"
        )
        done: set[str] = set()

        def add(spec: MessageSpec) -> None:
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


def _scalar(name: str, key: str, *index: int) -> Field:
    return Field(name, slot=Slot(key, index))


def _components(prefix: str, unit: str, key: str, labels: Sequence[str] = "xyz") -> list[Field]:
    """``{prefix}_{label}_{unit}`` fields reading successive columns of ``values[key]``."""
    suffix = f"_{unit}" if unit else ""
    return [_scalar(f"{prefix}_{label}{suffix}", key, i) for i, label in enumerate(labels)]


def _angles(prefix: str, key: str) -> list[Field]:
    return [
        _scalar(f"{prefix}{name}_deg", key, i) for i, name in enumerate(("roll", "pitch", "yaw"))
    ]


_TIMESTAMP = _scalar("timestamp_s", "t_s")

LOAD_STATE = MessageSpec(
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

QUADROTOR = MessageSpec(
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

QUADROTOR_ARRAY = MessageSpec(
    "QuadrotorArray", (_TIMESTAMP, Field("quadrotors", message=QUADROTOR))
)

WRENCH_COMMAND = MessageSpec(
    "WrenchCommand",
    (
        _TIMESTAMP,
        *(_scalar(f"force_{axis}_N", "wrench_command", i) for i, axis in enumerate("xyz")),
        *(_scalar(f"moment_{axis}_Nm", "wrench_command", 3 + i) for i, axis in enumerate("xyz")),
    ),
)

SEPARATION = MessageSpec(
    "Separation",
    (
        _TIMESTAMP,
        Field("distance_m", repeated="separation_m"),
        _scalar("min_distance_m", "min_separation_m"),
        _scalar("safety_distance_m", "safety_distance_m"),
    ),
)

ALLOCATION_STATUS = MessageSpec(
    "AllocationStatus",
    (
        _scalar("timestamp_s", "alloc_t_s"),
        _scalar("status", "qp_status"),
        _scalar("iterations", "qp_iterations"),
        _scalar("solve_time_us", "qp_solve_time_us"),
        _scalar("failed", "qp_failed"),
    ),
)

WIND_VELOCITY = MessageSpec(
    "WindVelocity", (_TIMESTAMP, *_components("velocity", "mps", "wind_velocity_mps"))
)


def log_times_ns(t_s: ArrayLike) -> NDArray[np.int64]:
    """Nanosecond times, rounded, then bumped by 1 ns where needed to be strictly increasing."""
    t = np.asarray(t_s, dtype=np.float64)
    if t.size and (not np.all(np.isfinite(t)) or t.min() < 0.0):
        raise ValueError("log times must be finite and non-negative")
    ns = np.round(t * 1e9).astype(np.int64)
    steps = np.arange(ns.size, dtype=np.int64)
    return np.maximum.accumulate(ns - steps) + steps


def sample_values(log: RunLog) -> dict[str, NDArray[Any]]:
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


def sample_channels(log: RunLog, sample_ns: NDArray[np.int64]) -> list[Channel]:
    """The time-series channels of ``log`` (sample times ``sample_ns``), in file order: five,
    and ``/wind`` (the air velocity at the load, world frame) when the run had wind."""
    values = sample_values(log)
    counts = {"quadrotors": log.n_quadrotors, "distance_m": values["separation_m"].shape[1]}
    channels = []
    topics = [
        ("/load", LOAD_STATE, sample_ns),
        ("/quadrotors", QUADROTOR_ARRAY, sample_ns),
        ("/control", WRENCH_COMMAND, sample_ns),
        ("/separation", SEPARATION, sample_ns),
        ("/allocation", ALLOCATION_STATUS, log_times_ns(log.alloc_t_s)),
    ]
    if log.wind_velocity_mps is not None:
        topics.append(("/wind", WIND_VELOCITY, sample_ns))
    for topic, spec, times_ns in topics:
        rows = FixedLayout(spec.pieces(counts)).encode(values, times_ns.size)
        block = Block(np.arange(times_ns.size, dtype=np.intp), rows)
        schema = spec.file_descriptor_set()
        channels.append(Channel(topic, spec.full_name, schema, times_ns, [block]))
    return channels
