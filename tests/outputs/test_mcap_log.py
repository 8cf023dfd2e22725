"""Tests for slcli.outputs.mcap: channels, schemas, hand-encoded values, scene, metadata, atomicity.

Files are read back with the real MCAP reader (CRCs validated) and the real protobuf parser
(``mcap_protobuf`` building message classes from the schemas stored in the file), so the values
check the vectorised hand encoder against an independent decoder.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from scipy.spatial.transform import Rotation

from slcli.outputs.mcap import container, read_topic_messages, write_run_mcap
from slcli.outputs.mcap.channels import log_times_ns
from slcli.outputs.mcap.encoder import Encoded, FixedLayout, Piece, Slot
from slcli.outputs.mcap.scene import TRAIL_S, scene_sample_indices
from slcli.sim.runlog import RunLog

TOPIC_SCHEMAS = {
    "/load": "slcli.LoadState",
    "/quadrotors": "slcli.QuadrotorArray",
    "/control": "slcli.WrenchCommand",
    "/separation": "slcli.Separation",
    "/allocation": "slcli.AllocationStatus",
    "/scene": "foxglove.SceneUpdate",
    "/tf": "foxglove.FrameTransforms",
}
SAMPLE_TOPICS = ["/load", "/quadrotors", "/control", "/separation"]
CONFIG_YAML = "scenario: synthetic\nlogging:\n  rate_hz: 100\n"
RUN_METADATA = {"scenario": "synthetic", "seed": "7", "git": "abc123"}


def _tilted_runlog(make_runlog: Any, n: int) -> RunLog:
    """make_runlog with tilted, yawing quadrotors and offset quadrotor attachment points, so the
    cable endpoints and Euler angles exercise the rotations."""
    log = make_runlog(n=n, duration_s=3.0, rate_hz=100.0)
    n_samples = log.t_s.size
    angles = np.stack(
        [
            0.1 * np.sin(log.t_s)[:, None] + 0.02 * np.arange(n)[None, :],
            -0.05 * np.cos(log.t_s)[:, None] * np.ones(n),
            0.3 * log.t_s[:, None] + 0.5 * np.arange(n)[None, :],
        ],
        axis=2,
    )  # roll, pitch, yaw
    xyzw = Rotation.from_euler("ZYX", angles[..., ::-1].reshape(-1, 3)).as_quat()
    log.quad_quaternion_wxyz = xyzw[:, [3, 0, 1, 2]].reshape(n_samples, n, 4)
    log.quad_attachment_m = np.tile([0.02, -0.01, -0.05], (n, 1))
    log.cable_tension_N[:10, 0] = 0.0  # a slack cable at the start
    return log


@dataclass
class Written:
    log: RunLog
    path: Path
    messages: dict[str, list[tuple[int, Any]]]  # topic -> (log time, decoded message)
    schemas: dict[str, str]  # topic -> schema name
    counts: dict[str, int]  # topic -> message count in the summary statistics
    metadata: dict[str, dict[str, str]]


@pytest.fixture(scope="module", params=[3, 6], ids=["n3", "n6"])
def written(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory, make_runlog: Any
) -> Written:
    log = _tilted_runlog(make_runlog, request.param)
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    write_run_mcap(path, log, config_yaml=CONFIG_YAML, run_metadata=RUN_METADATA)
    return _read_back(log, path)


@pytest.fixture(scope="module", params=[3, 6], ids=["n3", "n6"])
def chunked(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory, make_runlog: Any
) -> Written:
    """As ``written``, in chunks of 128 KiB: several chunks (and chunk boundaries) however
    small the log."""
    log = _tilted_runlog(make_runlog, request.param)
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(container, "CHUNK_SIZE", 128 * 1024)
        write_run_mcap(path, log, config_yaml=CONFIG_YAML, run_metadata=RUN_METADATA)
    return _read_back(log, path)


def _read_back(log: RunLog, path: Path) -> Written:
    """Every message (decoded), schema, count and metadata record of the file written for log."""
    messages: dict[str, list[tuple[int, Any]]] = {topic: [] for topic in TOPIC_SCHEMAS}
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        schemas = {
            channel.topic: summary.schemas[channel.schema_id].name
            for channel in summary.channels.values()
        }
        for channel in summary.channels.values():
            assert channel.message_encoding == "protobuf"
            assert summary.schemas[channel.schema_id].encoding == "protobuf"
        counts = {
            summary.channels[channel_id].topic: count
            for channel_id, count in summary.statistics.channel_message_counts.items()
        }
        for _, channel, message, decoded in reader.iter_decoded_messages():
            messages[channel.topic].append((message.log_time, decoded))
        metadata = {record.name: dict(record.metadata) for record in reader.iter_metadata()}
    return Written(log, path, messages, schemas, counts, metadata)


def _rotate(q_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Body -> world rotation with scipy (independent of the module's own quaternion code)."""
    rotation = Rotation.from_quat(np.asarray(q_wxyz)[..., [1, 2, 3, 0]].reshape(-1, 4))
    shape = np.broadcast_shapes(q_wxyz.shape[:-1], v.shape[:-1]) + (3,)
    v = np.broadcast_to(v, shape).reshape(-1, 3).copy()
    return np.asarray(rotation.apply(v)).reshape(shape)


