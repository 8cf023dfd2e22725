"""The ``key=value`` arguments of the commands that are not Hydra apps (``slcli report``,
``slcli feasibility``): each command reads its own keys and passes the rest on as overrides."""

from __future__ import annotations

import math
import tempfile
from collections.abc import Iterator
from pathlib import Path

from slcli.errors import ConfigError, OutputError


def key_values(args: list[str], usage: str) -> Iterator[tuple[str, str, str]]:
    """(argument, key, value) of each argument in order; one without a value is a
    :class:`ConfigError` ``'ARG': slcli USAGE`` (raised when the loop reaches it)."""
    for arg in args:
        key, _, value = arg.partition("=")
        if not value:
            raise ConfigError(f"{arg!r}: slcli {usage}")
        yield arg, key, value


def output_dir(value: str) -> Path:
    """The ``out=DIR`` of a command, created and found writable before the command's work (a
    file is created and removed there); :class:`~slcli.errors.OutputError` (exit 4) if not."""
    folder = Path(value)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        raise OutputError(folder, error) from error
    return folder


def positive(key: str, value: str, high: float) -> float:
    """``key=value`` as a finite number in (0, ``high``], else a ConfigError naming both."""
    try:
        result = float(value)
    except ValueError:
        result = math.nan
    if not (math.isfinite(result) and 0 < result <= high):
        raise ConfigError(f"{key}={value}: must be a finite number in (0, {high:g}]")
    return result
