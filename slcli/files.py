"""Files: atomic outputs and the shipped config tree.

Atomic outputs are written under a temporary name in the same folder and renamed when complete, so
a run that is killed part-way never leaves a half-written file under its final name.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(final_path: Path | str) -> Iterator[Path]:
    """Yield a temporary path beside ``final_path``; on success rename it into place."""
    final_path = Path(final_path)
    final_path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{final_path.name}.", suffix=".part", dir=final_path.parent
    )
    os.close(fd)
    tmp_path = Path(tmp_name)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        os.replace(tmp_path, final_path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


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