# --- channels, counts, times ---


def test_topics_schemas_and_counts(written: Written) -> None:
    log = written.log
    assert written.schemas == TOPIC_SCHEMAS
    n_frames = len(scene_sample_indices(log.t_s, 10.0))
    expected = {topic: log.t_s.size for topic in SAMPLE_TOPICS}
    expected |= {"/allocation": log.alloc_t_s.size, "/scene": n_frames, "/tf": n_frames}
    assert written.counts == expected
    assert {topic: len(m) for topic, m in written.messages.items()} == expected
    assert n_frames == 31  # 3 s at 10 Hz, both ends included


def test_log_times_strictly_increasing_and_from_t_s(written: Written) -> None:
    for topic, messages in written.messages.items():
        times = np.array([t for t, _ in messages], dtype=np.int64)
        assert np.all(np.diff(times) > 0), topic
    load_times = [t for t, _ in written.messages["/load"]]
    assert load_times == np.round(written.log.t_s * 1e9).astype(np.int64).tolist()
    alloc_times = [t for t, _ in written.messages["/allocation"]]
    assert alloc_times == np.round(written.log.alloc_t_s * 1e9).astype(np.int64).tolist()
    frames = scene_sample_indices(written.log.t_s, 10.0)
    scene_times = [t for t, _ in written.messages["/scene"]]
    assert scene_times == [load_times[i] for i in frames]


def test_log_times_made_strictly_monotone() -> None:
    times = log_times_ns(np.array([0.0, 1e-10, 1e-10, 2e-9, 1.0]))
    assert times.tolist() == [0, 1, 2, 3, 1_000_000_000]
    with pytest.raises(ValueError):
        log_times_ns(np.array([-1.0, 0.0]))


def test_scene_sample_indices() -> None:
    t = np.arange(6001) / 100.0
    assert scene_sample_indices(t, 10.0).tolist() == list(range(0, 6001, 10))
    assert scene_sample_indices(t[:5], 1000.0).tolist() == [0, 1, 2, 3, 4]
    assert scene_sample_indices(t[:0], 10.0).size == 0
    with pytest.raises(ValueError):
        scene_sample_indices(t, 0.0)


# --- decoded values (hand encoder vs the protobuf parser) ---


def _column(messages: list[tuple[int, Any]], field: str) -> np.ndarray:
    return np.array([getattr(m, field) for _, m in messages])


