"""The Hydra application behind ``slcli run``: compose, validate, launch one run or a sweep.

Hydra runs with ``HYDRA_FULL_ERROR=1`` so that its errors reach :func:`run_command` as
exceptions: a bad override or config file becomes one line and exit 2, a run dir that cannot be
created one line and exit 4 (Hydra would print a trimmed traceback and exit 1).
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import re
import signal
import sys
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import hydra
from hydra._internal.callbacks import Callbacks
from hydra._internal.hydra import Hydra
from hydra._internal.utils import create_automatic_config_search_path
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.utils import run_job
from hydra.errors import HydraException, MissingConfigException
from hydra.types import HydraContext, RunMode
from hydra.version import setbase
from omegaconf import DictConfig, OmegaConf, open_dict
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException

from slcli.config.compose import compose_config, user_config_dir
from slcli.config.registration import register_configs
from slcli.errors import (
    EXIT_CONFIG,
    EXIT_INTERNAL,
    EXIT_OUTPUT,
    ConfigError,
    OutputError,
    did_you_mean,
    fail,
    first_line,
)
from slcli.files import conf_dir, write_json_atomic
from slcli.outputs.figures.workers import FigureWorkers
from slcli.processes import second_core_available

CONFIG_DIR_FLAGS = ("--config-dir", "-cd")


class _LastRun:
    code = 0


def _is_sweep_value(override: str) -> bool:
    """True for a sweep override (``a=1,2``, ``a=range(3)``), as Hydra's own parser reads it."""
    try:
        return bool(OverridesParser.create().parse_override(override).is_sweep_override())
    except Exception:  # unparsable: let composition report it
        return False


def split_config_dir(args: list[str]) -> tuple[list[str], Path | None]:
    """(the other arguments, the ``--config-dir DIR`` / ``-cd DIR`` / ``--config-dir=DIR``)."""
    rest: list[str] = []
    user_dir: str | None = None
    items = iter(args)
    for arg in items:
        if arg in CONFIG_DIR_FLAGS:
            user_dir = next(items, None)
            if user_dir is None:
                raise ConfigError(f"{arg} needs a directory")
        elif arg.startswith("--config-dir="):
            user_dir = arg.partition("=")[2]
        else:
            rest.append(arg)
    if user_dir is None:
        return rest, None
    if not Path(user_dir).is_dir():
        raise ConfigError(f"--config-dir {user_dir}: not a directory")
    return rest, Path(user_dir)


def prevalidate(args: list[str], user_dir: Path | None = None) -> str | None:
    """The one-line error of a bad command line or config, or None when it is valid."""
    overrides = [a for a in args if not a.startswith("-") and not a.startswith("hydra.")]
    overrides = [o for o in overrides if not _is_sweep_value(o)]  # the sweep's keys stay
    try:
        cfg = compose_config(overrides, user_dir)
    except Exception as error:
        return composition_error(error)
    if is_sweep(args):
        return None  # each job validates its own values and reports them in its row
    return config_problem(cfg)


def composition_error(error: Exception) -> str:
    """One line for a config that cannot be composed; a YAML syntax error names its file."""
    mark = getattr(error, "problem_mark", None)  # yaml's MarkedYAMLError
    if mark is not None and getattr(mark, "name", None):
        what = ": ".join(str(t) for t in (getattr(error, "context", None), error.problem) if t)  # type: ignore[attr-defined]
        return f"{mark.name}, line {mark.line + 1}: {what or first_line(error)}"
    missing = _cause(error, lambda e: isinstance(e, MissingConfigException) and e.options)
    if isinstance(missing, MissingConfigException) and missing.missing_cfg_file:  # a group's
        group, _, name = missing.missing_cfg_file.rpartition("/")  # option that does not exist
        nearest = did_you_mean(name, list(missing.options or ()), f"{group}=")
        return f"{group}={name}: no such config in group {group}{nearest}"
    keyed = _cause(error, lambda e: isinstance(e, OmegaConfBaseException) and e.full_key)
    if keyed is not None:  # a value of a config file that its schema rejects: name the key
        reason = " ".join(str(keyed.msg).strip().splitlines()[0].split())  # type: ignore[attr-defined]
        return f"{keyed.full_key}: {reason}{_nearest_keys(keyed)}"  # type: ignore[attr-defined]
    return first_line(error)


