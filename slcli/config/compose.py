"""Compose the config as ``slcli run`` does, outside a Hydra app (validation, report, bench)."""

from __future__ import annotations

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig

from slcli.config.schema import register_configs
from slcli.files import conf_dir


def compose_config(overrides: list[str]) -> DictConfig:
    """Compose the config as Hydra will (without the hydra node); raises on bad overrides."""
    register_configs()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return compose(config_name="config", overrides=overrides)
