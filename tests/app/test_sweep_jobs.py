"""A sweep job's config composed once per choice of config groups (issue 15) is the config Hydra
composes for it (``load_sweep_config``), key for key: on every shipped sweep, on plain value
sweeps, with group choices mixed in, and for a value the config cannot hold."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from hydra import initialize_config_dir
from hydra._internal.callbacks import Callbacks
from hydra.core.global_hydra import GlobalHydra
from hydra.types import HydraContext, RunMode
from omegaconf import OmegaConf

from hydra_plugins.slcli_plugins import jobs
from slcli.config.registration import register_configs
from slcli.files import conf_dir

SWEEPS = sorted(p.stem for p in (conf_dir() / "sweep").glob("*.yaml"))


@pytest.fixture
def loader() -> Iterator[Any]:
    register_configs()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        yield GlobalHydra.instance().config_loader()


def _both(loader: Any, base: list[str], job: list[str]) -> tuple[Any, Any]:
    master = loader.load_configuration(
        "config", [*base, "hydra.sweep.dir=/tmp/sweep"], run_mode=RunMode.MULTIRUN
    )
    context = HydraContext(config_loader=loader, callbacks=Callbacks())
    jobs._COMPOSED.clear()
    jobs.sweep_job_config(context, master, job)  # the first job composes ...
    ours = jobs.sweep_job_config(context, master, job)  # ... later ones copy (the cached path)
    return loader.load_sweep_config(master, job), ours


def _same(hydra_cfg: Any, ours: Any) -> None:
    assert OmegaConf.to_container(ours, resolve=False) == OmegaConf.to_container(
        hydra_cfg, resolve=False
    )
    task = [k for k in hydra_cfg if k != "hydra"]
    assert OmegaConf.to_container(OmegaConf.masked_copy(ours, task), resolve=True) == (
        OmegaConf.to_container(OmegaConf.masked_copy(hydra_cfg, task), resolve=True)
    )


@pytest.mark.parametrize("name", SWEEPS)
def test_every_shipped_sweep_job_is_hydras(loader: Any, name: str) -> None:
    spec = yaml.safe_load((conf_dir() / "sweep" / f"{name}.yaml").read_text())
    params = spec["hydra"]["sweeper"]["params"]
    values = [  # the last choice of each (Optuna's intervals and ranges are not one value)
        f"{key}={str(choices).split(',')[-1].strip()}"
        for key, choices in params.items()
        if "(" not in str(choices)
    ]
    job = [f"+sweep={name}", *values]
    hydra_cfg, ours = _both(loader, [f"+sweep={name}"], job)
    _same(hydra_cfg, ours)
    assert ours.hydra.overrides.task == job


@pytest.mark.parametrize(
    "job",
    [
        ["scenario=nominal", "logging.figures=false", "plant.load.mass_kg=0.38"],
        ["plant.load.mass_kg=0.42", "scenario=hover", "sim.dt_s=0.0005"],  # a value first
        ["scenario=offset_attachment", "allocation=slsqp", "allocation.cone_half_angle_deg=40"],
        ["scenario=hover", "+experiment=report_faithful", "load_controller.integral=none"],
    ],
)
def test_value_jobs_are_hydras(loader: Any, job: list[str]) -> None:
    hydra_cfg, ours = _both(loader, [j for j in job if "=" in j and "." not in j], job)
    _same(hydra_cfg, ours)


def test_a_value_the_config_cannot_hold_fails_as_in_hydra(loader: Any) -> None:
    for job in (["plant.load.mass_kg=abc"], ["plant.load.no_such_key=1"]):
        with pytest.raises(Exception) as hydra_error:
            _both(loader, [], job)
        assert type(hydra_error.value).__name__ == "ConfigCompositionException"
        master = loader.load_configuration(
            "config", ["hydra.sweep.dir=/tmp/sweep"], run_mode=RunMode.MULTIRUN
        )
        context = HydraContext(config_loader=loader, callbacks=Callbacks())
        with pytest.raises(type(hydra_error.value)):
            jobs.sweep_job_config(context, master, job)


def test_a_job_with_only_group_choices_is_composed_by_hydra(loader: Any, tmp_path: Path) -> None:
    hydra_cfg, ours = _both(loader, [], ["scenario=hover", "allocation=least_norm"])
    _same(hydra_cfg, ours)