def _cause(error: BaseException, wanted: Callable[[Any], Any]) -> BaseException | None:
    """The first error in ``error``'s chain of causes that is ``wanted`` (Hydra's "Error
    merging override" or "ValidationError raised while composing config" wraps the one that
    names the key or the missing config)."""
    seen: BaseException | None = error
    while seen is not None:
        if wanted(seen):
            return seen
        seen = seen.__cause__ or seen.__context__
    return None


def _nearest_keys(error: BaseException) -> str:
    """``"; did you mean scenario.duration_s?"`` (or the allowed keys) for a key that is not
    in its node, else nothing."""
    node, key = getattr(error, "parent_node", None), getattr(error, "key", None)
    if not isinstance(error, ConfigKeyError | ConfigAttributeError) or not isinstance(key, str):
        return ""
    if not isinstance(node, DictConfig) or key in node:
        return ""
    prefix = str(getattr(error, "full_key", "")).removesuffix(key)
    return did_you_mean(key, [str(k) for k in node], prefix)


def config_problem(cfg: DictConfig) -> str | None:
    """The one-line error of a composed config (without its hydra node), or None when valid:
    every value checked and the run's system (and study) built from it."""
    from slcli.config.build import (  # lazy: the plugins' imports only when validating
        assemble,
        build_study,
    )

    try:
        assemble(cfg)
        if cfg.get("study") is not None:  # building the study checks its own settings
            build_study(cfg)
    except ConfigError as error:
        return str(error)
    return None


JobResult = int | list[float]  # an exit code, or an Optuna trial's objective values


def hydra_job(work: Callable[[DictConfig, Path], JobResult]) -> Callable[[DictConfig], JobResult]:
    """The Hydra task around ``work(cfg, out_dir)``: a job that raises fails alone (its
    summary.json says why) and its exit code becomes the process's."""

    def job(cfg: DictConfig) -> JobResult:
        from slcli.app.run import run_in_dir  # lazy: the simulation's imports only inside a job

        hydra_cfg = HydraConfig.get()
        out_dir = Path(hydra_cfg.runtime.output_dir)
        hydra_files = {  # what Hydra's output_subdir would hold, written once the dir is locked
            "config.yaml": cfg,
            "hydra.yaml": HydraConfig.instance().cfg,  # {hydra: ...}: the node Hydra saves
            "overrides.yaml": hydra_cfg.overrides.task,
        }
        try:
            result = run_in_dir(out_dir, hydra_files, lambda: work(cfg, out_dir))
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


def _run_work(
    cfg: DictConfig, out_dir: Path, figure_workers: FigureWorkers | None = None
) -> JobResult:
    if cfg.tune is not None:  # an Optuna trial of +sweep=tune_lqr: objectives, not an exit code
        from slcli.app.tune import tune_trial  # lazy: only Optuna trials need it

        return tune_trial(cfg, out_dir)
    from slcli.app.run import run_held  # lazy: the simulation's imports only inside a job

    if cfg.get("study") is not None:  # a Monte-Carlo study runs inside this one job
        from slcli.app.study import run_study  # lazy: pandas, for studies only

        return run_study(cfg, out_dir)
    return run_held(cfg, out_dir, figure_workers)  # hydra_job holds the run dir's lock


HELP_FLAGS = ("--help", "-h", "--hydra-help", "--info", "--cfg", "-c")


def is_sweep(args: list[str]) -> bool:
    """Whether ``slcli run ARGS`` is a sweep (Hydra's multirun) rather than one run."""
    return (
        any(a in ("-m", "--multirun") for a in args)
        or any("sweep=" in a for a in args)
        or any(_is_sweep_value(a) for a in args if not a.startswith("-"))
    )


