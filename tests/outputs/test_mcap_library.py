"""The hand-written MCAP writer against the libraries, on random logs (hypothesis).

slcli encodes protobuf messages and MCAP records with its own vectorised code (the library
writer, ``mcap.writer.Writer`` plus one protobuf ``SerializeToString`` per message, costs more
than 10 % of a nominal run: ``benchmarks/mcap_writer_cost.py``). These properties keep it honest:

- every message of every channel, decoded by the ``protobuf`` library with a message class built
  from the schema slcli stores, equals field by field the message the library builds from the
  same values (doubles compared bit for bit; the scene's messages are those of the benchmark's
  library writer, ``library_scene``);
- every file, read back by ``mcap``'s readers with CRC validation on, has a consistent summary
  (statistics, chunk and message indexes, summary CRC) and every message decodes;
- every file is byte for byte what ``mcap.writer.Writer`` writes from the same payloads.

Random logs: 1 to 6 quadrotors, 1 to 40 samples at random rates and start times, 0 to 12
allocation events, random scene rates, chunk sizes and compressions; the time-series values are
any doubles (NaN, infinities, -0.0, subnormals), the scene's inputs are finite.
"""

from __future__ import annotations

import io
import math
import struct
import tempfile
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import lz4.frame
import mcap.writer
import numpy as np
import pytest
import zstandard
from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from google.protobuf.message import Message as ProtoMessage
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer
from mcap_protobuf.decoder import DecoderFactory

from benchmarks.mcap_writer_cost import library_scene
from slcli import __version__
from slcli.model.rotation import matrices_to_euler, quaternions_to_matrices
from slcli.outputs.mcap import container, write_run_mcap
from slcli.outputs.mcap.channels import Channel, log_times_ns, sample_channels
from slcli.outputs.mcap.scene import (
    scene_channels,
)
from slcli.sim.runlog import RunLog, quadrotor_pairs

CONFIG_YAML = "scenario: random\n"
RUN_METADATA = {"scenario": "random", "status": "ok"}
#: degrees() of random doubles near the largest overflows to inf (as it would in a run)
pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered in degrees:RuntimeWarning")
PROPERTY = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# ----------------------------------------------------------------------------------------------
# random run logs
# ----------------------------------------------------------------------------------------------

ANY_DOUBLE = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)


ANY_TEAM = st.integers(1, 6)
ANY_ALLOCATIONS = st.sampled_from([0, 1, 2, 5, 12])
#: log shapes of the file-level properties: any, and the edge of one quadrotor (no pairs) and
#: no allocation event (an empty /allocation channel)
SHAPES = {
    "any": {},
    "one_quadrotor_no_allocations": {"quadrotors": st.just(1), "allocations": st.just(0)},
}


