"""What this process may do with a second core: fork helpers (the figure drawers of a run,
the first run's compile child)."""

from __future__ import annotations

import os
import sys


def second_core_available() -> bool:
    """Whether a run can fork helpers onto a second core: Linux (fork is safe there with the
    libraries slcli loads) and more than one core."""
    return sys.platform == "linux" and (os.cpu_count() or 1) > 1
