"""The Hydra application behind ``slcli run``: compose, validate, launch one run or a sweep."""

from __future__ import annotations

import sys
import traceback
from collections.abc import Callable
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import DictConfig

from slcli.config.compose import compose_config
from slcli.config.schema import register_configs
from slcli.errors import EXIT_CONFIG, EXIT_INTERNAL, ConfigError, fail
from slcli.files import conf_dir, write_json_atomic


class _LastRun:
    code = 0


def _is_sweep_value(override: str) -> bool:
    """True for a sweep override (``a=1,2``, ``a=range(3)``), as Hydra's own parser reads it."""
    try:
        return bool(OverridesParser.create().parse_override(override).is_sweep_override())
    except Exception:  # unparsable: let composition report it
        return False


def first_line(error: BaseException) -> str:
    """One line for an error; Hydra's "Available options" list is folded into it."""
    text = str(error).strip() or type(error).__name__
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    head = " ".join(lines[0].split())
    if any(line.startswith("Available options") for line in lines):
        start = next(k for k, line in enumerate(lines) if line.startswith("Available options"))
        head += "; allowed: " + ", ".join(lines[start + 1 :])
    cause = error.__cause__
    if cause is not None and str(cause).strip():
        reason = " ".join(str(cause).strip().splitlines()[0].split())
        if reason not in head:
            head += f": {reason}"
    return head


def prevalidate(args: list[str]) -> str | None:
    """The one-line error of a bad command line or config, or None when it is valid."""
    overrides = [a for a in args if not a.startswith("-") and not a.startswith("hydra.")]
    if any(_is_sweep_value(o) for o in overrides) or any(a in ("-m", "--multirun") for a in args):
        overrides = [o for o in overrides if not _is_sweep_value(o)]
        sweep = True
    else:
        sweep = False
    try:
        cfg = compose_config(overrides)
    except Exception as error:
        return first_line(error)
    if sweep or "+sweep=" in " ".join(args):
        return None  # each job validates its own values and reports them in its row
    from slcli.config.build import (  # lazy: the plugins' imports only when validating
        assemble,
        build_study,
    )

    try:
        assemble(cfg)
        if cfg.get("study") is not None:  # issue 16
            build_study(cfg)
    except ConfigError as error:
        return str(error)
    return None


JobResult = int | list[float]  # an exit code, or an Optuna trial's objective values


def hydra_job(work: Callable[[DictConfig, Path], JobResult]) -> Callable[[DictConfig], JobResult]:
    """The Hydra task around ``work(cfg, out_dir)``: a job that raises fails alone (its
    summary.json says why) and its exit code becomes the process's."""

    def job(cfg: DictConfig) -> JobResult:
        out_dir = Path(HydraConfig.get().runtime.output_dir)
        try:
            result = work(cfg, out_dir)
        except Exception as error:  # the job fails alone: its summary says why
            traceback.print_exc()
            write_json_atomic(
                out_dir / "summary.json",
                {"status": "error", "status_reason": f"internal error: {first_line(error)}"},
            )
            result = EXIT_INTERNAL
        _LastRun.code = result if isinstance(result, int) else 0
        return result

    return job


def _run_work(cfg: DictConfig, out_dir: Path) -> JobResult:
    if cfg.tune is not None:  # an Optuna trial of +sweep=tune_lqr: objectives, not an exit code
        from slcli.app.tune import tune_trial

        return tune_trial(cfg, out_dir)
    from slcli.app.run import run_config  # lazy: the simulation's imports only inside a job
    from slcli.app.study import run_study  # lazy: the simulation's imports only inside a job

    if cfg.get("study") is not None:  # issue 16: a Monte-Carlo study in this one job
        return run_study(cfg, out_dir)
    return run_config(cfg, out_dir)


def run_command(args: list[str], work: Callable[[DictConfig, Path], JobResult] = _run_work) -> int:
    if not any(a in ("--help", "-h", "--hydra-help", "--info", "--cfg", "-c") for a in args):
        problem = prevalidate(args)
        if problem is not None:
            return fail(problem, EXIT_CONFIG)
    register_configs()
    task = hydra_job(work)
    app = hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")(task)
    saved = sys.argv
    sys.argv = ["slcli-run", *args]
    try:
        app()
    except SystemExit as stop:  # Hydra exits on its own errors (already printed)
        return int(stop.code) if isinstance(stop.code, int) and stop.code != 1 else EXIT_CONFIG
    finally:
        sys.argv = saved
    multirun = HydraConfig.initialized() and str(HydraConfig.get().mode) == "RunMode.MULTIRUN"
    return 0 if multirun else _LastRun.code
