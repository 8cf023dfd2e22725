"""Run a scenario programmatically (used by ``slcli report`` and ``slcli bench``)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from slcli.app.run import simulate_and_write
from slcli.config.build import assemble
from slcli.config.compose import compose_config
from slcli.sim.loop import Outcome


@dataclass
class Experiment:
    cfg: DictConfig
    outcome: Outcome
    summary: dict[str, Any]
    wall_time_s: float  # simulation + outputs written


def run_experiment(
    overrides: list[str], out_dir: Path | None, user_dir: Path | None = None
) -> Experiment:
    """Compose (``user_dir``: a ``--config-dir`` tree first), simulate and (if ``out_dir``)
    write the run's outputs; the wall time covers both."""
    cfg = compose_config([*overrides, "sim.progress=false"], user_dir)
    system = assemble(cfg)
    start = time.perf_counter()
    outcome, summary = simulate_and_write(cfg, system, out_dir)
    return Experiment(cfg, outcome, summary, time.perf_counter() - start)
