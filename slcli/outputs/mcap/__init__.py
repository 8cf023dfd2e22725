"""The MCAP log of a run, for Foxglove Studio and for scripts, in four parts along the data:

- :mod:`~slcli.outputs.mcap.encoder`: protobuf wire encoding of fixed-layout messages, for all
  samples of a channel at once;
- :mod:`~slcli.outputs.mcap.channels`: the time-series channels (``/load``, ``/quadrotors``,
  ``/control``, ``/separation``, ``/allocation``): message specs and per-sample values;
- :mod:`~slcli.outputs.mcap.scene`: the Foxglove 3D scene (``/scene``, ``/tf``, ``/terrain``);
- :mod:`~slcli.outputs.mcap.container`: MCAP records, chunks, indexes, summary, atomic write.

The file is byte for byte what ``mcap.writer.Writer`` writes from the same payloads, and every
payload decodes with the protobuf library to the logged values (tests/outputs/).
"""

from slcli.outputs.mcap.container import (
    FOXGLOVE_LAYOUT,
    read_messages,
    read_metadata,
    read_topic_messages,
    write_run_mcap,
)

__all__ = [
    "FOXGLOVE_LAYOUT",
    "read_messages",
    "read_metadata",
    "read_topic_messages",
    "write_run_mcap",
]
