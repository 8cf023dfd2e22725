"""Compose the config as ``slcli run`` does, outside a Hydra app (validation, report, bench) or
inside one (a tuning trial's runs, a sweep callback)."""

from __future__ import annotations

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig

from slcli.config.schema import register_configs
from slcli.files import conf_dir


def compose_config(overrides: list[str]) -> DictConfig:
    """Compose the config as Hydra will (without the hydra node); raises on bad overrides.

    Inside a running Hydra app (its config dir is this one) the app's Hydra composes it."""
    register_configs()
    if GlobalHydra.instance().is_initialized():
        return compose(config_name="config", overrides=overrides)
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return compose(config_name="config", overrides=overrides)
