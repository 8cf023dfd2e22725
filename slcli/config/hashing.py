"""The config's identity: its hash (``config_hash`` in summary.json, used by ``resume``) and the
resolved YAML written into the MCAP metadata."""

from __future__ import annotations

import hashlib
import json
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf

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


def resolved_yaml(cfg: DictConfig) -> str:
    """The resolved config as YAML (the text of ``OmegaConf.to_yaml(cfg, resolve=True)``)."""
    data = OmegaConf.to_container(cfg, resolve=True)
    return yaml.dump(data, Dumper=_YAML_DUMPER, sort_keys=False, allow_unicode=True)
