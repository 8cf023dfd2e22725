"""Error types and the process exit codes every command shares (README "Exit codes")."""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

EXIT_OK, EXIT_FAILED_RUN, EXIT_CONFIG, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class ConfigError(ValueError):
    """A configuration value outside its allowed range (exit code 2)."""


def show_value(value: Any) -> str:
    """A config value as error messages quote it (floats in full, arrays as lists)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    return repr(value) if isinstance(value, float) else str(value)


def fail(message: str, code: int = EXIT_CONFIG) -> int:
    """Print ``slcli: error: MESSAGE`` on stderr and return ``code`` (for ``return fail(...)``)."""
    print(f"slcli: error: {message}", file=sys.stderr)
    return code