def test_load_values(written: Written) -> None:
    log, load = written.log, written.messages["/load"]
    np.testing.assert_array_equal(_column(load, "timestamp_s"), log.t_s)
    for axis, label in enumerate("xyz"):
        np.testing.assert_array_equal(
            _column(load, f"position_{label}_m"), log.load_position_m[:, axis]
        )
        np.testing.assert_array_equal(
            _column(load, f"desired_position_{label}_m"), log.desired_position_m[:, axis]
        )
        np.testing.assert_array_equal(
            _column(load, f"acceleration_{label}_mps2"), log.load_acceleration_mps2[:, axis]
        )
        np.testing.assert_array_equal(
            _column(load, f"position_error_{label}_m"), log.position_error_m[:, axis]
        )
    for axis, label in enumerate("wxyz"):
        np.testing.assert_array_equal(
            _column(load, f"quaternion_{label}"), log.load_quaternion_wxyz[:, axis]
        )
    for axis, label in enumerate("pqr"):
        np.testing.assert_array_equal(
            _column(load, f"angular_velocity_{label}_radps"),
            log.load_angular_velocity_radps[:, axis],
        )
    for axis, name in enumerate(("roll", "pitch", "yaw")):
        np.testing.assert_allclose(
            _column(load, f"{name}_deg"), np.degrees(log.load_euler_rad[:, axis]), rtol=1e-15
        )
        np.testing.assert_allclose(
            _column(load, f"desired_{name}_deg"), np.degrees(log.desired_euler_rad[:, axis])
        )
    np.testing.assert_allclose(
        _column(load, "attitude_error_deg"), np.degrees(log.attitude_error_rad)
    )


def test_quadrotor_values(written: Written) -> None:
    log, quads = written.log, written.messages["/quadrotors"]
    assert all(len(m.quadrotors) == log.n_quadrotors for _, m in quads)
    np.testing.assert_array_equal(_column(quads, "timestamp_s"), log.t_s)
    for i in (0, 2, log.n_quadrotors - 1):
        quad = [(t, m.quadrotors[i]) for t, m in quads]
        np.testing.assert_array_equal(_column(quad, "cable_tension_N"), log.cable_tension_N[:, i])
        np.testing.assert_array_equal(_column(quad, "cable_stretch_m"), log.cable_stretch_m[:, i])
        np.testing.assert_array_equal(_column(quad, "thrust_N"), log.thrust_N[:, i])
        for axis, label in enumerate("xyz"):
            np.testing.assert_array_equal(
                _column(quad, f"position_{label}_m"), log.quad_position_m[:, i, axis]
            )
            np.testing.assert_array_equal(
                _column(quad, f"velocity_{label}_mps"), log.quad_velocity_mps[:, i, axis]
            )
            np.testing.assert_array_equal(
                _column(quad, f"cable_force_{label}_N"), log.cable_force_on_load_N[:, i, axis]
            )
            np.testing.assert_array_equal(
                _column(quad, f"allocated_force_{label}_N"), log.allocated_force_N[:, i, axis]
            )
        for axis, label in enumerate("wxyz"):
            np.testing.assert_array_equal(
                _column(quad, f"quaternion_{label}"), log.quad_quaternion_wxyz[:, i, axis]
            )
        for k in range(4):
            np.testing.assert_array_equal(
                _column(quad, f"rotor_speed_{k + 1}_radps"), log.rotor_speed_radps[:, i, k]
            )
        q = log.quad_quaternion_wxyz[:, i]
        yaw_pitch_roll = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_euler("ZYX", degrees=True)
        for name, expected in zip(("yaw", "pitch", "roll"), yaw_pitch_roll.T, strict=True):
            np.testing.assert_allclose(_column(quad, f"{name}_deg"), expected, atol=1e-9)


def test_control_separation_allocation_values(written: Written) -> None:
    log = written.log
    control = written.messages["/control"]
    for axis, label in enumerate("xyz"):
        np.testing.assert_array_equal(
            _column(control, f"force_{label}_N"), log.wrench_command[:, axis]
        )
        np.testing.assert_array_equal(
            _column(control, f"moment_{label}_Nm"), log.wrench_command[:, 3 + axis]
        )
    separation = written.messages["/separation"]
    distances = np.array([list(m.distance_m) for _, m in separation])
    assert distances.shape == (log.t_s.size, len(log.pairs))
    np.testing.assert_array_equal(distances, log.separation_m)
    np.testing.assert_array_equal(
        _column(separation, "min_distance_m"), log.separation_m.min(axis=1)
    )
    assert set(_column(separation, "safety_distance_m")) == {log.safety_distance_m}
    allocation = written.messages["/allocation"]
    np.testing.assert_array_equal(_column(allocation, "timestamp_s"), log.alloc_t_s)
    np.testing.assert_array_equal(_column(allocation, "status"), log.qp_status)
    np.testing.assert_array_equal(_column(allocation, "iterations"), log.qp_iterations)
    np.testing.assert_array_equal(_column(allocation, "solve_time_us"), log.qp_solve_time_us)
    np.testing.assert_array_equal(_column(allocation, "failed"), log.qp_failed.astype(float))


