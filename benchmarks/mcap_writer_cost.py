"""What the library MCAP writer would cost: mcap's Writer plus one protobuf message object and
``SerializeToString`` per message, against slcli's vectorised writer and a whole nominal run.

1. Simulates the nominal scenario (60 s, 3 quadrotors, log at 100 Hz, scene at 10 Hz: 26 406
   messages) in-process to get its RunLog.
2. Writes that log ``--repeat`` times with ``slcli.outputs.mcap.write_run_mcap`` and with the
   library writer (below), timing each (process CPU and wall); checks once that both files hold
   the same messages.
3. Runs ``slcli run scenario=nominal`` (figures and all) ``--repeat`` times as a whole process,
   timing its wall time and the CPU time of the child.

Prints one JSON object of medians and the library writer's share of a whole nominal run.

    python benchmarks/mcap_writer_cost.py [--repeat 5] [--duration-s S]
"""

from __future__ import annotations

import argparse
import heapq
import io
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import build_file_descriptor_set

from slcli.app.experiment import run_experiment
from slcli.config.hashing import resolved_yaml
from slcli.model.frames import cable_ends
from slcli.outputs.mcap import write_run_mcap
from slcli.outputs.mcap.channels import (
    ALLOCATION_STATUS,
    LOAD_STATE,
    QUADROTOR,
    QUADROTOR_ARRAY,
    SEPARATION,
    WRENCH_COMMAND,
    MessageSpec,
    log_times_ns,
    sample_values,
)
from slcli.outputs.mcap.scene import (
    CABLE_LINE,
    LOAD_TRAIL_LINE,
    QUAD_TRAIL_LINE,
    cable_colors,
    load_entity,
    quadrotor_entity,
    scene_sample_indices,
    trail_length,
)
from slcli.sim.runlog import RunLog


def _message_class(spec: MessageSpec) -> Any:
    """The protobuf class of ``spec``, from the schema slcli stores."""
    pool = descriptor_pool.DescriptorPool()
    for file in FileDescriptorSet.FromString(spec.file_descriptor_set()).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(spec.full_name))


def _rows(spec: MessageSpec, values: dict[str, np.ndarray], *prefix: int) -> list[dict[str, float]]:
    """The double fields of ``spec`` for every sample, as keyword arguments."""
    fields = [f for f in spec.fields if f.slot is not None]
    columns = np.stack(
        [
            np.asarray(values[f.slot.key][(slice(None), *prefix, *f.slot.index)], dtype=float)
            for f in fields
            if f.slot is not None
        ],
        axis=1,
    ).tolist()
    names = [f.name for f in fields]
    return [dict(zip(names, row, strict=True)) for row in columns]


