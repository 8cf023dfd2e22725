"""A user's ``--config-dir`` first in Hydra's config search path (see slcli.config.compose)."""

from __future__ import annotations

import os

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin

#: The environment variable through which slcli names the user's config tree to this plugin.
USER_CONFIG_DIR_ENV = "SLCLI_USER_CONFIG_DIR"


class UserConfigDirFirst(SearchPathPlugin):
    """Prepends the user's tree, so its files add to and replace the built-in ones."""

    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        user_dir = os.environ.get(USER_CONFIG_DIR_ENV)
        if user_dir:
            search_path.prepend(provider="slcli-user", path=f"file://{user_dir}")
