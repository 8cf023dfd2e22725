"""The on-disk LQR gain cache: a known design never imports python-control (~1 s) again.

Gains live in ``$SLCLI_CACHE_DIR`` (else ``$XDG_CACHE_HOME/slcli`` or ``~/.cache/slcli``), keyed by
a digest of A, B, Q, R and python-control's version; an entry of the wrong shape or with
non-finite values is recomputed and replaced.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.metadata
import os
from pathlib import Path

import numpy as np

from slcli.files import atomic_path


def lqr_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Continuous-time LQR gain with python-control (u = -K x), kept in the gain cache.

    Importing python-control costs about 1 s (it pulls in scipy.signal and matplotlib), more
    than a whole nominal run; a cached gain loads in well under a millisecond, so a process that
    meets a known design (every sweep job, every repeated run) never imports it.
    """
    path = _cached_gain_path(a, b, q, r)
    if path is not None:
        with contextlib.suppress(OSError, ValueError, EOFError):  # absent or unreadable
            cached = np.load(path)
            if cached.shape == (b.shape[1], a.shape[0]) and np.isfinite(cached).all():
                return cached
    import control  # lazy: start-up time (python-control is slow to import)

    gain = np.asarray(control.lqr(a, b, q, r)[0], dtype=float)
    if path is not None:
        with contextlib.suppress(OSError), atomic_path(path) as tmp, open(tmp, "wb") as stream:
            np.save(stream, gain)
    return gain


def gain_cache_dir() -> Path | None:
    """Where LQR gains are kept: ``$SLCLI_CACHE_DIR``, else ``$XDG_CACHE_HOME/slcli`` or
    ``~/.cache/slcli``; ``SLCLI_CACHE_DIR=""`` turns the cache off (None)."""
    configured = os.environ.get("SLCLI_CACHE_DIR")
    if configured is not None:
        return Path(configured) if configured else None
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "slcli"


def _cached_gain_path(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> Path | None:
    """The cache file of this design: a digest of the exact matrices and python-control's
    version (so an upgrade recomputes)."""
    folder = gain_cache_dir()
    if folder is None:
        return None
    digest = hashlib.sha256(importlib.metadata.version("control").encode())
    for matrix in (a, b, q, r):
        m = np.ascontiguousarray(matrix, dtype=float)
        digest.update(str(m.shape).encode())
        digest.update(m.tobytes())
    return folder / "lqr" / f"{digest.hexdigest()[:32]}.npy"