def library_scene(
    log: RunLog, scene_rate_hz: float
) -> tuple[list[int], list[SceneUpdate], list[FrameTransforms]]:
    """(log times [ns], ``/scene`` and ``/tf`` messages) of each scene frame, built the library
    way: a protobuf object per entity, line and transform (the trails the last ``trail_length``
    frames, the first repeated before it). tests/outputs/test_mcap_library.py compares slcli's
    encoding of the scene against these messages."""
    n, frames = log.n_quadrotors, scene_sample_indices(log.t_s, scene_rate_hz)
    frame_ns = log_times_ns(log.t_s)[frames].tolist()
    ends = cable_ends(
        log.load_position_m[frames],
        log.load_quaternion_wxyz[frames],
        log.quad_position_m[frames],
        log.quad_quaternion_wxyz[frames],
        log.load_attachment_m,
        log.quad_attachment_m,
    ).tolist()
    rgba = cable_colors(log.cable_tension_N[frames]).tolist()
    load_p, quad_p = log.load_position_m[frames].tolist(), log.quad_position_m[frames].tolist()
    load_q = log.load_quaternion_wxyz[frames].tolist()
    quad_q = log.quad_quaternion_wxyz[frames].tolist()
    trail = trail_length(log, frames)
    fixed = [load_entity(log)] + [quadrotor_entity(i, float(log.rotor_arm_m)) for i in range(n)]
    scene, tf = [], []
    for k, ns in enumerate(frame_ns):
        stamp = Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)
        entities = []
        for entity in fixed:
            copy = SceneEntity()
            copy.CopyFrom(entity)
            copy.timestamp.CopyFrom(stamp)
            entities.append(copy)
        for i in range(n):
            line = LinePrimitive()
            line.CopyFrom(CABLE_LINE)
            line.points.extend(Point3(x=x, y=y, z=z) for x, y, z in ends[k][i])
            r, g, b, a = rgba[k][i]
            line.color.CopyFrom(Color(r=r, g=g, b=b, a=a))
            entities.append(
                SceneEntity(timestamp=stamp, frame_id="world", id=f"cable_{i}", lines=[line])
            )
        past = [max(j, 0) for j in range(k - trail + 1, k + 1)]
        trails = [("trail_load", LOAD_TRAIL_LINE, [load_p[j] for j in past])]
        trails += [
            (f"trail_quad_{i}", QUAD_TRAIL_LINE, [quad_p[j][i] for j in past]) for i in range(n)
        ]
        for entity_id, template, points in trails:
            line = LinePrimitive()
            line.CopyFrom(template)
            line.points.extend(Point3(x=x, y=y, z=z) for x, y, z in points)
            entities.append(
                SceneEntity(timestamp=stamp, frame_id="world", id=entity_id, lines=[line])
            )
        scene.append(SceneUpdate(entities=entities))
        poses = [("load", load_p[k], load_q[k])]
        poses += [(f"quad_{i}", quad_p[k][i], quad_q[k][i]) for i in range(n)]
        tf.append(
            FrameTransforms(
                transforms=[
                    FrameTransform(
                        timestamp=stamp,
                        parent_frame_id="world",
                        child_frame_id=child,
                        translation=Vector3(x=p[0], y=p[1], z=p[2]),
                        rotation=Quaternion(w=q[0], x=q[1], y=q[2], z=q[3]),
                    )
                    for child, p, q in poses
                ]
            )
        )
    return frame_ns, scene, tf


def library_write(stream: io.BytesIO, log: RunLog, config_yaml: str, scene_rate_hz: float) -> None:
    """The run's MCAP file written the library way: a protobuf object per message, serialized,
    then ``Writer.add_message`` in log-time order (zstd at the Writer's default level)."""
    values = sample_values(log)
    n = log.n_quadrotors
    sample_ns = log_times_ns(log.t_s)
    t = log.t_s.tolist()
    topics: dict[str, tuple[str, bytes, list[int], list[bytes]]] = {}

    def add(topic: str, spec: MessageSpec, times: list[int], payloads: list[bytes]) -> None:
        topics[topic] = (spec.full_name, spec.file_descriptor_set(), times, payloads)

    load, control = _message_class(LOAD_STATE), _message_class(WRENCH_COMMAND)
    add("/load", LOAD_STATE, sample_ns.tolist(), [
        load(**row).SerializeToString() for row in _rows(LOAD_STATE, values)
    ])  # fmt: skip
    array = _message_class(QUADROTOR_ARRAY)
    quad = array().quadrotors.add().__class__  # the nested class of the same pool
    per_quad = [_rows(QUADROTOR, values, i) for i in range(n)]
    add("/quadrotors", QUADROTOR_ARRAY, sample_ns.tolist(), [
        array(timestamp_s=t[r], quadrotors=[quad(**per_quad[i][r]) for i in range(n)])
        .SerializeToString()
        for r in range(len(t))
    ])  # fmt: skip
    add("/control", WRENCH_COMMAND, sample_ns.tolist(), [
        control(**row).SerializeToString() for row in _rows(WRENCH_COMMAND, values)
    ])  # fmt: skip
    separation = _message_class(SEPARATION)
    distances = values["separation_m"].tolist()
    nearest = values["min_separation_m"].tolist()
    d_s = float(log.safety_distance_m)
    add("/separation", SEPARATION, sample_ns.tolist(), [
        separation(
            timestamp_s=t[r],
            distance_m=distances[r],
            min_distance_m=nearest[r],
            safety_distance_m=d_s,
        ).SerializeToString()
        for r in range(len(t))
    ])  # fmt: skip
    allocation = _message_class(ALLOCATION_STATUS)
    add("/allocation", ALLOCATION_STATUS, log_times_ns(log.alloc_t_s).tolist(), [
        allocation(**row).SerializeToString() for row in _rows(ALLOCATION_STATUS, values)
    ])  # fmt: skip

    frame_ns, scene, tf = library_scene(log, scene_rate_hz)
    for topic, message, messages in [("/scene", SceneUpdate, scene), ("/tf", FrameTransforms, tf)]:
        schema = build_file_descriptor_set(message).SerializeToString()
        payloads = [m.SerializeToString() for m in messages]
        topics[topic] = (message.DESCRIPTOR.full_name, schema, frame_ns, payloads)

    writer = Writer(stream, compression=CompressionType.ZSTD)
    writer.start(library="library writer")
    streams = []
    for topic, (schema_name, schema, times, payloads) in topics.items():
        channel_id = writer.register_channel(
            topic, "protobuf", writer.register_schema(schema_name, "protobuf", schema)
        )
        streams.append(
            [
                (ns, channel_id, seq, p)
                for seq, (ns, p) in enumerate(zip(times, payloads, strict=True))
            ]
        )
    writer.add_metadata("config", {"yaml": config_yaml})
    for ns, channel_id, sequence, payload in heapq.merge(*streams, key=lambda m: (m[0], m[1])):
        writer.add_message(channel_id, ns, payload, ns, sequence)
    writer.finish()


