"""slcli: cooperative transport of a slung load by several quadrotors (Levy & Idan report).

``slcli.load_run(run_dir)`` reads a finished run back (:mod:`slcli.outputs.run_data`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from slcli.version import __version__

__all__ = ["__version__", "load_run"]

if TYPE_CHECKING:
    from slcli.outputs.run_data import load_run


def __getattr__(name: str) -> Any:
    if name == "load_run":
        from slcli.outputs.run_data import load_run  # lazy: every command imports slcli

        return load_run
    raise AttributeError(f"module 'slcli' has no attribute {name!r}")
