"""The time-series channels of an MCAP log as tables: one column per field, one row per message.

Columns are named as Foxglove's message paths name the fields: ``position_x_m`` for a scalar,
``distance_m[2]`` for element 2 of a repeated number, ``quadrotors[1].thrust_N`` for a field of
element 1 of a repeated message (:mod:`slcli.outputs.mcap.channels` lists the fields). Only the
``slcli.*`` channels are tables; the Foxglove scene (``/scene``, ``/tf``, ``/terrain``) draws the
same samples decimated.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from operator import attrgetter
from pathlib import Path
from typing import Any

import numpy as np
from google.protobuf.descriptor import Descriptor
from numpy.typing import NDArray

from slcli.outputs.mcap.container import Message, read_messages, read_topic_schemas

#: The schema prefix of the time-series channels (the scene uses ``foxglove.``).
SCHEMA_PREFIX = "slcli."

Values = Callable[[Any], list[float]]


def _numbers(names: Sequence[str]) -> Values:
    get = attrgetter(*names)  # one C loop over the run of fields

    def read(message: Any) -> list[float]:
        values: Any = get(message)  # a tuple for two names or more, else the value
        return list(values) if len(names) > 1 else [values]

    return read


def _repeated_numbers(name: str) -> Values:
    def read(message: Any) -> list[float]:
        return list(getattr(message, name))

    return read


def _repeated_messages(name: str, element: Values) -> Values:
    def read(message: Any) -> list[float]:
        return [v for item in getattr(message, name) for v in element(item)]

    return read


def _flattener(descriptor: Descriptor, sample: Any, prefix: str = "") -> tuple[list[str], Values]:
    """The column names of a message of ``descriptor`` and a function giving its values in that
    order; repeated fields take their length from ``sample`` (every message of a channel has the
    same layout)."""
    names: list[str] = []
    parts: list[Values] = []
    run: list[str] = []  # consecutive number fields, read together
    for field in descriptor.fields:
        name = field.name
        value = getattr(sample, name)
        if not hasattr(value, "__len__"):  # a number (not a repeated field)
            names.append(prefix + name)
            run.append(name)
            continue
        if run:
            parts.append(_numbers(run))
            run = []
        if field.message_type is None:
            names += [f"{prefix}{name}[{k}]" for k in range(len(value))]
            parts.append(_repeated_numbers(name))
        elif len(value):
            for k, item in enumerate(value):
                names += _flattener(field.message_type, item, f"{prefix}{name}[{k}].")[0]
            parts.append(_repeated_messages(name, _flattener(field.message_type, value[0])[1]))
    if run:
        parts.append(_numbers(run))

    def read(message: Any) -> list[float]:
        return [v for part in parts for v in part(message)]

    return names, read


def channel_table(messages: Sequence[Message]) -> dict[str, NDArray[np.float64]]:
    """The columns of one channel's decoded messages, in field order."""
    if not messages:
        return {}
    sample = messages[0][1]
    names, values = _flattener(sample.DESCRIPTOR, sample)
    rows = np.array([values(m) for _, m in messages], dtype=np.float64).reshape(-1, len(names))
    return {name: rows[:, k] for k, name in enumerate(names)}


def read_tables(path: Path) -> dict[str, dict[str, NDArray[np.float64]]]:
    """Every ``slcli.*`` channel of the file as columns, by topic in file order."""
    schemas = read_topic_schemas(path)
    topics = [topic for topic, schema in schemas.items() if schema.startswith(SCHEMA_PREFIX)]
    messages = read_messages(path, topics)
    return {topic: channel_table(messages[topic]) for topic in topics}
