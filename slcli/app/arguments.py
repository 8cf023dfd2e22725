"""The ``key=value`` arguments of the commands that are not Hydra apps (``slcli report``,
``slcli feasibility``, ``slcli render``, ``slcli export``): each command reads its own keys
(report and feasibility pass the rest on as overrides)."""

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


def run_dir_arguments(args: list[str], usage: str) -> tuple[Path, list[str]]:
    """(RUN_DIR, the key=value arguments after it) of ``slcli render|export RUN_DIR ...``."""
    if not args or "=" in args[0]:
        raise ConfigError(f"RUN_DIR missing: slcli {usage}")
    return Path(args[0]), args[1:]


def positive_number(key: str, value: str, largest: float = math.inf) -> float:
    """``value`` as a finite number > 0 (and <= ``largest``), else a one-line ConfigError."""
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not (math.isfinite(number) and 0.0 < number <= largest):
        bound = f" and <= {largest:g}" if math.isfinite(largest) else ""
        raise ConfigError(f"{key}={value}: must be a finite number > 0{bound}")
    return number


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
