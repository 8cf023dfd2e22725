"""The config's identity: its hash (``config_hash`` in summary.json, used by ``resume``), the
resolved YAML written into the MCAP metadata and the unresolved YAML of a run's ``.hydra/``."""

from __future__ import annotations

import hashlib
import json
from typing import Any

import yaml
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf._utils import get_omega_conf_dumper

#: Keys that do not change the result and so stay out of the config hash (``analyze`` and
#: ``tune`` configure other commands, not the run).
NON_PHYSICAL_KEYS = (
    "resume", "sim.progress", "logging.figures", "logging.table", "logging.video", "analyze",
    "tune",
)  # fmt: skip


def config_hash(cfg: DictConfig) -> str:
    """SHA-256 (first 16 hex digits) of the resolved config without presentation-only keys
    (hashed as sorted-key JSON: a tenth of the time of OmegaConf's YAML)."""
    data = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(data, dict)
    for key in NON_PHYSICAL_KEYS:
        node: Any = data
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.get(part, {}) if isinstance(node, dict) else {}
        if isinstance(node, dict):
            node.pop(leaf, None)
    text = json.dumps(data, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


#: libyaml's emitter when PyYAML has it (its wheels do): same text as OmegaConf.to_yaml, 6x faster.
_YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


class _ConfigDumper(_YAML_DUMPER):  # type: ignore[misc,valid-type]
    """:data:`_YAML_DUMPER` quoting the strings that read as a bool or a number as OmegaConf's
    own dumper does (an unresolved config holds such strings: ``'1e-3'``, ``'yes'``)."""


_ConfigDumper.add_representer(str, get_omega_conf_dumper().str_representer)


def resolved_yaml(cfg: DictConfig) -> str:
    """The resolved config as YAML (the text of ``OmegaConf.to_yaml(cfg, resolve=True)``)."""
    data = OmegaConf.to_container(cfg, resolve=True)
    return yaml.dump(data, Dumper=_YAML_DUMPER, sort_keys=False, allow_unicode=True)


def config_yaml(cfg: DictConfig | ListConfig) -> str:
    """The config as YAML, unresolved: the text of ``OmegaConf.to_yaml(cfg)`` (what Hydra writes
    into a run's ``.hydra/``), a third of its time."""
    data = OmegaConf.to_container(cfg, enum_to_str=True)
    return yaml.dump(
        data, Dumper=_ConfigDumper, default_flow_style=False, allow_unicode=True, sort_keys=False
    )