@st.composite
def run_logs(
    draw: st.DrawFn,
    quadrotors: st.SearchStrategy[int] = ANY_TEAM,
    allocations: st.SearchStrategy[int] = ANY_ALLOCATIONS,
) -> RunLog:
    """A RunLog of random size, times and values (no terrain)."""
    n = draw(quadrotors)
    n_samples = draw(st.integers(1, 40))
    rate_hz = draw(st.floats(1.0, 1000.0))
    t_s = draw(st.floats(0.0, 100.0)) + np.arange(n_samples) / rate_hz
    n_alloc = draw(allocations)

    def values(*shape: int) -> np.ndarray:
        return draw(arrays(np.float64, shape, elements=ANY_DOUBLE))

    def finite(*shape: int, bound: float = 50.0) -> np.ndarray:
        return draw(arrays(np.float64, shape, elements=st.floats(-bound, bound)))

    def unit_quaternions(*shape: int) -> np.ndarray:
        q = finite(*shape, 4, bound=1.0) + np.array([1e-3, 0.0, 0.0, 0.0])
        return q / np.linalg.norm(q, axis=-1, keepdims=True)

    ints = st.integers(-(2**53), 2**53)  # exact as doubles
    pairs = len(quadrotor_pairs(n))
    return RunLog(
        t_s=t_s,
        load_position_m=finite(n_samples, 3),
        load_velocity_mps=values(n_samples, 3),
        load_quaternion_wxyz=unit_quaternions(n_samples),
        load_angular_velocity_radps=values(n_samples, 3),
        load_acceleration_mps2=values(n_samples, 3),
        load_euler_rad=values(n_samples, 3),
        desired_position_m=values(n_samples, 3),
        desired_velocity_mps=values(n_samples, 3),
        desired_acceleration_mps2=values(n_samples, 3),
        desired_euler_rad=values(n_samples, 3),
        position_error_m=values(n_samples, 3),
        attitude_error_rad=values(n_samples),
        quad_position_m=finite(n_samples, n, 3),
        quad_velocity_mps=values(n_samples, n, 3),
        quad_quaternion_wxyz=unit_quaternions(n_samples, n),
        quad_angular_velocity_radps=values(n_samples, n, 3),
        rotor_speed_radps=values(n_samples, n, 4),
        thrust_N=values(n_samples, n),
        cable_tension_N=np.maximum(finite(n_samples, n, bound=5.0), 0.0),  # 0: slack
        cable_stretch_m=values(n_samples, n),
        cable_force_on_load_N=values(n_samples, n, 3),
        wrench_command=values(n_samples, 6),
        allocated_force_N=values(n_samples, n, 3),
        separation_m=values(n_samples, pairs),
        alloc_t_s=np.sort(draw(arrays(np.float64, n_alloc, elements=st.floats(0.0, 200.0)))),
        qp_status=draw(arrays(np.int64, n_alloc, elements=ints)),
        qp_iterations=draw(arrays(np.int64, n_alloc, elements=ints)),
        qp_solve_time_us=values(n_alloc),
        qp_failed=draw(arrays(np.bool_, n_alloc)),
        load_size_m=np.abs(finite(3, bound=3.0)),
        load_attachment_m=finite(n, 3, bound=1.0),
        quad_attachment_m=finite(n, 3, bound=0.2),
        cable_length_m=np.abs(finite(n, bound=5.0)),
        rotor_arm_m=draw(st.floats(0.05, 1.0)),
        safety_distance_m=draw(ANY_DOUBLE),
    )


SCENE_RATES_HZ = st.floats(0.5, 200.0)

# ----------------------------------------------------------------------------------------------
# the reference: the same messages built with the protobuf library
# ----------------------------------------------------------------------------------------------


def _named(names: Sequence[str], columns: np.ndarray, suffix: str = "") -> dict[str, Any]:
    """{name + suffix: column} for the last axis of ``columns``."""
    return {f"{name}{suffix}": columns[..., k] for k, name in enumerate(names)}


def _xyz(prefix: str, unit: str, array: np.ndarray) -> dict[str, Any]:
    return _named([f"{prefix}_{axis}" for axis in "xyz"], array, f"_{unit}")


def _angles_deg(prefix: str, angles_rad: np.ndarray) -> dict[str, Any]:
    return _named([f"{prefix}{name}" for name in ("roll", "pitch", "yaw")], angles_rad, "_deg")


def _load_fields(log: RunLog) -> dict[str, Any]:
    """LoadState, in field-number order, each entry a column over the samples."""
    return {
        "timestamp_s": log.t_s,
        **_xyz("position", "m", log.load_position_m),
        **_xyz("velocity", "mps", log.load_velocity_mps),
        **_named([f"quaternion_{c}" for c in "wxyz"], log.load_quaternion_wxyz),
        **_angles_deg("", np.degrees(log.load_euler_rad)),
        **_named(
            [f"angular_velocity_{c}" for c in "pqr"], log.load_angular_velocity_radps, "_radps"
        ),
        **_xyz("acceleration", "mps2", log.load_acceleration_mps2),
        **_xyz("desired_position", "m", log.desired_position_m),
        **_xyz("desired_velocity", "mps", log.desired_velocity_mps),
        **_xyz("desired_acceleration", "mps2", log.desired_acceleration_mps2),
        **_angles_deg("desired_", np.degrees(log.desired_euler_rad)),
        **_xyz("position_error", "m", log.position_error_m),
        "attitude_error_deg": np.degrees(log.attitude_error_rad),
    }


