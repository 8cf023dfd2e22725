"""slcli's config in Hydra: the schema in the ConfigStore, the arithmetic resolvers of the
sweep configs, and slcli's Hydra plugins."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from slcli.config.schema import Config


def register_configs() -> None:
    """The schema in Hydra's ConfigStore, and arithmetic resolvers for sweep configs."""
    ConfigStore.instance().store(name="slcli_schema", node=Config)
    resolvers: dict[str, Callable[..., float]] = {
        "mul": lambda a, b: float(a) * float(b),
        "add": lambda a, b: float(a) + float(b),
        "div": lambda a, b: float(a) / float(b),
        "cos_deg": lambda a: math.cos(math.radians(float(a))),
        "sin_deg": lambda a: math.sin(math.radians(float(a))),
    }
    for name, function in resolvers.items():
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, function)
    register_plugins()


def register_plugins() -> None:
    """slcli's Hydra plugins (``hydra_plugins.slcli_plugins``), registered by hand: Hydra finds
    plugins by scanning the ``hydra_plugins`` folders on sys.path, which an editable install
    does not put there. Registering twice is harmless (Hydra keeps each class once).

    Hydra's first scan re-executes the modules of the plugins it finds (its own sweeper and the
    joblib launcher among them): ours subclass them, so they are imported after that scan."""
    from hydra.core.plugins import Plugins  # lazy: with the plugin imports it orders

    plugins = Plugins.instance()  # the scan, before the subclasses below are made
    from hydra_plugins.slcli_plugins import launcher, searchpath, sweeper  # lazy: after the scan

    for plugin in (
        launcher.IsolatingBasicLauncher,
        launcher.IsolatingJoblibLauncher,
        sweeper.PerJobBasicSweeper,
        sweeper.CheckedOptunaSweeper,
        launcher.IsolatingLocalLauncher,
        launcher.IsolatingSlurmLauncher,
        searchpath.UserConfigDirFirst,
    ):
        plugins.register(plugin)
    launcher.register_isolating_launchers()
    # The tuning presets sample with MOTPE, the multi-objective TPE of their shipped results;
    # Optuna 2.9+ marks the class deprecated (TPESampler equals it only with MOTPE's private
    # weight function). The notice is about Optuna's API, not the user's input: not printed on
    # every tuning. (Set here, not on the sweeper's import: Hydra's plugin scan imports inside
    # warnings.catch_warnings, which would drop it.)
    warnings.filterwarnings("ignore", "MOTPESampler has been deprecated", FutureWarning)