def run_once(overrides: list[str], task: Callable[[DictConfig], JobResult]) -> bool:
    """One run, its config composed once: Hydra's own run (``Hydra.run``: compose, callbacks,
    ``run_job``) with slcli's validation between composing and the run dir's first file.
    False, with nothing done, when the composed config asks for a multirun (``hydra.mode``).

    ``hydra.main`` composes three times for one run (to detect the mode, to run, and slcli's
    pre-validation before it): ~0.4 s of a 1.5-s run. The run dir, ``.hydra/`` files, logging
    and callbacks are Hydra's, as they are under ``hydra.main``."""
    setbase(VERSION_BASE)
    search_path = create_automatic_config_search_path(None, None, str(conf_dir()))
    app = Hydra.create_main_hydra2(task_name=TASK_NAME, config_search_path=search_path)
    try:
        try:
            cfg = app.compose_config(
                "config", overrides, run_mode=RunMode.RUN, with_log_configuration=True
            )
        except Exception as error:  # any failure to compose (a YAML syntax error too)
            raise ConfigError(composition_error(error)) from error
        if cfg.hydra.mode is not None:  # a config file set it (a sweep's): Hydra's own path
            return False
        with open_dict(cfg):  # what hydra.main adds when no config sets the mode
            cfg.hydra.mode = RunMode.RUN
            cfg.hydra.overrides.hydra.append("hydra.mode=RUN")
        task_cfg = OmegaConf.masked_copy(cfg, [str(k) for k in cfg if k != "hydra"])
        problem = config_problem(task_cfg)
        if problem is not None:
            raise ConfigError(problem)
        callbacks = Callbacks(cfg)
        callbacks.on_run_start(config=cfg, config_name="config")
        context = HydraContext(config_loader=app.config_loader, callbacks=callbacks)
        ret = run_job(
            hydra_context=context, task_function=task, config=cfg,
            job_dir_key="hydra.run.dir", job_subdir_key=None,
        )  # fmt: skip
        callbacks.on_run_end(config=cfg, config_name="config", job_return=ret)
        _ = ret.return_value  # re-raises what the job raised
    finally:
        GlobalHydra.instance().clear()
    return True


#: Hydra's job name (``hydra.job.name``): under ``hydra.main`` the task's module name.
TASK_NAME = "hydra_app"
VERSION_BASE = "1.3"


#: ``slcli run|analyze --help`` in slcli's words (Hydra's help names the task, ``hydra_app``).
HELP_OVERRIDES = (
    "hydra.help.header='slcli run|analyze [-m] [--config-dir DIR] [key=value ...]: simulate (or"
    " analyze) one scenario, or a sweep with -m (slcli --help: every command, the exit codes)\n'",
    "hydra.help.footer='--cfg job: the composed config, checked as a run checks it;"
    " --hydra-help: Hydra flags'",
)
#: Flags of ``--hydra-help`` that slcli reads in its own way: completion (Hydra's text lists a
#: fish script slcli has not) and ``--config-dir`` (searched first, see split_config_dir).
HYDRA_HELP_FLAGS = {
    re.compile(r"^--shell-completion,-sc : .*?(?=^--)", re.M | re.S): (
        "--shell-completion,-sc : install=bash|zsh prints the completion script, as"
        ' slcli completion bash|zsh does:\n    eval "$(slcli completion bash)"\n'
    ),
    re.compile(r"^--config-dir,-cd : .*$", re.M): (
        "--config-dir,-cd : your config tree, searched before slcli's own"
    ),
}


def _hydra_help(text: str) -> str:
    for pattern, replacement in HYDRA_HELP_FLAGS.items():
        text = pattern.sub(replacement, text)
    return text


def _run_hydra_main(args: list[str], task: Callable[[DictConfig], JobResult]) -> None:
    """A sweep (or ``--help``, ``--cfg``, ``--info``) through ``hydra.main``."""
    main = hydra.main(config_path=str(conf_dir()), config_name="config", version_base=VERSION_BASE)
    app = main(task)
    saved, saved_env = sys.argv, os.environ.get("HYDRA_FULL_ERROR")
    if any(a in ("--help", "-h") for a in args):
        args = [*args, *HELP_OVERRIDES]
    sys.argv = ["slcli run", *args]  # the program Hydra's --hydra-help names
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra's errors come here as exceptions
    try:
        if "--hydra-help" in args:
            text = io.StringIO()
            try:
                with contextlib.redirect_stdout(text):
                    app()
            finally:  # (Hydra ends its help with SystemExit)
                print(_hydra_help(text.getvalue()), end="")
        else:
            app()
    finally:
        sys.argv = saved
        if saved_env is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = saved_env


