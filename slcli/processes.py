"""What this process may do with a second core: fork helpers (the figure drawers of a run,
the first run's compile child)."""

from __future__ import annotations

import contextlib
import os
import signal
import sys


def second_core_available() -> bool:
    """Whether a run can fork helpers onto a second core: Linux (fork is safe there with the
    libraries slcli loads) and more than one core."""
    return sys.platform == "linux" and (os.cpu_count() or 1) > 1


def kill_and_reap(pid: int, group: bool = False) -> None:
    """SIGKILL a forked helper (with ``group``: its whole process group, the helper being its
    leader) and reap it; nothing happens if it is gone already."""
    with contextlib.suppress(ProcessLookupError):
        (os.killpg if group else os.kill)(pid, signal.SIGKILL)
    with contextlib.suppress(ChildProcessError):
        os.waitpid(pid, 0)
