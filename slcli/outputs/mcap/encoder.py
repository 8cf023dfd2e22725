"""Protobuf wire encoding of messages whose byte layout is the same in every sample.

A message made only of doubles (and of nested or packed repeated doubles of a fixed count) has
the same bytes in every sample except its 8-byte doubles, so a :class:`FixedLayout` (constant
bytes plus double slots) encodes all samples of a channel at once instead of building protobuf
objects. The wire format is protobuf's: base-128 varints, field tags ``number << 3 | wire type``,
little-endian doubles (wire type I64), length-delimited nested and packed fields (LEN).
tests/outputs/test_mcap_properties.py decodes random messages with the protobuf library.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Union

import numpy as np
from numpy.typing import NDArray

I64, LEN = 1, 2  # the wire types used: 64-bit (doubles), length-delimited


def varint(value: int) -> bytes:
    """Base-128 varint of a non-negative integer."""
    out = bytearray()
    while value > 0x7F:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def tag(number: int, wire_type: int) -> bytes:
    """The key of field ``number`` with ``wire_type``."""
    return varint(number << 3 | wire_type)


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


def layout_size(pieces: Iterable[Piece]) -> int:
    """Encoded length of the pieces, in bytes."""
    return sum(
        8 if isinstance(piece, Slot) else len(piece) if isinstance(piece, bytes) else piece.size
        for piece in pieces
    )


def double_field(number: int, slot: Slot) -> list[Piece]:
    """A ``double`` field (wire type I64), always present, even when zero."""
    return [tag(number, I64), slot]


def packed_field(number: int, slots: Sequence[Slot]) -> list[Piece]:
    """A packed ``repeated double`` field: tag, byte length, the raw doubles."""
    return [tag(number, LEN) + varint(8 * len(slots)), *slots]


def nested_field(number: int, body: Sequence[Piece]) -> list[Piece]:
    """A message-typed field (wire type LEN) whose body is itself a fixed layout."""
    return [tag(number, LEN) + varint(layout_size(body)), *body]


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
class Block:
    """Encoded messages of one length: ``rows[j]`` is the payload of the channel's message
    ``index[j]``. A channel's messages are one block (a fixed layout) or several (the scene)."""

    index: NDArray[np.intp]  # increasing
    rows: NDArray[np.uint8]  # (len(index), payload size)
