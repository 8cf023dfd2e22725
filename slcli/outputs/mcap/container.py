"""The MCAP container: records, chunks, indexes, summary, and the atomic write of a run's file.

One file holds the whole :class:`~slcli.sim.runlog.RunLog`, every channel protobuf-encoded with
its schema (a serialized ``FileDescriptorSet``) stored beside it: the time-series channels of
:mod:`slcli.outputs.mcap.channels`, the scene of :mod:`slcli.outputs.mcap.scene`, and metadata
records ``config`` (``{"yaml": ...}``) and ``run``.

The file is laid out exactly as ``mcap.writer.Writer(chunk_size=CHUNK_SIZE,
compression=COMPRESSION)`` lays it out (its zstd at ``ZSTD_LEVEL`` rather than its default 3)
when it is given the schemas and channels, the metadata, then the messages in log-time order
(tests/outputs/ compare the bytes with the Writer's). ``mcap.records`` write the file's
structure; only the Writer's per-message work (~4 us a message) is replaced: the record offsets
of all messages follow from their payload sizes and log-time order (a cumulative sum), so a
chunk's Message records are laid out with numpy, a whole header array or payload block at a
time, and its message indexes come from the same offsets.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, BinaryIO

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel as ChannelRecord
from mcap.records import (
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
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from slcli.files import atomic_path
from slcli.outputs.mcap.channels import Channel, log_times_ns, sample_channels
from slcli.outputs.mcap.scene import scene_channels
from slcli.sim.runlog import RunLog
from slcli.version import __version__

#: Chunk compression (ZSTD, LZ4 or NONE) and zstd level, chosen by measurement on the nominal
#: 60 s, 100 Hz, 3-quadrotor run (26 406 messages, 14.7 MB of records in 14 chunks; time to
#: compress them, compressed size): LZ4 17.7 ms, 7.64 MB; zstd level 1 25.3 ms, 5.86 MB; -1
#: 20.4 ms, 6.17 MB; -5 14.2 ms, 6.69 MB; -8 11.6 ms, 7.33 MB (faster and smaller than LZ4, and
#: faster to decompress: 6.6 ms against 9.8). Compression is still the largest part of the write.
COMPRESSION = CompressionType.ZSTD
ZSTD_LEVEL = -8
#: A message read back: its log time [ns] and the decoded protobuf message.
Message = tuple[int, Any]
#: Uncompressed bytes per chunk; 1 MiB (the mcap default) measured faster than 4 or 16 MiB.
CHUNK_SIZE = 1024 * 1024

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

    def __init__(self, channels: Sequence[Channel], prefix: bytes) -> None:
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


def compressor() -> Compressor:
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


def write_mcap(
    stream: BinaryIO, channels: Sequence[Channel], metadata: Mapping[str, dict[str, str]]
) -> None:
    """Write the MCAP file of ``channels`` and ``metadata`` records (see the section comment)."""
    schemas = [
        Schema(id=k, name=c.schema_name, encoding="protobuf", data=c.schema_data)
        for k, c in enumerate(channels, start=1)
    ]
    channel_records = [
        ChannelRecord(id=k, topic=c.topic, message_encoding="protobuf", schema_id=k, metadata={})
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
    compress = compressor()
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


def run_channels(log: RunLog, scene_rate_hz: float) -> list[Channel]:
    """Every channel of the run's file with its encoded messages, in the file's channel order."""
    sample_ns = log_times_ns(log.t_s)
    return sample_channels(log, sample_ns) + scene_channels(log, sample_ns, scene_rate_hz)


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
    channels = run_channels(log, scene_rate_hz)
    metadata = {"config": {"yaml": config_yaml}, "run": dict(run_metadata)}
    with atomic_path(path) as tmp, open(tmp, "wb") as stream:
        write_mcap(stream, channels, metadata)


#: The Foxglove Studio layout of the run logs (3D scene and plots), copied into every run dir.
FOXGLOVE_LAYOUT = Path(__file__).with_name("foxglove_layout.json")


def read_messages(path: Path, topics: Sequence[str] | None = None) -> dict[str, list[Message]]:
    """The messages of ``topics`` (all topics: None) as ``(log_time_ns, decoded protobuf
    message)`` per topic, in one pass over the file, CRCs checked.

    Raises ``KeyError`` if the file has no such topic.
    """
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        known = [c.topic for c in summary.channels.values()] if summary is not None else []
        if summary is not None and (missing := sorted(set(topics or ()) - set(known))):
            raise KeyError(f"{path} has no topic {missing[0]!r}; topics: {sorted(known)}")
        messages: dict[str, list[Message]] = {t: [] for t in (known if topics is None else topics)}
        for _, channel, message, decoded in reader.iter_decoded_messages(topics=topics):
            messages.setdefault(channel.topic, []).append((message.log_time, decoded))
        return messages


def read_topic_messages(path: Path, topic: str) -> list[Message]:
    """All messages of ``topic`` (:func:`read_messages` of one topic)."""
    return read_messages(path, [topic])[topic]


def read_topic_schemas(path: Path) -> dict[str, str]:
    """The file's topics (in channel order) and the name of each one's schema."""
    with open(path, "rb") as stream:
        summary = make_reader(stream, validate_crcs=True).get_summary()
    if summary is None:
        return {}
    return {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    """The metadata records of the file by name (``config``: the resolved config as YAML,
    ``run``: status, status_reason, scenario, config_hash)."""
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        return {record.name: dict(record.metadata) for record in reader.iter_metadata()}