def _decoded(data: bytes) -> dict[str, list[tuple[int, bytes]]]:
    """Every message of a file, decoded and re-serialized (canonical bytes), by topic."""
    reader = make_reader(io.BytesIO(data), validate_crcs=True, decoder_factories=[DecoderFactory()])
    out: dict[str, list[tuple[int, bytes]]] = {}
    for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
        out.setdefault(channel.topic, []).append((message.log_time, decoded.SerializeToString()))
    return out


def _timed(action: Callable[[], None], repeat: int) -> dict[str, float]:
    """Median process CPU and wall seconds of ``repeat`` calls after one warm-up."""
    action()
    cpu, wall = [], []
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        action()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return {"cpu_s": statistics.median(cpu), "wall_s": statistics.median(wall)}


def _whole_run(repeat: int, scenario: list[str]) -> dict[str, float]:
    """Median wall and child CPU seconds of ``slcli run SCENARIO`` (after a warm-up)."""
    cpu, wall = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeat + 1):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "slcli", "run", *scenario, f"hydra.run.dir={tmp}/{k}"],
                check=True,
                capture_output=True,
            )
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            if k:  # the first run warms the caches
                wall.append(time.perf_counter() - start)
                cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return {"cpu_s": statistics.median(cpu), "wall_s": statistics.median(wall)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--duration-s", type=float, help="shorter than the scenario's 60 s")
    args = parser.parse_args()
    scenario = ["scenario=nominal"]
    if args.duration_s is not None:
        scenario.append(f"scenario.duration_s={args.duration_s}")
    quiet = [
        *scenario,
        "logging.mcap=false",
        "logging.figures=false",
        "logging.table=false",
    ]
    experiment = run_experiment(quiet, None)
    log, config_yaml = experiment.outcome.log, resolved_yaml(experiment.cfg)
    scene_rate_hz = float(experiment.cfg.logging.scene_rate_hz)

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "log.mcap"
        ours = _timed(
            lambda: write_run_mcap(
                path, log, config_yaml=config_yaml, run_metadata={}, scene_rate_hz=scene_rate_hz
            ),
            args.repeat,
        )
        ours_data = path.read_bytes()
    library_data = io.BytesIO()
    library_write(library_data, log, config_yaml, scene_rate_hz)
    same = _decoded(ours_data) == _decoded(library_data.getvalue())
    library = _timed(
        lambda: library_write(io.BytesIO(), log, config_yaml, scene_rate_hz), args.repeat
    )
    whole = _whole_run(args.repeat, scenario)
    print(
        json.dumps(
            {
                "messages": sum(len(v) for v in _decoded(ours_data).values()),
                "same_messages": same,
                "slcli_writer": ours,
                "library_writer": library,
                "slcli_run_nominal": whole,
                "library_share_of_run_cpu": library["cpu_s"] / whole["cpu_s"],
                "library_share_of_run_wall": library["wall_s"] / whole["wall_s"],
                "repeat": args.repeat,
                "sim_time_s": float(log.t_s[-1]),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