def _quadrotor_fields(log: RunLog, i: int) -> dict[str, Any]:
    """Quadrotor i, in field-number order (Euler angles from its quaternion, eq. 3)."""
    q = log.quad_quaternion_wxyz[:, i]
    return {
        **_xyz("position", "m", log.quad_position_m[:, i]),
        **_xyz("velocity", "mps", log.quad_velocity_mps[:, i]),
        **_named([f"quaternion_{c}" for c in "wxyz"], q),
        **_angles_deg("", np.degrees(matrices_to_euler(quaternions_to_matrices(q)))),
        **_named(
            [f"angular_velocity_{c}" for c in "pqr"],
            log.quad_angular_velocity_radps[:, i],
            "_radps",
        ),
        **_named([f"rotor_speed_{k}" for k in "1234"], log.rotor_speed_radps[:, i], "_radps"),
        "thrust_N": log.thrust_N[:, i],
        "cable_tension_N": log.cable_tension_N[:, i],
        "cable_stretch_m": log.cable_stretch_m[:, i],
        **_xyz("cable_force", "N", log.cable_force_on_load_N[:, i]),
        **_xyz("allocated_force", "N", log.allocated_force_N[:, i]),
    }


def _row(fields: dict[str, Any], r: int) -> dict[str, float]:
    return {name: float(column[r]) for name, column in fields.items()}


def _message_class(schema_data: bytes, name: str) -> type[ProtoMessage]:
    """The protobuf library's message class for ``name`` from a serialized FileDescriptorSet."""
    pool = descriptor_pool.DescriptorPool()
    for file in FileDescriptorSet.FromString(schema_data).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def _sample_messages(log: RunLog, classes: dict[str, type[ProtoMessage]]) -> dict[str, list[Any]]:
    """The library-built messages of the five time-series channels."""
    n_samples, n = log.t_s.size, log.n_quadrotors
    load, control = (
        _load_fields(log),
        _named(
            [f"force_{c}_N" for c in "xyz"] + [f"moment_{c}_Nm" for c in "xyz"], log.wrench_command
        ),
    )
    quads = [_quadrotor_fields(log, i) for i in range(n)]
    quadrotor = classes["/quadrotors"]().quadrotors.add().__class__
    separation = np.asarray(log.separation_m).reshape(n_samples, -1)
    min_separation = separation.min(axis=1) if separation.shape[1] else np.full(n_samples, np.nan)
    alloc = {
        "timestamp_s": log.alloc_t_s,
        "status": log.qp_status.astype(float),
        "iterations": log.qp_iterations.astype(float),
        "solve_time_us": log.qp_solve_time_us,
        "failed": log.qp_failed.astype(float),
    }
    return {
        "/load": [classes["/load"](**_row(load, r)) for r in range(n_samples)],
        "/quadrotors": [
            classes["/quadrotors"](
                timestamp_s=float(log.t_s[r]),
                quadrotors=[quadrotor(**_row(quads[i], r)) for i in range(n)],
            )
            for r in range(n_samples)
        ],
        "/control": [
            classes["/control"](timestamp_s=float(log.t_s[r]), **_row(control, r))
            for r in range(n_samples)
        ],
        "/separation": [
            classes["/separation"](
                timestamp_s=float(log.t_s[r]),
                distance_m=separation[r].tolist(),
                min_distance_m=float(min_separation[r]),
                safety_distance_m=float(log.safety_distance_m),
            )
            for r in range(n_samples)
        ],
        "/allocation": [
            classes["/allocation"](**_row(alloc, r)) for r in range(log.alloc_t_s.size)
        ],
    }


#: The slcli schemas: field names in field-number order (numbers 1, 2, ...), all doubles except
#: the repeated nested ``quadrotors`` and the packed ``distance_m``.
def _expected_schema_fields(log: RunLog) -> dict[str, list[str]]:
    return {
        "/load": list(_load_fields(log)),
        "/quadrotors": ["timestamp_s", "quadrotors"],
        "/control": ["timestamp_s"]
        + [f"force_{c}_N" for c in "xyz"]
        + [f"moment_{c}_Nm" for c in "xyz"],
        "/separation": ["timestamp_s", "distance_m", "min_distance_m", "safety_distance_m"],
        "/allocation": ["timestamp_s", "status", "iterations", "solve_time_us", "failed"],
    }