def run_command(args: list[str], work: Callable[[DictConfig, Path], JobResult] = _run_work) -> int:
    try:
        args, user_dir = split_config_dir(args)
    except ConfigError as error:
        return fail(str(error), EXIT_CONFIG)
    flags = {a.partition("=")[0] for a in args if a.startswith("-")}
    if flags & {"--shell-completion", "-sc"}:
        from slcli.app.completion_scripts import shell_completion_flag  # lazy: start-up time

        return shell_completion_flag(args)
    hydra_flags = bool(flags & set(HELP_FLAGS))
    sweep = is_sweep(args)
    swept = flags & {"-m", "--multirun"} or any(_is_sweep_value(a) for a in args if a[:1] != "-")
    if swept and flags & {"--cfg", "-c", "--info"}:  # Hydra: a ValueError, or "Ambiguous value"
        return fail(
            "--cfg and --info show one run's config and a sweep has many: give each key one"
            " value and drop -m, or see a job's config in its .hydra/config.yaml",
            EXIT_CONFIG,
        )
    if sweep and not hydra_flags:  # bad keys fail before the first job; values fail per job
        problem = prevalidate(args, user_dir)
        if problem is not None:
            return fail(problem, EXIT_CONFIG)
    if flags & {"--cfg", "-c"}:  # the config shown is one the run accepts
        problem = prevalidate(_without_flag_values(args), user_dir)
        if problem is not None:
            return fail(problem, EXIT_CONFIG)
    register_configs()
    single = not (sweep or hydra_flags) and work is _run_work
    if not (single and second_core_available()) or "logging.figures=false" in args:
        return _launch(args, user_dir, hydra_job(work), sweep, hydra_flags)
    # one run that will draw figures: its helper imports matplotlib while Hydra composes
    with FigureWorkers() as workers:
        task = hydra_job(functools.partial(_run_work, figure_workers=workers))
        return _launch(args, user_dir, task, sweep, hydra_flags)


#: Hydra flags that take the next argument as their value (``--cfg job``, ``-p scenario``).
VALUED_FLAGS = ("--cfg", "-c", "--package", "-p")


def _without_flag_values(args: list[str]) -> list[str]:
    """``args`` without the values of :data:`VALUED_FLAGS` (``job`` is no override)."""
    return [a for k, a in enumerate(args) if k == 0 or args[k - 1] not in VALUED_FLAGS]


def _launch(
    args: list[str],
    user_dir: Path | None,
    task: Callable[[DictConfig], JobResult],
    sweep: bool,
    hydra_flags: bool,
) -> int:
    """Run ``task`` as one run (:func:`run_once`) or through ``hydra.main``; its exit code."""
    if sweep:
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, _interrupt_sweep)
    try:
        with user_config_dir(user_dir):
            if sweep or hydra_flags or not run_once(args, task):
                _run_hydra_main(args, task)
    except SystemExit as stop:  # --help and friends exit on their own
        return int(stop.code) if isinstance(stop.code, int) else EXIT_CONFIG
    except ConfigError as error:
        return fail(str(error), EXIT_CONFIG)
    except OutputError as error:
        return fail(str(error), EXIT_OUTPUT)
    except (HydraException, OmegaConfBaseException) as error:  # (a missing config file is
        return fail(first_line(error), EXIT_CONFIG)  # an OSError too: it is a config error)
    except OSError as error:  # Hydra creating the run/sweep dir, or writing into it
        return fail(f"cannot write {error.filename}: {error.strerror or error}", EXIT_OUTPUT)
    except KeyboardInterrupt:
        from slcli.app.sweep_callback import (  # lazy: pandas only for an interrupted sweep
            SweepSummaryCallback,
            close_interrupted_sweep,
        )

        if sweep and SweepSummaryCallback.active_dir is not None:
            close_interrupted_sweep(SweepSummaryCallback.active_dir)
        raise
    finally:
        if sweep:
            from hydra_plugins.slcli_plugins.sweeper import release_sweep_dir  # lazy: after scan

            release_sweep_dir()
    return 0 if sweep or _multirun() else _LastRun.code


def _interrupt_sweep(signum: int, frame: object) -> None:
    """Ctrl-C on a sweep: the workers are killed at once (a job of theirs may be in any phase),
    then KeyboardInterrupt ends the launcher; run_command writes the table of what there is."""
    from hydra_plugins.slcli_plugins.launcher import (  # lazy: after Hydra's plugin scan
        SWEEP_INTERRUPTED,
        kill_workers,
    )

    SWEEP_INTERRUPTED.set()
    kill_workers()
    raise KeyboardInterrupt


def _multirun() -> bool:
    return HydraConfig.initialized() and str(HydraConfig.get().mode) == "RunMode.MULTIRUN"
