"""Every default has one value: where a shipped YAML restates a default of the code (a schema
dataclass, a plugin's field), the two must be equal; the YAML's deliberate choices are listed."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest
import yaml
from hydra.utils import get_object
from omegaconf import OmegaConf

from slcli.config.compose import compose_config
from slcli.config.schema import Config
from slcli.files import conf_dir


def _defaults(cls: Any) -> dict[str, Any]:
    """{field: default} of a dataclass (factories called; nested dataclasses as mappings)."""
    values = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            values[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            values[f.name] = f.default_factory()
    return values


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {k: _plain(v) for k, v in dataclasses.asdict(value).items()}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _schema_pairs(cls: Any, node: Any, prefix: str) -> list[tuple[str, Any, Any]]:
    """(key, code default, composed value) of every schema field the composition sets."""
    pairs = []
    for name, default in _defaults(cls).items():
        if node is None or name not in node:
            continue
        if dataclasses.is_dataclass(default):
            pairs += _schema_pairs(type(default), node[name], f"{prefix}{name}.")
        elif str(default) != "???":  # MISSING: the YAML must give it
            pairs.append((f"{prefix}{name}", _plain(default), node[name]))
    return pairs


def test_the_default_composition_equals_the_schema_defaults() -> None:
    """The default YAML files (plant=report, sim, logging, fault=none, terrain=none) against
    the schema dataclasses: equal wherever both give a value."""
    composed = OmegaConf.to_container(compose_config([]), resolve=True)
    assert isinstance(composed, dict)
    composed.pop("scenario")  # each scenario file is a variant of its own, not the default
    pairs = _schema_pairs(Config, composed, "")
    assert len(pairs) > 40
    differ = [(key, code, yaml_value) for key, code, yaml_value in pairs if code != yaml_value]
    assert not differ, differ


#: (YAML under conf/, its node holding the plugin, the keys the YAML sets on purpose)
PLUGIN_FILES = (
    ("study/monte_carlo.yaml", "study", {"failure_below"}),
    ("uncertainty/none.yaml", "", set()),
    ("wind/dryden.yaml", "", {"mean_mps"}),
    ("wind/constant.yaml", "", {"mean_mps"}),
    ("terrain/geotiff.yaml", "surface", {"path"}),
    ("terrain/jacksboro.yaml", "surface", set()),
)


@pytest.mark.parametrize(
    ("path", "node", "chosen"), PLUGIN_FILES, ids=[p for p, *_ in PLUGIN_FILES]
)
def test_a_plugins_yaml_restates_its_defaults_unchanged(
    path: str, node: str, chosen: set[str]
) -> None:
    data = yaml.safe_load((Path(conf_dir()) / path).read_text())
    for part in filter(None, node.split(".")):
        data = data[part]
    plugin = get_object(data["_target_"])
    defaults = _defaults(plugin)
    restated = {k: v for k, v in data.items() if k != "_target_" and k not in chosen}
    assert set(restated) <= set(defaults), set(restated) - set(defaults)
    differ = {k: (v, _plain(defaults[k])) for k, v in restated.items() if _plain(defaults[k]) != v}
    assert not differ, differ