def _same_double(a: float, b: float) -> bool:
    """Bit for bit (so -0.0 differs from 0.0), any NaN equal to any NaN."""
    return (math.isnan(a) and math.isnan(b)) or struct.pack("<d", a) == struct.pack("<d", b)


def assert_same_fields(got: Any, want: Any, path: str) -> None:
    """``got`` and ``want`` have the same schema and, field by field, the same values."""
    got_fields, want_fields = got.DESCRIPTOR.fields, want.DESCRIPTOR.fields
    assert [(f.name, f.number, f.type) for f in got_fields] == [
        (f.name, f.number, f.type) for f in want_fields
    ], path
    for field in got_fields:
        where = f"{path}.{field.name}"
        a, b = getattr(got, field.name), getattr(want, field.name)
        if field.is_repeated:
            assert len(a) == len(b), where
            pairs = list(zip(a, b, strict=True))
        else:
            if field.type == FieldDescriptor.TYPE_MESSAGE:
                assert got.HasField(field.name) == want.HasField(field.name), where
            pairs = [(a, b)]
        for k, (x, y) in enumerate(pairs):
            at = f"{where}[{k}]" if field.is_repeated else where
            if field.type == FieldDescriptor.TYPE_MESSAGE:
                assert_same_fields(x, y, at)
            elif field.type in (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT):
                assert _same_double(x, y), f"{at}: {x!r} != {y!r}"
            else:
                assert x == y, f"{at}: {x!r} != {y!r}"


def _payloads(channel: Channel) -> list[bytes]:
    """The channel's encoded messages, in order."""
    payloads: list[bytes] = [b""] * channel.times_ns.size
    for block in channel.blocks:
        for j, row in zip(block.index.tolist(), block.rows, strict=True):
            payloads[j] = row.tobytes()
    return payloads


# ----------------------------------------------------------------------------------------------
# (a) every message of every channel, decoded by protobuf, field by field
# ----------------------------------------------------------------------------------------------


@PROPERTY
@given(log=run_logs(), scene_rate_hz=SCENE_RATES_HZ)
def test_every_message_decodes_to_the_library_message(log: RunLog, scene_rate_hz: float) -> None:
    sample_ns = log_times_ns(log.t_s)
    channels = sample_channels(log, sample_ns) + scene_channels(log, sample_ns, scene_rate_hz)
    assert [c.topic for c in channels] == [
        "/load", "/quadrotors", "/control", "/separation", "/allocation", "/scene", "/tf",
    ]  # fmt: skip
    classes = {c.topic: _message_class(c.schema_data, c.schema_name) for c in channels}
    for topic, names in _expected_schema_fields(log).items():
        fields = classes[topic].DESCRIPTOR.fields
        assert [f.name for f in fields] == names, topic
        assert [f.number for f in fields] == list(range(1, len(names) + 1)), topic
    _, scene, tf = library_scene(log, scene_rate_hz)
    expected = _sample_messages(log, classes) | {"/scene": scene, "/tf": tf}
    for channel in channels:
        payloads = _payloads(channel)
        assert len(payloads) == len(expected[channel.topic]), channel.topic
        for k, (payload, want) in enumerate(zip(payloads, expected[channel.topic], strict=True)):
            got = classes[channel.topic].FromString(payload)  # the protobuf library's parser
            assert_same_fields(got, want, f"{channel.topic}[{k}]")


