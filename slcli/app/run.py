"""One run, end to end: config -> system -> simulation -> summary.json, log.mcap, figures.

Outputs are written atomically. SIGINT/SIGTERM stop the loop at the next allocation period; the
run then writes complete outputs with status ``interrupted`` (exit 130).
"""

from __future__ import annotations

import contextlib
import json
import signal
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

from omegaconf import DictConfig

from slcli.config.build import assemble
from slcli.config.hashing import config_hash, resolved_yaml
from slcli.errors import (
    EXIT_CONFIG,
    EXIT_FAILED_RUN,
    EXIT_INTERRUPTED,
    EXIT_OK,
    ConfigError,
    fail,
)
from slcli.files import write_json_atomic
from slcli.outputs.summary import format_table, summary_for
from slcli.sim.loop import Outcome, simulate
from slcli.sim.system import System

EXIT_CODES = {
    "ok": EXIT_OK,
    "diverged": EXIT_FAILED_RUN,
    "infeasible": EXIT_FAILED_RUN,
    "interrupted": EXIT_INTERRUPTED,
}


class StopRequest:
    """Signal handler state: set by SIGINT/SIGTERM, polled by the loop once per period."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: dict[int, Any] = {}

    def __call__(self) -> bool:
        return self.requested

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True

    def __enter__(self) -> StopRequest:
        for sig in (signal.SIGINT, signal.SIGTERM):
            # outside the main thread (a launcher worker) no handler can be installed
            with contextlib.suppress(ValueError):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def write_outputs(
    outcome: Outcome, summary: dict[str, Any], cfg: DictConfig, out_dir: Path
) -> None:
    """log.mcap, figures/ and summary.json (last, so a summary means the run dir is complete)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if cfg.logging.mcap:
        from slcli.outputs.mcap import write_run_mcap  # lazy: protobuf/mcap imports ~0.2 s

        write_run_mcap(
            out_dir / "log.mcap",
            outcome.log,
            config_yaml=resolved_yaml(cfg),
            run_metadata={
                k: str(summary[k]) for k in ("status", "status_reason", "scenario", "config_hash")
            },
            scene_rate_hz=float(cfg.logging.scene_rate_hz),
        )
    if cfg.logging.figures:
        from slcli.outputs.figures.run import plot_run  # lazy: matplotlib only when drawing
        from slcli.outputs.figures.terrain import plot_terrain_figures  # lazy: start-up time

        plot_run(outcome.log, out_dir / "figures")
        plot_terrain_figures(outcome.log, out_dir / "figures")  # terrain runs only
    write_json_atomic(out_dir / "summary.json", summary)


def simulate_and_write(
    cfg: DictConfig,
    system: System,
    out_dir: Path | None,
    should_stop: Callable[[], bool] = lambda: False,
) -> tuple[Outcome, dict[str, Any]]:
    """The run pipeline of ``slcli run`` and of the report/bench experiments: simulate the built
    ``system``, summarise, and write the outputs into ``out_dir`` (none when it is None)."""
    outcome = simulate(system, should_stop=should_stop)
    summary = summary_for(outcome, system, outcome.wall_time_s, config_hash(cfg))
    if out_dir is not None:
        write_outputs(outcome, summary, cfg, out_dir)
    return outcome, summary


FINISHED_STATUSES = ("ok", "diverged", "infeasible")


def finished_summary(cfg: DictConfig, out_dir: Path) -> dict[str, Any] | None:
    """The summary of an earlier finished run of this same config in ``out_dir``, if any."""
    path = out_dir / "summary.json"
    if not path.exists():
        return None
    try:
        summary = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    same = summary.get("config_hash") == config_hash(cfg)
    return summary if same and summary.get("status") in FINISHED_STATUSES else None


def run_config(cfg: DictConfig, out_dir: Path) -> int:
    """Run one composed config into ``out_dir``; returns the process exit code.

    With ``resume=true`` a run whose summary.json exists with the same config_hash is not rerun.
    """
    if cfg.resume:
        previous = finished_summary(cfg, out_dir)
        if previous is not None:
            print(f"slcli: resume: {out_dir} already done ({previous['status']}), skipped")
            return EXIT_CODES[previous["status"]]
    try:
        system = assemble(cfg)
    except ConfigError as error:
        write_json_atomic(
            out_dir / "summary.json", {"status": "invalid", "status_reason": str(error)}
        )
        return fail(str(error), EXIT_CONFIG)
    with StopRequest() as stop:
        outcome, summary = simulate_and_write(cfg, system, out_dir, stop)
    if cfg.logging.table:
        print(format_table(summary))
        print(f"  outputs in {out_dir}")
    return EXIT_CODES[outcome.status]
