"""Files: atomic outputs and the shipped config tree.

Atomic outputs are written under a temporary name in the same folder and renamed when complete, so
a run that is killed part-way never leaves a half-written file under its final name.
"""

from __future__ import annotations

import contextlib
import fcntl
import importlib.util
import json
import os
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from slcli.errors import OutputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(final_path: Path | str) -> Iterator[Path]:
    """Yield a temporary path beside ``final_path``; on success rename it into place.

    Any failure (an exception, an interrupt) removes the temporary file; an OSError (disk full,
    permission, a bad path) is raised as :class:`~slcli.errors.OutputError` naming the path.
    """
    final_path = Path(final_path)
    # A signal between creating the file and entering the cleanup below would leave it behind:
    # SIGINT/SIGTERM wait (blocked) until the cleanup is in place.
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        final_path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{final_path.name}.", suffix=PART_SUFFIX, dir=final_path.parent
        )
        os.close(fd)
    except OSError as error:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        raise OutputError(final_path, error) from error
    tmp_path = Path(tmp_name)
    try:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # a pending signal is handled here
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp_path, final_path)
    except OutputError:
        tmp_path.unlink(missing_ok=True)
        raise
    except OSError as error:
        tmp_path.unlink(missing_ok=True)
        raise OutputError(final_path, error) from error
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


PART_SUFFIX = ".part"


def check_writable(folder: Path) -> None:
    """Make ``folder`` and write (then remove) a file in it, so that a command can refuse an
    unwritable output before it starts its work; raises :class:`~slcli.errors.OutputError`."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(prefix=".slcli.", dir=folder):
            pass
    except OSError as error:
        raise OutputError(folder, error) from error


def remove_part_files(folder: Path) -> None:
    """Remove the temporary files a killed run left in ``folder`` and its subfolders."""
    for part in folder.rglob(f".*{PART_SUFFIX}"):
        part.unlink(missing_ok=True)


class DirectoryInUse(RuntimeError):
    """Another process holds the lock of this folder."""


@contextlib.contextmanager
def exclusive_dir(folder: Path) -> Iterator[None]:
    """Hold ``folder/.slcli.lock`` (an advisory flock, released when the process ends, even
    when it is killed) for the block; raises :class:`DirectoryInUse` if another process holds
    it, or :class:`~slcli.errors.OutputError` if the folder cannot be written."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        handle: IO[str] = open(folder / ".slcli.lock", "a+")  # noqa: SIM115 (held for the block)
    except OSError as error:
        raise OutputError(folder, error) from error
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            owner = handle.read()
            raise DirectoryInUse(f"{folder} is in use by another slcli run ({owner})") from None
        handle.truncate(0)
        handle.write(f"pid {os.getpid()}")
        handle.flush()
        yield


def write_text_atomic(final_path: Path | str, text: str) -> None:
    with atomic_path(final_path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json_atomic(final_path: Path | str, obj: Any) -> None:
    write_text_atomic(final_path, json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n")


def conf_dir() -> Path:
    """The Hydra config tree: the installed ``slcli.conf`` package data, else ``conf/`` beside
    the source tree (a checkout that is not installed)."""
    spec = importlib.util.find_spec("slcli.conf")
    if spec is not None and spec.submodule_search_locations:
        installed = Path(next(iter(spec.submodule_search_locations)))
        if (installed / "config.yaml").exists():
            return installed
    return Path(__file__).resolve().parent.parent / "conf"
