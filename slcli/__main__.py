"""``python -m slcli``: the same entry point as the ``slcli`` console script."""

from slcli.app.cli import entry

entry()