def test_message_classes_come_from_file_schemas(written: Written) -> None:
    _, load = written.messages["/load"][0]
    assert load.DESCRIPTOR.full_name == "slcli.LoadState"
    field_types = {f.name: f.type for f in load.DESCRIPTOR.fields}
    assert "position_x_m" in field_types and "attitude_error_deg" in field_types
    assert set(field_types.values()) == {load.DESCRIPTOR.fields[0].TYPE_DOUBLE}
    assert load.DESCRIPTOR.fields_by_name["timestamp_s"].number == 1


# --- scene and transforms ---


def test_scene_entities_and_geometry(written: Written) -> None:
    log, n = written.log, written.log.n_quadrotors
    frames = scene_sample_indices(log.t_s, 10.0)
    expected_ids = {
        "load": "load",
        **{f"quad_{i}": f"quad_{i}" for i in range(n)},
        **{f"cable_{i}": "world" for i in range(n)},
        "trail_load": "world",
        **{f"trail_quad_{i}": "world" for i in range(n)},
    }
    trail_length = int(TRAIL_S * 10.0) + 1
    for k, (f, (log_time, scene)) in enumerate(
        zip(frames, written.messages["/scene"], strict=True)
    ):
        entities = {e.id: e for e in scene.entities}
        assert {key: e.frame_id for key, e in entities.items()} == expected_ids
        assert all(e.timestamp.ToNanoseconds() == log_time for e in scene.entities)
        assert all(entities[f"quad_{i}"].frame_locked for i in range(n))
        cube = entities["load"].cubes[0].size
        np.testing.assert_array_equal([cube.x, cube.y, cube.z], log.load_size_m)
        load_end = log.load_position_m[f] + _rotate(
            log.load_quaternion_wxyz[f][None], log.load_attachment_m
        )
        quad_end = log.quad_position_m[f] + _rotate(
            log.quad_quaternion_wxyz[f], log.quad_attachment_m
        )
        for i in range(n):
            line = entities[f"cable_{i}"].lines[0]
            points = np.array([[p.x, p.y, p.z] for p in line.points])
            np.testing.assert_allclose(points, [load_end[i], quad_end[i]], atol=1e-12)
            slack = log.cable_tension_N[f, i] <= 0.0
            assert (line.color.r == line.color.g) == slack  # slack cables are grey
        # the trails: the last trail_length frames, oldest first, the first repeated before it
        past = frames[np.clip(np.arange(k - trail_length + 1, k + 1), 0, None)]
        trail = entities["trail_load"].lines[0].points
        np.testing.assert_array_equal([[p.x, p.y, p.z] for p in trail], log.load_position_m[past])
        for i in range(n):
            quad_trail = entities[f"trail_quad_{i}"].lines[0].points
            np.testing.assert_array_equal(
                [[p.x, p.y, p.z] for p in quad_trail], log.quad_position_m[past, i]
            )


def test_transforms(written: Written) -> None:
    log, n = written.log, written.log.n_quadrotors
    frames = scene_sample_indices(log.t_s, 10.0)
    for f, (log_time, tf) in zip(frames, written.messages["/tf"], strict=True):
        by_child = {t.child_frame_id: t for t in tf.transforms}
        assert set(by_child) == {"load", *(f"quad_{i}" for i in range(n))}
        assert {t.parent_frame_id for t in tf.transforms} == {"world"}
        assert all(t.timestamp.ToNanoseconds() == log_time for t in tf.transforms)
        poses = [("load", log.load_position_m[f], log.load_quaternion_wxyz[f])]
        poses += [
            (f"quad_{i}", log.quad_position_m[f, i], log.quad_quaternion_wxyz[f, i])
            for i in range(n)
        ]
        for child, position, q in poses:
            t, r = by_child[child].translation, by_child[child].rotation
            np.testing.assert_array_equal([t.x, t.y, t.z], position)
            np.testing.assert_array_equal([r.w, r.x, r.y, r.z], q)


