"""One sweep job in a launcher's worker: Hydra's ``execute_job``, its config composed once per set
of config-group choices.

Hydra composes every job of a sweep from scratch (``load_sweep_config``: the defaults list, every
YAML file, the structured schemas): ~0.2 s a job, as long as a 60-s simulation. Most sweeps only
set values (``plant.load.mass_kg=0.38,0.40,...``) on one choice of config groups. Here a worker
composes each distinct choice of groups once, with Hydra, and gives every job a copy of it with
the job's value overrides applied the way Hydra applies them after composing
(``ConfigLoaderImpl._apply_overrides_to_config``), its ``hydra.overrides.task`` and
``hydra.job.override_dirname`` set as Hydra sets them. A job with anything else (a group
choice, ``+key``, ``~key``, a ``hydra.`` key, a dict value) is composed by Hydra as before. The
result is the config Hydra composes, key for key (tested on the shipped sweeps).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any

from hydra._internal.config_loader_impl import ConfigLoaderImpl, get_overrides_dirname
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override, OverrideType
from hydra.core.singleton import Singleton
from hydra.core.utils import JobReturn, run_job, setup_globals
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, OmegaConf, open_dict

#: This worker's compositions: (sweep dir, the job's other overrides) -> the composed config.
_COMPOSED: dict[tuple[str, tuple[str, ...]], DictConfig] = {}
#: The sweep whose Hydra globals this worker holds (restoring them re-scans every plugin).
_STATE_OF: list[str] = []


def _sets_a_value(override: Override, loader: Any) -> bool:
    """``key=value`` on a plain key (not a config group: Hydra's own test), nothing else."""
    return (
        override.type == OverrideType.CHANGE
        and override.package is None
        and not override.is_hydra_override()
        and not isinstance(override.value(), dict)
        and not loader.repository.group_exists(override.key_or_group)
    )


def sweep_job_config(
    hydra_context: HydraContext, master: DictConfig, overrides: Sequence[str]
) -> DictConfig:
    """The config of the sweep job with ``overrides``: Hydra's ``load_sweep_config``."""
    loader = hydra_context.config_loader
    parsed = OverridesParser.create().parse_overrides(list(overrides))
    values = [o for o in parsed if _sets_a_value(o, loader)]
    others = tuple(str(o.input_line) for o in parsed if o not in values)
    key = (str(master.hydra.sweep.dir), others)
    if key not in _COMPOSED:
        _COMPOSED[key] = loader.load_sweep_config(master, list(others))
    cfg = copy.deepcopy(_COMPOSED[key])
    ConfigLoaderImpl._apply_overrides_to_config(values, cfg)
    task = [o for o in parsed if not o.is_hydra_override()]
    names = cfg.hydra.job.config.override_dirname
    with open_dict(cfg.hydra):
        cfg.hydra.overrides.task = [str(o.input_line) for o in task]
        cfg.hydra.job.override_dirname = get_overrides_dirname(
            overrides=task,
            kv_sep=names.kv_sep,
            item_sep=names.item_sep,
            exclude_keys=names.exclude_keys,
        )
    OmegaConf.copy_cache(from_config=master, to_config=cfg)
    return cfg


def execute_job(
    idx: int,
    overrides: Sequence[str],
    hydra_context: HydraContext,
    config: DictConfig,
    task_function: TaskFunction,
    singleton_state: dict[Any, Any],
) -> JobReturn:
    """Hydra's joblib ``execute_job`` with :func:`sweep_job_config`, without the job's table
    (``logging.table``: the launcher prints a line); Hydra's globals (config store, plugins) are
    restored once per worker and sweep, not for every job (~30 ms each), and the job's config
    is made Hydra's by ``run_job`` alone (each ``set_config`` copies the ``hydra`` node, ~5 ms)."""
    setup_globals()
    sweep = str(config.hydra.sweep.dir)
    if sweep not in _STATE_OF:
        Singleton.set_state(singleton_state)
        _STATE_OF[:] = [sweep]
    sweep_config = sweep_job_config(hydra_context, config, overrides)
    with open_dict(sweep_config):
        sweep_config.hydra.job.id = f"{sweep_config.hydra.job.name}_{idx}"
        sweep_config.hydra.job.num = idx
        if "logging" in sweep_config:  # the launcher prints one line per job instead
            sweep_config.logging.table = False
    return run_job(
        hydra_context=hydra_context,
        config=sweep_config,
        task_function=task_function,
        job_dir_key="hydra.sweep.dir",
        job_subdir_key="hydra.sweep.subdir",
    )
