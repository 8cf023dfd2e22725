"""Compose the config as ``slcli run`` does, outside a Hydra app (validation, report, bench) or
inside one (a tuning trial's runs, a sweep callback)."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig

from hydra_plugins.slcli_plugins.searchpath import USER_CONFIG_DIR_ENV
from slcli.config.registration import register_configs
from slcli.files import conf_dir


@contextlib.contextmanager
def user_config_dir(user_dir: Path | None) -> Iterator[None]:
    """Put a user's ``--config-dir`` tree first in Hydra's search path for the block.

    Its files add to *and* replace the built-in ones of the same name (``scenario/nominal.yaml``);
    Hydra's own ``--config-dir`` would search it after the built-in tree. The search-path plugin
    ``hydra_plugins.slcli_plugins.searchpath`` reads the folder from ``SLCLI_USER_CONFIG_DIR``.
    """
    saved = os.environ.pop(USER_CONFIG_DIR_ENV, None)
    if user_dir is not None:
        os.environ[USER_CONFIG_DIR_ENV] = str(user_dir.resolve())
    try:
        yield
    finally:
        os.environ.pop(USER_CONFIG_DIR_ENV, None)
        if saved is not None:
            os.environ[USER_CONFIG_DIR_ENV] = saved


def compose_config(overrides: list[str], user_dir: Path | None = None) -> DictConfig:
    """Compose the config as Hydra will (without the hydra node); raises on bad overrides.

    Inside a running Hydra app (its config dir is this one) the app's Hydra composes it."""
    register_configs()
    if GlobalHydra.instance().is_initialized():
        return compose(config_name="config", overrides=overrides)
    with (
        user_config_dir(user_dir),
        initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"),
    ):
        return compose(config_name="config", overrides=overrides)