def test_comparison_finds_one_wrong_double(make_runlog: Callable[..., RunLog]) -> None:
    """The field-by-field comparison is not vacuous: one changed double, or -0.0 for 0.0."""
    log = make_runlog(n=2, duration_s=0.1)
    channels = sample_channels(log, log_times_ns(log.t_s))
    classes = {c.topic: _message_class(c.schema_data, c.schema_name) for c in channels}
    want = _sample_messages(log, classes)["/load"][3]
    got = classes["/load"].FromString(_payloads(channels[0])[3])
    assert_same_fields(got, want, "/load")
    assert want.angular_velocity_p_radps == 0.0
    for field, value in [
        ("position_y_m", np.nextafter(want.position_y_m, np.inf)),
        ("angular_velocity_p_radps", -0.0),
    ]:
        changed = classes["/load"]()
        changed.CopyFrom(want)
        setattr(changed, field, float(value))
        with pytest.raises(AssertionError, match=field):
            assert_same_fields(got, changed, "/load")


# ----------------------------------------------------------------------------------------------
# (b) files read back by mcap's readers, CRCs validated; (c) the same bytes as the Writer
# ----------------------------------------------------------------------------------------------

COMPRESSIONS = st.sampled_from([CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE])
CHUNK_SIZES = st.sampled_from([512, 4096, 64 * 1024, container.CHUNK_SIZE])


def random_files(
    shape: str,
) -> st.SearchStrategy[tuple[RunLog, float, int, CompressionType]]:
    """What a file property draws: a log of the ``shape`` (SHAPES), its scene rate, the chunk
    size and the compression."""
    return st.tuples(run_logs(**SHAPES[shape]), SCENE_RATES_HZ, CHUNK_SIZES, COMPRESSIONS)


def file_property(test: Callable[[str, st.DataObject], None]) -> Callable[..., None]:
    """``test(shape, data)`` as a property for each log shape of SHAPES, ``data`` drawing the
    file's case (:func:`random_files`)."""
    return pytest.mark.parametrize("shape", SHAPES)(PROPERTY(given(data=st.data())(test)))


def _write(
    log: RunLog, scene_rate_hz: float, chunk_size: int, compression: CompressionType
) -> bytes:
    """The file write_run_mcap writes (with this chunk size and compression)."""
    with tempfile.TemporaryDirectory() as tmp, pytest.MonkeyPatch.context() as patch:
        patch.setattr(container, "CHUNK_SIZE", chunk_size)
        patch.setattr(container, "COMPRESSION", compression)
        path = Path(tmp) / "run.mcap"
        write_run_mcap(
            path,
            log,
            config_yaml=CONFIG_YAML,
            run_metadata=RUN_METADATA,
            scene_rate_hz=scene_rate_hz,
        )
        return path.read_bytes()


def _record_at(data: bytes, offset: int) -> tuple[int, bytes]:
    """(opcode, body) of the record at ``offset``."""
    opcode, length = struct.unpack_from("<BQ", data, offset)
    return opcode, data[offset + 9 : offset + 9 + length]


