"""The local launchers: Hydra's joblib and basic launchers, each job isolated from the others.

Hydra's launcher lets one job take the sweep down twice over: a value its config cannot hold
(``plant.load.mass_kg=0.4,abc``) raises while the job is composed, and a job whose process dies
(a crash in compiled code, the kernel's OOM killer) breaks the worker pool. Here a job that cannot
be composed gets its row (summary.json ``invalid`` with the reason) and the sweep goes on; after a
broken pool, every job without a summary runs again alone in a fresh worker, so the one that dies
again is marked ``crashed`` and the others still run. ``hydra/launcher=basic`` runs the jobs one
after another in this process, each composed and isolated the same way.

On Linux the parallel launcher forks its workers from the sweep's own process, as a study forks
its samples' workers: they start with everything it has imported, compiled and composed, where
a joblib (loky) worker is a new interpreter that imports numpy, numba, Hydra and slcli again
(about 2.5 s of CPU each). Elsewhere it keeps joblib's loky workers.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import threading
from collections.abc import Generator, Sequence
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from hydra._internal.core_plugins.basic_launcher import BasicLauncher
from hydra.core.singleton import Singleton
from hydra.core.utils import JobReturn, JobStatus, setup_globals
from hydra.types import HydraContext, TaskFunction
from hydra_plugins.hydra_joblib_launcher.joblib_launcher import JoblibLauncher
from hydra_plugins.hydra_submitit_launcher.submitit_launcher import LocalLauncher, SlurmLauncher
from omegaconf import DictConfig, OmegaConf

from hydra_plugins.slcli_plugins.jobs import execute_job
from slcli.errors import EXIT_CONFIG, EXIT_INTERNAL, first_line
from slcli.files import write_json_atomic, write_text_atomic
from slcli.processes import (
    forked_results,
    kill_forked_workers,
    kill_pool_processes,
    second_core_available,
)

#: A pool's job results as they finish: (job number, its JobReturn).
Results = Generator[tuple[int, JobReturn], None, None]

#: Set by slcli's signal handler when a sweep is interrupted: a broken pool is then no crash.
SWEEP_INTERRUPTED = threading.Event()


def kill_workers() -> None:
    """SIGKILL the worker processes of the sweep's pool (forked, or joblib's) now, without
    waiting for anything (callable from a signal handler: no locks taken)."""
    kill_forked_workers()
    loky = sys.modules.get("joblib.externals.loky.reusable_executor")
    kill_pool_processes(getattr(loky, "_executor", None))


def _job_row(job_dir: Path, overrides: Sequence[str], status: str, reason: str) -> None:
    """summary.json and .hydra/overrides.yaml of a job that could not run (its sweep row)."""
    write_text_atomic(job_dir / ".hydra" / "overrides.yaml", OmegaConf.to_yaml(list(overrides)))
    write_json_atomic(job_dir / "summary.json", {"status": status, "status_reason": reason})


def execute_isolated(
    idx: int,
    overrides: Sequence[str],
    hydra_context: HydraContext,
    config: DictConfig,
    task_function: TaskFunction,
    singleton_state: dict[Any, Any],
) -> JobReturn:
    """:func:`~hydra_plugins.slcli_plugins.jobs.execute_job`; a job that cannot be composed
    returns exit code 2 and its row."""
    try:
        return execute_job(idx, overrides, hydra_context, config, task_function, singleton_state)
    except Exception as error:  # composing this job's config failed: its row says why
        return invalid_job(config, idx, overrides, error)


def invalid_job(
    config: DictConfig, idx: int, overrides: Sequence[str], error: Exception
) -> JobReturn:
    """The row of a job whose config could not be composed (``invalid``, the reason), exit 2."""
    job_dir = Path(str(config.hydra.sweep.dir)) / str(idx)
    _job_row(job_dir, overrides, "invalid", first_line(error))
    return JobReturn(
        overrides=list(overrides), status=JobStatus.COMPLETED, _return_value=EXIT_CONFIG
    )


class _IsolatedSubmititJob:
    """A submitit job (``hydra/launcher=submitit_local``, ``submitit_slurm``) that cannot be
    composed gets its row instead of failing the sweep (it is composed in the job's process)."""

    config: DictConfig | None

    def __call__(
        self,
        sweep_overrides: list[str],
        job_dir_key: str,
        job_num: int,
        job_id: str,
        singleton_state: dict[Any, Any],
    ) -> JobReturn:
        try:
            return super().__call__(  # type: ignore[misc]
                sweep_overrides, job_dir_key, job_num, job_id, singleton_state
            )
        except Exception as error:  # run_job keeps the task's own errors: this is composing
            assert self.config is not None
            return invalid_job(self.config, job_num, sweep_overrides, error)


class IsolatingLocalLauncher(_IsolatedSubmititJob, LocalLauncher):
    """``hydra/launcher=submitit_local``, each job isolated."""


class IsolatingSlurmLauncher(_IsolatedSubmititJob, SlurmLauncher):
    """``hydra/launcher=submitit_slurm``, each job isolated."""


def register_isolating_launchers() -> None:
    """``hydra/launcher=basic`` / ``submitit_local`` / ``submitit_slurm`` name the isolating
    launchers: Hydra's and the submitit plugin's own config nodes (their ConfigStore entries),
    with their target replaced. A config file of the same name would be matched against
    Hydra's schema by name, which Hydra deprecates with a warning at every sweep."""
    from hydra._internal.core_plugins.basic_launcher import BasicLauncherConf
    from hydra.core.config_store import ConfigStore
    from hydra_plugins.hydra_submitit_launcher.config import LocalQueueConf, SlurmQueueConf

    store = ConfigStore.instance()
    for name, node, launcher, provider in (
        ("basic", BasicLauncherConf, IsolatingBasicLauncher, "hydra"),
        ("submitit_local", LocalQueueConf, IsolatingLocalLauncher, "submitit_launcher"),
        ("submitit_slurm", SlurmQueueConf, IsolatingSlurmLauncher, "submitit_launcher"),
    ):
        target = f"{launcher.__module__}.{launcher.__qualname__}"
        store.store(group="hydra/launcher", name=name, node=node(_target_=target),
                    provider=provider)  # fmt: skip


class IsolatingBasicLauncher(BasicLauncher):
    """``hydra/launcher=basic``: the jobs in this process, one after another, each isolated."""

    def launch(
        self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int
    ) -> Sequence[JobReturn]:
        setup_globals()
        assert self.config is not None and self.task_function is not None
        assert self.hydra_context is not None
        Path(str(self.config.hydra.sweep.dir)).mkdir(parents=True, exist_ok=True)
        common = (self.hydra_context, self.config, self.task_function, Singleton.get_state())
        return [
            execute_isolated(initial_job_idx + k, list(overrides), *common)
            for k, overrides in enumerate(job_overrides)
        ]


class IsolatingJoblibLauncher(JoblibLauncher):
    """``hydra/launcher=local_parallel``: worker processes (forked on Linux, else joblib's loky),
    one job's failure its own; ``hydra.launcher.n_jobs`` workers (-1: one per core)."""

    def launch(
        self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int
    ) -> Sequence[JobReturn]:
        setup_globals()
        assert self.config is not None and self.task_function is not None
        assert self.hydra_context is not None
        sweep_dir = Path(str(self.config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        jobs = [(initial_job_idx + k, list(o)) for k, o in enumerate(job_overrides)]
        common = (self.hydra_context, self.config, self.task_function, Singleton.get_state())
        pool: _ForkedWorkers | _LokyWorkers = (
            _ForkedWorkers(self._worker_count(len(jobs)), common)
            if second_core_available()
            else _LokyWorkers(self.joblib, common)
        )
        returns: dict[int, JobReturn] = {}
        shown = bool(OmegaConf.select(self.config, "sim.progress", default=True))
        numbered = pool.run(jobs)  # (the forked workers start before the progress bar's thread)
        with _SweepProgress(sweep_dir, jobs, shown) as progress, contextlib.closing(numbered):
            try:  # (closing: a Ctrl-C between two results stops the pool too)
                for idx, run in numbered:
                    returns[idx] = run
                    progress.finished(idx)
            except pool.died:  # a job's process died: rerun the unfinished ones alone
                if SWEEP_INTERRUPTED.is_set():
                    raise KeyboardInterrupt from None
                for idx, overrides in jobs:
                    if idx not in returns:
                        returns[idx] = _rerun_alone(sweep_dir / str(idx), idx, overrides, pool)
                        progress.finished(idx)
        return [returns[idx] for idx, _ in jobs]

    def _worker_count(self, jobs: int) -> int:
        """joblib's meaning of ``n_jobs`` (-1 every core, -2 all but one, ...), at most one
        worker per job."""
        n_jobs = int(self.joblib.get("n_jobs") or -1)
        cores = os.cpu_count() or 1
        return max(1, min(jobs, n_jobs if n_jobs > 0 else cores + 1 + n_jobs))


def _slim(run: JobReturn) -> JobReturn:
    """A job's result as it goes back from a forked worker: without the job's configs (a
    sweeper reads the overrides, the status and the return value). Hydra's plugin scan executed
    the config classes' modules again, and pickle refuses a class that is no longer the one its
    module names."""
    return JobReturn(
        overrides=run.overrides, status=run.status, _return_value=run._return_value,
        task_name=run.task_name, working_dir=run.working_dir,
    )  # fmt: skip


class _ForkedWorkers:
    """Workers forked from the sweep's process (:func:`default_worker_signals`: Ctrl-C is the
    parent's to handle). A worker that dies breaks the pool (BrokenProcessPool), as loky's."""

    died: type[Exception] = BrokenProcessPool

    def __init__(self, workers: int, common: tuple[Any, ...]) -> None:
        self.workers, self.common = workers, common

    def run(self, jobs: list[tuple[int, list[str]]]) -> Results:
        """Submit every job now (the workers fork here, with what a job imports already
        imported: else each worker imports its own ~670 modules, numba and the simulation's
        kernels among them, on its first job); the results as they finish."""
        import slcli.app.run  # noqa: F401  (the simulation)
        import slcli.outputs.mcap.container  # noqa: F401  (the log's writer, imported lazily)

        common = self.common

        def job(idx: int, overrides: list[str]) -> tuple[int, JobReturn]:
            return idx, _slim(execute_isolated(idx, overrides, *common))

        results: Results = forked_results(self.workers, job, jobs)
        return results

    def alone(self, idx: int, overrides: list[str]) -> JobReturn:
        """One job in a pool of its own (raises :attr:`died` if its process dies)."""
        [(_, result)] = _ForkedWorkers(1, self.common).run([(idx, overrides)])
        return result


class _LokyWorkers:
    """joblib's loky workers (new interpreters): where fork is not the way (not Linux)."""

    def __init__(self, joblib: dict[str, Any], common: tuple[Any, ...]) -> None:
        # lazy: Hydra's plugin scan imports this module in every run, joblib only a sweep needs
        from hydra_plugins.hydra_joblib_launcher import _core
        from joblib.externals.loky.process_executor import TerminatedWorkerError

        self.settings = dict(joblib, backend="loky")
        _core.process_joblib_cfg(self.settings)
        self.common = common
        self.died: type[Exception] = TerminatedWorkerError

    def run(self, jobs: list[tuple[int, list[str]]]) -> Results:
        from joblib import Parallel, delayed

        results: Results = Parallel(**self.settings, return_as="generator_unordered")(
            delayed(_execute_numbered)(idx, overrides, *self.common) for idx, overrides in jobs
        )
        return results

    def alone(self, idx: int, overrides: list[str]) -> JobReturn:
        """One job in a fresh single worker (raises :attr:`died` if its process dies)."""
        from joblib.externals.loky import get_reusable_executor

        future = get_reusable_executor(max_workers=1).submit(
            execute_isolated, idx, overrides, *self.common
        )
        result: JobReturn = future.result()
        return result


def _execute_numbered(idx: int, overrides: Sequence[str], *common: Any) -> tuple[int, JobReturn]:
    """:func:`execute_isolated`, its result paired with the job's number (results come back as
    jobs finish, in any order)."""
    return idx, execute_isolated(idx, overrides, *common)


def _rerun_alone(
    job_dir: Path, idx: int, overrides: list[str], pool: _ForkedWorkers | _LokyWorkers
) -> JobReturn:
    """After a broken pool: a job that had finished keeps its summary; one that had not runs
    again alone in a fresh worker and, if that dies too, is marked ``crashed``."""
    if (job_dir / "summary.json").exists():
        code = _exit_code(job_dir)
        return JobReturn(overrides=overrides, status=JobStatus.COMPLETED, _return_value=code)
    try:
        return pool.alone(idx, overrides)
    except pool.died as error:
        reason = f"the job's process died: {str(error).splitlines()[0]}"
        _job_row(job_dir, overrides, "crashed", reason)
        return JobReturn(
            overrides=overrides, status=JobStatus.COMPLETED, _return_value=EXIT_INTERNAL
        )


class _SweepProgress:
    """One progress bar for the sweep and one line per finished job (its swept values, status
    and two metrics, from its summary.json) in place of each job's table."""

    def __init__(self, sweep_dir: Path, jobs: list[tuple[int, list[str]]], enabled: bool) -> None:
        from tqdm import tqdm  # lazy: Hydra's plugin scan imports this module in every run

        from slcli.analysis.sweep import job_values, swept_keys  # lazy: pandas

        self._sweep_dir = sweep_dir
        self._values = {idx: job_values(overrides) for idx, overrides in jobs}
        self._swept = swept_keys(list(self._values.values()))
        self._write = tqdm.write
        self._bar = tqdm(total=len(jobs), desc="sweep", unit="job", disable=not enabled)

    def __enter__(self) -> _SweepProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self._bar.close()

    def finished(self, idx: int) -> None:
        from slcli.analysis.sweep import job_line

        path = self._sweep_dir / str(idx) / "summary.json"
        try:
            summary = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            summary = None
        self._write(job_line(idx, self._values[idx], self._swept, summary), file=sys.stdout)
        self._bar.update()


def _exit_code(job_dir: Path) -> int:
    status = json.loads((job_dir / "summary.json").read_text()).get("status")
    return {"ok": 0, "diverged": 1, "infeasible": 1}.get(status, EXIT_INTERNAL)
