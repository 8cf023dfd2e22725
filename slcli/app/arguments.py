"""The ``key=value`` arguments of the commands that are not Hydra apps (``slcli report``,
``slcli feasibility``): each command reads its own keys and passes the rest on as overrides."""

from __future__ import annotations

from collections.abc import Iterator

from slcli.errors import ConfigError


def key_values(args: list[str], usage: str) -> Iterator[tuple[str, str, str]]:
    """(argument, key, value) of each argument in order; one without a value is a
    :class:`ConfigError` ``'ARG': slcli USAGE`` (raised when the loop reaches it)."""
    for arg in args:
        key, _, value = arg.partition("=")
        if not value:
            raise ConfigError(f"{arg!r}: slcli {usage}")
        yield arg, key, value