@file_property
def test_random_files_read_back_with_crcs_and_indexes(shape: str, data: st.DataObject) -> None:
    log, scene_rate_hz, chunk_size, compression = data.draw(random_files(shape), label="file")
    data = _write(log, scene_rate_hz, chunk_size, compression)
    channels = container.run_channels(log, scene_rate_hz)
    payloads = {c.topic: _payloads(c) for c in channels}
    times = {c.topic: c.times_ns.tolist() for c in channels}
    n_messages = sum(len(p) for p in payloads.values())

    # the seeking reader: summary, then every message through the chunk indexes, decoded
    reader = make_reader(io.BytesIO(data), validate_crcs=True, decoder_factories=[DecoderFactory()])
    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    statistics = summary.statistics
    topic_of = {k: c.topic for k, c in summary.channels.items()}
    assert list(topic_of.values()) == [c.topic for c in channels]
    assert {summary.schemas[c.schema_id].name for c in summary.channels.values()} == {
        c.schema_name for c in channels
    }
    all_times = [t for ts in times.values() for t in ts]
    assert statistics.message_count == n_messages
    assert (statistics.message_start_time, statistics.message_end_time) == (
        min(all_times),
        max(all_times),
    )
    assert {topic_of[k]: v for k, v in statistics.channel_message_counts.items()} == {
        topic: len(p) for topic, p in payloads.items() if p
    }
    assert (statistics.schema_count, statistics.channel_count) == (len(channels), len(channels))
    assert (statistics.metadata_count, statistics.attachment_count) == (2, 0)
    assert statistics.chunk_count == len(summary.chunk_indexes) >= 1
    got: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in payloads}
    for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
        assert decoded.DESCRIPTOR.full_name == summary.schemas[channel.schema_id].name
        got[channel.topic].append((message.log_time, message.data))
    assert got == {
        topic: list(zip(times[topic], payloads[topic], strict=True)) for topic in payloads
    }
    assert {r.name: dict(r.metadata) for r in reader.iter_metadata()} == {
        "config": {"yaml": CONFIG_YAML},
        "run": RUN_METADATA,
    }

    # the streaming reader: every record of the file in order, chunk CRCs validated
    records = list(StreamReader(io.BytesIO(data), validate_crcs=True).records)
    assert isinstance(records[0], Header) and isinstance(records[-1], Footer)
    assert sum(isinstance(r, Message) for r in records) == n_messages
    assert sum(isinstance(r, Metadata) for r in records) == 2
    assert [r for r in records if isinstance(r, Statistics)] == [statistics]
    assert [r for r in records if isinstance(r, ChunkIndex)] == summary.chunk_indexes
    footer = records[-1]
    assert isinstance(footer, Footer)
    footer_fields = data[-8 - 29 : -8 - 4]  # opcode, length, the two offsets
    summary_crc = zlib.crc32(footer_fields, zlib.crc32(data[footer.summary_start : -8 - 29]))
    assert footer.summary_crc == summary_crc
    groups = [r for r in records if isinstance(r, SummaryOffset)]
    for group in groups:  # each group of the summary where its SummaryOffset says
        at = group.group_start
        while at < group.group_start + group.group_length:
            opcode, body = _record_at(data, at)
            assert opcode == group.group_opcode
            at += 9 + len(body)
        assert at == group.group_start + group.group_length
    assert sum(g.group_length for g in groups) == footer.summary_offset_start - footer.summary_start
    data_end = [r for r in records if isinstance(r, DataEnd)]
    assert data_end == [DataEnd(data_section_crc=0)]

    _check_chunks_and_message_indexes(data, summary.chunk_indexes, topic_of, payloads, times)


def _check_chunks_and_message_indexes(
    data: bytes,
    chunk_indexes: list[ChunkIndex],
    topic_of: dict[int, str],
    payloads: dict[str, list[bytes]],
    times: dict[str, list[int]],
) -> None:
    """Each chunk where its index says, back to back with its message indexes, whose entries
    point at that channel's Message records; every message in exactly one chunk, in order."""
    seen: dict[str, list[tuple[int, int, bytes]]] = {t: [] for t in payloads}  # seq, time, data
    previous_end = None
    for index in chunk_indexes:
        if previous_end is not None:
            assert index.chunk_start_offset == previous_end
        opcode, body = _record_at(data, index.chunk_start_offset)
        assert opcode == Opcode.CHUNK and index.chunk_length == 9 + len(body)
        chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
        assert chunk.compression == index.compression
        assert len(chunk.data) == index.compressed_size
        assert (chunk.message_start_time, chunk.message_end_time) == (
            index.message_start_time,
            index.message_end_time,
        )
        records = breakup_chunk(chunk, validate_crc=True)
        uncompressed = _uncompressed(chunk)
        assert len(uncompressed) == chunk.uncompressed_size == index.uncompressed_size
        messages = [r for r in records if isinstance(r, Message)]
        chunk_times = [m.log_time for m in messages]
        assert (min(chunk_times), max(chunk_times)) == (
            chunk.message_start_time,
            chunk.message_end_time,
        )
        indexes_start = index.chunk_start_offset + index.chunk_length
        in_order = []
        offset = indexes_start
        while offset < indexes_start + index.message_index_length:
            opcode, body = _record_at(data, offset)
            assert opcode == Opcode.MESSAGE_INDEX
            record = MessageIndex.read(ReadDataStream(io.BytesIO(body)))
            assert index.message_index_offsets[record.channel_id] == offset
            in_order.append(record)
            offset += 9 + len(body)
        assert offset == indexes_start + index.message_index_length
        assert [r.channel_id for r in in_order] == list(
            dict.fromkeys(m.channel_id for m in messages)
        )
        for record in in_order:
            mine = [m for m in messages if m.channel_id == record.channel_id]
            assert len(record.records) == len(mine)
            for (log_time, at), message in zip(record.records, mine, strict=True):
                head = struct.unpack_from("<BQHIQ", uncompressed, at)
                assert head == (
                    Opcode.MESSAGE,
                    2 + 4 + 8 + 8 + len(message.data),
                    record.channel_id,
                    message.sequence,
                    log_time,
                )
                assert log_time == message.log_time
        for m in messages:
            seen[topic_of[m.channel_id]].append((m.sequence, m.log_time, m.data))
        previous_end = indexes_start + index.message_index_length
    for topic, entries in seen.items():
        assert entries == [
            (k, t, p) for k, (t, p) in enumerate(zip(times[topic], payloads[topic], strict=True))
        ], topic


