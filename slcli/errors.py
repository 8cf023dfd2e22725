"""Error types and the process exit codes every command shares (README "Exit codes")."""

from __future__ import annotations

import difflib
import sys
from collections.abc import Iterable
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


def did_you_mean(word: str, known: Iterable[str], prefix: str = "") -> str:
    """``"; did you mean PREFIX+NEAR?"`` naming the known words nearest ``word`` (difflib's
    ratio >= 0.6, at most three), else ``"; allowed: ALL"``: the tail of an unknown-name error."""
    names = [str(name) for name in known]
    near = difflib.get_close_matches(word, names, n=3, cutoff=0.6)
    if near:
        return f"; did you mean {' or '.join(prefix + name for name in near)}?"
    return f"; allowed: {', '.join(names)}"


def fail(message: str, code: int = EXIT_CONFIG) -> int:
    """Print ``slcli: error: MESSAGE`` on stderr and return ``code`` (for ``return fail(...)``)."""
    print(f"slcli: error: {message}", file=sys.stderr)
    return code


def first_line(error: BaseException) -> str:
    """One line for an error; Hydra's "Available options" list and the parser's position
    marker (the multi-line lexer errors of an unquoted value) are folded into it."""
    text = str(error).strip() or type(error).__name__
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    head = " ".join(lines[0].split())
    parse_error: BaseException | None = error  # Hydra's OverrideParseException, maybe wrapped
    while parse_error is not None and not isinstance(getattr(parse_error, "override", None), str):
        parse_error = parse_error.__cause__ or parse_error.__context__
    if parse_error is not None:
        detail = str(parse_error).strip().splitlines()[0]
        override = getattr(parse_error, "override")  # noqa: B009 (not typed on BaseException)
        if detail.startswith("Error parsing override"):
            detail = "not valid override syntax"
        return f"cannot parse {override!r}: {detail} (quote a value with spaces: key='...')"
    if any(line.startswith("Available options") for line in lines):
        start = next(k for k, line in enumerate(lines) if line.startswith("Available options"))
        head += "; allowed: " + ", ".join(lines[start + 1 :])
    cause = error.__cause__
    if cause is not None and str(cause).strip():
        reason = " ".join(str(cause).strip().splitlines()[0].split())
        if reason not in head:
            head += f": {reason}"
    return head
