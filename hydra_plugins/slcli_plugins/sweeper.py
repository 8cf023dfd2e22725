"""Hydra's basic sweeper without its up-front check that every job can be composed.

That check (``validate_batch_is_legal``) aborts the whole sweep before any job runs when one value
cannot be composed (``-m plant.load.mass_kg=0.4,abc``); the isolating launcher
(:mod:`hydra_plugins.slcli_plugins.launcher`) gives such a job its own ``invalid`` row instead.
"""

from __future__ import annotations

from collections.abc import Sequence

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper


class PerJobBasicSweeper(BasicSweeper):
    """``BasicSweeper``; a job that cannot be composed is reported by the launcher."""

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        """Nothing up front: each job is composed (and may fail alone) where it runs."""