# --- metadata, reading, atomicity, edge cases ---


def test_metadata(written: Written) -> None:
    assert written.metadata == {"config": {"yaml": CONFIG_YAML}, "run": RUN_METADATA}


def test_read_topic_messages(written: Written) -> None:
    messages = read_topic_messages(written.path, "/quadrotors")
    assert [t for t, _ in messages] == [t for t, _ in written.messages["/quadrotors"]]
    # each reader builds its own message classes: compare the canonical encodings
    assert (
        messages[5][1].SerializeToString()
        == written.messages["/quadrotors"][5][1].SerializeToString()
    )
    with pytest.raises(KeyError, match="/nope"):
        read_topic_messages(written.path, "/nope")


def _fail_after_first_chunk(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make the writer die while compressing its second chunk, like a run killed while writing
    (the header, metadata and first chunk are already in the file by then)."""
    compressor = container.compressor
    calls = 0

    def failing_compressor() -> container.Compressor:
        compress = compressor()

        def failing(data: memoryview) -> tuple[str, bytes]:
            nonlocal calls
            calls += 1
            if calls > 1:
                raise RuntimeError("disk on fire")
            return compress(data)

        return failing

    monkeypatch.setattr(container, "compressor", failing_compressor)


def test_failed_write_leaves_no_file(
    make_runlog: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = make_runlog(n=3, duration_s=10.0)  # three chunks
    path = tmp_path / "out" / "run.mcap"
    _fail_after_first_chunk(monkeypatch)
    with pytest.raises(RuntimeError, match="disk on fire"):
        write_run_mcap(path, log, config_yaml="", run_metadata={})
    assert list(path.parent.iterdir()) == []
    # an earlier file under the final name survives a failed rewrite untouched
    path.write_bytes(b"earlier run")
    _fail_after_first_chunk(monkeypatch)
    with pytest.raises(RuntimeError):
        write_run_mcap(path, log, config_yaml="", run_metadata={})
    assert list(path.parent.iterdir()) == [path]
    assert path.read_bytes() == b"earlier run"


def _first_quadrotor_only(log: RunLog) -> RunLog:
    """The log restricted to quadrotor 0 (make_runlog needs at least two quadrotors)."""
    per_quad: dict[str, Any] = {
        name: value[:, :1]
        for name, value in vars(log).items()
        if name.startswith(("quad_", "rotor_", "thrust", "cable_", "allocated_"))
        and isinstance(value, np.ndarray)
        and value.ndim >= 2
        and value.shape[0] == log.t_s.size
    }
    geometry: dict[str, Any] = {
        name: getattr(log, name)[:1]
        for name in ("load_attachment_m", "quad_attachment_m", "cable_length_m")
    }
    return replace(log, **per_quad, **geometry, separation_m=np.zeros((log.t_s.size, 0)))


def test_single_quadrotor_has_no_pairs(make_runlog: Any, tmp_path: Path) -> None:
    log = _first_quadrotor_only(make_runlog(n=2, duration_s=0.5))
    assert log.n_quadrotors == 1 and log.quad_position_m.shape[1] == 1
    path = tmp_path / "one.mcap"
    write_run_mcap(path, log, config_yaml="", run_metadata={}, scene_rate_hz=25.0)
    separation = read_topic_messages(path, "/separation")
    assert len(separation) == log.t_s.size
    assert all(len(m.distance_m) == 0 and np.isnan(m.min_distance_m) for _, m in separation)
    scene = read_topic_messages(path, "/scene")
    assert len(scene) == 13  # 0.5 s at 25 Hz, both ends
    assert {e.id for e in scene[-1][1].entities} == {
        "load",
        "quad_0",
        "cable_0",
        "trail_load",
        "trail_quad_0",
    }


# --- time-window reads through the chunk and message indexes (their records are checked one by
# one, and the file against mcap.writer.Writer, in test_mcap_library.py) ---


def test_time_window_reads(chunked: Written) -> None:
    with open(chunked.path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        # a window across the first chunk boundary, through the chunk and message indexes
        first, second = summary.chunk_indexes[:2]
        start, end = first.message_end_time - 150_000_000, second.message_start_time + 150_000_000
        topics = ["/quadrotors", "/allocation", "/scene"]
        got = [
            (channel.topic, message.log_time)
            for _, channel, message in reader.iter_messages(
                topics=topics, starting_at=start, ending_before=end, log_time_order=True
            )
        ]
        expected = sorted(
            (
                (topic, t)
                for topic in topics
                for t, _ in chunked.messages[topic]
                if start <= t < end
            ),
            key=lambda item: (item[1], topics.index(item[0])),  # ties in channel order
        )
        assert got == expected and {topic for topic, _ in got} == set(topics)
        reverse = [
            (channel.topic, message.log_time)
            for _, channel, message in reader.iter_messages(
                topics=topics, starting_at=start, ending_before=end, reverse=True
            )
        ]
        assert reverse == got[::-1]
        # the whole file in log-time order and in file order
        in_time = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
        in_file = [m.log_time for _, _, m in reader.iter_messages(log_time_order=False)]
        assert in_time == sorted(in_time) == in_file
        assert len(in_time) == sum(chunked.counts.values())


# --- the fixed-layout encoder against a one-value-at-a-time encoder ---


def test_fixed_layout_matches_scalar_encoding() -> None:
    """Runs of slots (equally spaced bytes reading equally spaced columns) in odd orders,
    repeated keys, scalars, gaps, encoded blocks and layouts nested in a layout."""
    rng = np.random.default_rng(3)
    values: dict[str, np.ndarray] = {
        "a": rng.normal(size=(7, 3, 5)),
        "s": rng.normal(size=7),
        "i": rng.integers(0, 9, size=(7, 4)),  # cast to double
        "blob": rng.integers(0, 256, size=(7, 2, 6), dtype=np.uint8),
    }
    pieces: list[Piece] = [b"\x01", Slot("s")]
    pieces += [Slot("a", (1, k)) for k in (0, 1, 2, 4)]  # a run, then a gap
    pieces += [b"\x02\x03", Slot("a", (1, 3)), Slot("a", (0, 3))]
    pieces += [Slot("a", (2, k)) for k in (4, 2, 0)]  # decreasing: one run each
    pieces += [Slot("i", (k,)) for k in (0, 2)] + [b"\x04" * 9, Slot("i", (3,))]
    pieces += [Encoded("blob", 6, (1,)), Slot("s"), b"\x05"]
    inner: list[Piece] = [b"\x06", Encoded("blob", 6, (0,))]
    inner += [Slot("a", (0, 0)), b"\x07", Slot("a", (0, 1)), b"\x07"]
    # twice, then a slot that continues the inner layout's last run (9-byte steps)
    pieces += [FixedLayout(inner), FixedLayout(inner), Slot("a", (0, 2))]
    layout = FixedLayout(pieces)

    def scalar(pieces: list[Piece], row: int) -> bytes:
        out = b""
        for piece in pieces:
            if isinstance(piece, Slot):
                out += struct.pack("<d", float(values[piece.key][(row, *piece.index)]))
            elif isinstance(piece, Encoded):
                out += values[piece.key][(row, *piece.index)].tobytes()
            elif isinstance(piece, FixedLayout):
                out += scalar(inner, row)  # the only nested layout
            else:
                out += piece
        return out

    rows = layout.encode(values, 7)
    assert rows.shape == (7, layout.size)
    assert [row.tobytes() for row in rows] == [scalar(pieces, r) for r in range(7)]
    assert layout.keys == set(values)
    assert layout.encode(values, 0).shape == (0, layout.size)
