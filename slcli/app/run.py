"""One run, end to end: config -> system -> simulation -> summary.json, log.mcap, figures.

Outputs are written atomically. SIGINT/SIGTERM stop the loop at the next allocation period; the
run then writes complete outputs with status ``interrupted`` (exit 130). A signal while the
outputs are written stops the writing at once: the file being written is dropped (its ``.part``
removed), what is already under its final name stays, no summary.json is written (exit 130).
A run holds its run dir's lock (``.slcli.lock``) from before its first file to its last: a second
run into the same dir is refused (exit 2), so no dir mixes the files of two runs.
"""

from __future__ import annotations

import contextlib
import json
import signal
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any, TypeVar

from omegaconf import DictConfig

from slcli.config.build import assemble
from slcli.config.hashing import config_hash, config_yaml, resolved_yaml
from slcli.errors import (
    EXIT_CONFIG,
    EXIT_FAILED_RUN,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_OUTPUT,
    ConfigError,
    OutputError,
    fail,
)
from slcli.files import (
    DirectoryInUse,
    exclusive_dir,
    remove_part_files,
    write_json_atomic,
    write_text_atomic,
)
from slcli.outputs.figures.workers import FigureWorkers, draw_figures
from slcli.outputs.summary import format_table, summary_for
from slcli.sim.loop import Outcome, simulate
from slcli.sim.system import System

T = TypeVar("T")

EXIT_CODES = {
    "ok": EXIT_OK,
    "diverged": EXIT_FAILED_RUN,
    "infeasible": EXIT_FAILED_RUN,
    "interrupted": EXIT_INTERRUPTED,
}


class StopRequest:
    """Signal handler state: set by SIGINT/SIGTERM, polled by the loop once per period. Once
    :meth:`now` is called (the outputs are being written) a signal raises KeyboardInterrupt."""

    def __init__(self) -> None:
        self.requested = False
        self.immediate = False
        self._previous: dict[int, Any] = {}

    def __call__(self) -> bool:
        return self.requested

    def now(self) -> None:
        """From here on a signal interrupts at once (a request already made is kept)."""
        self.immediate = True

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True
        if self.immediate:
            raise KeyboardInterrupt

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
    outcome: Outcome,
    summary: dict[str, Any],
    cfg: DictConfig,
    out_dir: Path,
    figure_workers: FigureWorkers | None = None,
) -> None:
    """log.mcap with the Foxglove layout beside it, figures/, video.mp4 (``logging.video``) and
    summary.json (last, so a summary means the run dir is complete). The figures are drawn by
    ``figure_workers`` while log.mcap is written, if there are any."""
    out_dir.mkdir(parents=True, exist_ok=True)
    figures_dir = out_dir / "figures"
    drawing = bool(cfg.logging.figures) and (
        figure_workers is not None and figure_workers.draw(outcome.log, figures_dir)
    )
    if cfg.logging.mcap:
        from slcli.outputs.mcap import FOXGLOVE_LAYOUT, write_run_mcap  # lazy: ~0.2 s

        write_run_mcap(
            out_dir / "log.mcap",
            outcome.log,
            config_yaml=resolved_yaml(cfg),
            run_metadata={
                k: str(summary[k]) for k in ("status", "status_reason", "scenario", "config_hash")
            },
            scene_rate_hz=float(cfg.logging.scene_rate_hz),
        )
        write_text_atomic(out_dir / FOXGLOVE_LAYOUT.name, FOXGLOVE_LAYOUT.read_text())
    if drawing:
        assert figure_workers is not None
        figure_workers.wait()
    elif cfg.logging.figures:
        draw_figures(outcome.log, figures_dir)
    if cfg.logging.video:
        from slcli.app.render import VIDEO_NAME, render_run  # lazy: matplotlib, ffmpeg

        render_run(out_dir, out_dir / VIDEO_NAME, progress=bool(cfg.sim.progress))
    write_json_atomic(out_dir / "summary.json", summary)


def simulate_and_write(
    cfg: DictConfig,
    system: System,
    out_dir: Path | None,
    should_stop: Callable[[], bool] = lambda: False,
    writing: Callable[[], None] = lambda: None,
    figure_workers: FigureWorkers | None = None,
) -> tuple[Outcome, dict[str, Any]]:
    """The run pipeline of ``slcli run`` and of the report/bench experiments: simulate the built
    ``system``, summarise, and write the outputs into ``out_dir`` (none when it is None).
    ``writing`` is called when the simulation is over, before the outputs are written.

    When a log or figure cannot be written, summary.json is still written with the run's status
    (and ``output_error``) if it can be, and the :class:`~slcli.errors.OutputError` is raised.
    """
    outcome = simulate(system, should_stop=should_stop)
    writing()
    summary = summary_for(outcome, system, outcome.wall_time_s, config_hash(cfg))
    if out_dir is not None:
        try:
            write_outputs(outcome, summary, cfg, out_dir, figure_workers)
        except OutputError as error:
            if error.filename != str(out_dir / "summary.json"):
                with contextlib.suppress(OutputError):
                    write_json_atomic(
                        out_dir / "summary.json", summary | {"output_error": str(error)}
                    )
            raise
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


def run_config(cfg: DictConfig, out_dir: Path, hydra_files: dict[str, Any] | None = None) -> int:
    """Run one composed config into ``out_dir``, holding its lock; returns the exit code.

    ``hydra_files`` (name -> config) are written to ``out_dir/.hydra`` once the lock is held.
    With ``resume=true`` a run whose summary.json exists with the same config_hash is not rerun.
    """
    return run_in_dir(out_dir, hydra_files, lambda: run_held(cfg, out_dir))


def run_in_dir(out_dir: Path, hydra_files: dict[str, Any] | None, run: Callable[[], T]) -> T | int:
    """``run()`` while holding ``out_dir``'s lock, after removing stale ``.part`` files and
    writing ``hydra_files`` into ``.hydra/``; a dir in use is exit 2, an unwritable one exit 4."""
    try:
        with exclusive_dir(out_dir):
            remove_part_files(out_dir)  # left by a run that was killed
            for name, node in (hydra_files or {}).items():
                write_text_atomic(out_dir / ".hydra" / name, config_yaml(node))
            return run()
    except DirectoryInUse as error:
        return fail(f"{error}; give this run its own hydra.run.dir", EXIT_CONFIG)
    except OutputError as error:
        return fail(str(error), EXIT_OUTPUT)


def run_held(cfg: DictConfig, out_dir: Path, figure_workers: FigureWorkers | None = None) -> int:
    """Run one config into ``out_dir``, whose lock this process holds (:func:`run_in_dir`).
    With ``figure_workers`` (a single run: :mod:`slcli.outputs.figures.workers`) they draw the
    figures while log.mcap is written; without, the figures are drawn here."""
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
        outcome, summary = simulate_and_write(cfg, system, out_dir, stop, stop.now, figure_workers)
    if cfg.logging.table:
        print(format_table(summary))
        print(f"  outputs in {out_dir}")
    return EXIT_INTERRUPTED if stop.requested else EXIT_CODES[outcome.status]
