"""``python -m slcli``: the same entry point as the ``slcli`` console script."""

import sys

from slcli.app.cli import main

sys.exit(main())
