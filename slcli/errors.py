"""Error types and the process exit codes every command shares (README "Exit codes")."""

from __future__ import annotations

import sys
from typing import Any

EXIT_OK, EXIT_FAILED_RUN, EXIT_CONFIG, EXIT_INTERNAL, EXIT_OUTPUT = 0, 1, 2, 3, 4
EXIT_INTERRUPTED = 130


class ConfigError(ValueError):
    """A configuration value outside its allowed range (exit code 2)."""


class OutputError(OSError):
    """An output file could not be written (exit code 4): the path and the OS error."""

    def __init__(self, path: object, cause: OSError) -> None:
        super().__init__(cause.errno, cause.strerror or str(cause), str(path))
        self.cause = cause

    def __str__(self) -> str:
        return f"cannot write {self.filename}: {self.strerror}"


def show_value(value: Any) -> str:
    """A config value as error messages quote it (floats in full, arrays as lists)."""
    if hasattr(value, "tolist") and not isinstance(value, float):  # a numpy array or scalar
        value = value.tolist()
    return repr(value) if isinstance(value, float) else str(value)


def fail(message: str, code: int = EXIT_CONFIG) -> int:
    """Print ``slcli: error: MESSAGE`` on stderr and return ``code`` (for ``return fail(...)``)."""
    print(f"slcli: error: {message}", file=sys.stderr)
    return code