def _uncompressed(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(chunk.data)
    if chunk.compression == "lz4":
        return bytes(lz4.frame.decompress(chunk.data))
    assert chunk.compression == ""
    return bytes(chunk.data)


def write_with_mcap_writer(
    log: RunLog, scene_rate_hz: float, chunk_size: int, compression: CompressionType
) -> bytes:
    """The file as mcap.writer.Writer writes it from the same encoded channels, one
    add_message per message in log-time order (ties in channel order)."""
    channels = container.run_channels(log, scene_rate_hz)
    messages = [
        (t, channel_id, sequence, payload)
        for channel_id, channel in enumerate(channels, start=1)
        for sequence, (t, payload) in enumerate(
            zip(channel.times_ns.tolist(), _payloads(channel), strict=True)
        )
    ]
    stream = io.BytesIO()
    zstd = zstandard.ZstdCompressor(level=container.ZSTD_LEVEL)  # the Writer's default is 3
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(mcap.writer, "zstandard", SimpleNamespace(compress=zstd.compress))
        writer = Writer(stream, chunk_size=chunk_size, compression=compression)
        writer.start(library=f"slcli {__version__}; {LIBRARY_IDENTIFIER}")
        for channel in channels:
            schema_id = writer.register_schema(channel.schema_name, "protobuf", channel.schema_data)
            writer.register_channel(channel.topic, "protobuf", schema_id)
        writer.add_metadata("config", {"yaml": CONFIG_YAML})
        writer.add_metadata("run", RUN_METADATA)
        for t, channel_id, sequence, payload in sorted(messages, key=lambda m: (m[0], m[1])):
            writer.add_message(channel_id, t, payload, t, sequence)
        writer.finish()
    return stream.getvalue()


@file_property
def test_random_files_equal_the_mcap_writer_output(shape: str, data: st.DataObject) -> None:
    log, scene_rate_hz, chunk_size, compression = data.draw(random_files(shape), label="file")
    ours = _write(log, scene_rate_hz, chunk_size, compression)
    assert ours == write_with_mcap_writer(log, scene_rate_hz, chunk_size, compression)


@pytest.mark.parametrize(
    ("n", "duration_s", "chunk_size", "compression", "n_chunks"),
    [
        (3, 10.0, container.CHUNK_SIZE, CompressionType.ZSTD, 3),
        (3, 10.0, container.CHUNK_SIZE, CompressionType.LZ4, 3),
        (3, 10.0, 64 * 1024, CompressionType.NONE, 34),
        (6, 3.0, 256 * 1024, CompressionType.ZSTD, 5),
    ],
)
def test_long_files_equal_the_mcap_writer_output(
    make_runlog: Callable[..., RunLog],
    n: int,
    duration_s: float,
    chunk_size: int,
    compression: CompressionType,
    n_chunks: int,
) -> None:
    """Logs long enough for several default-size chunks (the random ones are short)."""
    log = make_runlog(n=n, duration_s=duration_s)
    ours = _write(log, 10.0, chunk_size, compression)
    summary = make_reader(io.BytesIO(ours), validate_crcs=True).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.chunk_count == n_chunks
    assert ours == write_with_mcap_writer(log, 10.0, chunk_size, compression)
