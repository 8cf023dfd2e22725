"""slcli's sweepers: one sweep at a time in a sweep dir, and no job composed up front.

Both hold the sweep dir's lock (``.slcli.lock``, as a run holds its run dir's) from their setup
to the end of the process or :func:`release_sweep_dir`: a second sweep into the same
``hydra.sweep.dir`` is refused before it writes anything (exit 2), so no sweep overwrites the
jobs of another.

``PerJobBasicSweeper`` is Hydra's basic sweeper without its up-front check that every job can be
composed (``validate_batch_is_legal``), which aborts the whole sweep before any job runs when one
value cannot be composed (``-m plant.load.mass_kg=0.4,abc``); the isolating launchers
(:mod:`hydra_plugins.slcli_plugins.launcher`) give such a job its own ``invalid`` row instead.

``CheckedOptunaSweeper`` is the Optuna sweeper of ``+sweep=tune_lqr`` with its trial counts
checked (``n_trials``, ``n_jobs`` >= 1) and its ``optimization_results.yaml`` complete or absent.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.types import HydraContext, TaskFunction
from hydra_plugins.hydra_optuna_sweeper.optuna_sweeper import OptunaSweeper
from omegaconf import DictConfig

from slcli.errors import ConfigError, OutputError
from slcli.files import DirectoryInUse, exclusive_dir

#: The lock of the sweep dir this process sweeps into.
_SWEEP_LOCK = contextlib.ExitStack()


def hold_sweep_dir(config: DictConfig) -> None:
    """Take the lock of ``hydra.sweep.dir``; ConfigError when another sweep holds it."""
    sweep_dir = Path(str(config.hydra.sweep.dir))
    _SWEEP_LOCK.close()
    try:
        _SWEEP_LOCK.enter_context(exclusive_dir(sweep_dir))
    except DirectoryInUse as error:
        raise ConfigError(f"{error}; give this sweep its own hydra.sweep.dir") from None


def release_sweep_dir() -> None:
    """Release the sweep dir's lock (the end of the process releases it too)."""
    _SWEEP_LOCK.close()


class PerJobBasicSweeper(BasicSweeper):
    """``BasicSweeper``; a job that cannot be composed is reported by the launcher."""

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction,
              config: DictConfig) -> None:  # fmt: skip
        hold_sweep_dir(config)
        super().setup(hydra_context=hydra_context, task_function=task_function, config=config)

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        """Nothing up front: each job is composed (and may fail alone) where it runs."""


RESULTS_FILE = "optimization_results.yaml"


class CheckedOptunaSweeper(OptunaSweeper):
    """Hydra's Optuna sweeper with its settings checked before the first trial and its results
    file removed when it could not be written whole (the disk full: OmegaConf.save leaves a
    truncated file)."""

    def __init__(self, **settings: Any) -> None:
        self.trials = {k: settings.get(k) for k in ("n_trials", "n_jobs")}
        super().__init__(**settings)

    def setup(self, *, hydra_context: HydraContext, task_function: TaskFunction,
              config: DictConfig) -> None:  # fmt: skip
        for key, value in self.trials.items():
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"hydra.sweeper.{key}={value}: must be a whole number >= 1")
        hold_sweep_dir(config)
        self.sweep_dir = Path(str(config.hydra.sweep.dir))
        super().setup(hydra_context=hydra_context, task_function=task_function, config=config)

    def sweep(self, arguments: list[str]) -> None:
        results = self.sweep_dir / RESULTS_FILE
        try:
            super().sweep(arguments)
        except OSError as error:
            results.unlink(missing_ok=True)
            raise OutputError(results, error) from error
