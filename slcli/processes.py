"""What this process may do with a second core: fork helpers (the figure drawers of a run,
the first run's compile child, the workers of a study or a sweep), and how signals reach them."""

from __future__ import annotations

import contextlib
import ctypes
import gc
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Generator, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from types import FrameType
from typing import Any


def second_core_available() -> bool:
    """Whether a run can fork helpers onto a second core: Linux (fork is safe there with the
    libraries slcli loads) and more than one core."""
    return sys.platform == "linux" and (os.cpu_count() or 1) > 1


#: Linux's prctl option: the signal this process gets when its parent thread exits.
PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int) -> None:
    """In a forked helper: be SIGKILLed when the process that forked it ends, however it ends
    (a study worker that its pool terminates leaves no compile child behind). Linux only, as
    the helpers are (:func:`second_core_available`); a parent already gone ends it at once."""
    ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)  # (libc, already loaded)
    if os.getppid() != parent_pid:  # the parent ended before the request was in place
        os._exit(1)


def kill_and_reap(pid: int, group: bool = False) -> None:
    """SIGKILL a forked helper (with ``group``: its whole process group, the helper being its
    leader) and reap it; nothing happens if it is gone already."""
    with contextlib.suppress(ProcessLookupError):
        (os.killpg if group else os.kill)(pid, signal.SIGKILL)
    with contextlib.suppress(ChildProcessError):
        os.waitpid(pid, 0)


@contextlib.contextmanager
def interrupt_on_signals() -> Iterator[None]:
    """Inside: the first SIGINT or SIGTERM raises KeyboardInterrupt in the main thread (also
    while it waits for a pool's results), later ones are ignored while the interrupted code
    cleans up; the previous handlers come back on leaving. Outside the main thread (a
    launcher's worker thread) nothing is installed."""
    raised = False

    def interrupt(signum: int, frame: FrameType | None) -> None:
        nonlocal raised
        if not raised:
            raised = True
            raise KeyboardInterrupt

    previous = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(ValueError):  # (not the main thread)
            previous[signum] = signal.signal(signum, interrupt)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def default_worker_signals() -> None:
    """The initializer of a forked worker pool: a worker ignores SIGINT (a Ctrl-C reaches the
    whole process group; the parent decides) and dies on SIGTERM, the signal the pool's
    ``terminate`` sends. A handler inherited from the parent would run only in the worker's
    main thread, which may never wake for it: blocked in the pool's queue lock while the signal
    lands on another of its threads (tqdm's monitor), it kept a study's exit waiting forever."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


#: How often a parent waiting for its forked workers' results wakes [s].
SIGNAL_POLL_S = 0.1

#: The task and the pool of the forked pool this process made last (see :func:`forked_pool`).
_FORKED_TASK: Callable[..., Any] | None = None
_FORKED_POOL: ProcessPoolExecutor | None = None


def forked_task(*args: Any) -> Any:
    """What a :func:`forked_pool` runs for each submitted ``forked_task(*args)``: the task the
    parent gave, ``task(*args)``."""
    assert _FORKED_TASK is not None, "forked_task runs in a worker of forked_pool"
    return _FORKED_TASK(*args)


def forked_pool(workers: int, task: Callable[..., Any]) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes forked from this one (Linux), with
    :func:`default_worker_signals`, whose submitted :func:`forked_task` calls ``task``. The
    workers inherit ``task`` (a closure over any state) at the fork: only the arguments and
    results are pickled. It lives here, in a module that is imported once: a function pickled
    by name is looked up in the worker's ``sys.modules``, and Hydra's plugin scan executes a
    plugin's module again (a second module object, whose globals the parent never set)."""
    global _FORKED_TASK, _FORKED_POOL
    _FORKED_TASK = task
    sys.stdout.flush()  # a forked worker must not write the parent's buffered output again
    sys.stderr.flush()
    context = multiprocessing.get_context("fork")
    _FORKED_POOL = ProcessPoolExecutor(
        workers, mp_context=context, initializer=default_worker_signals
    )
    return _FORKED_POOL


def kill_pool_processes(pool: object) -> None:
    """SIGKILL the worker processes of a process pool now (a ``ProcessPoolExecutor`` or
    joblib's loky executor: the processes in its ``_processes``), without waiting for anything
    (callable from a signal handler: no locks taken); nothing if it has none."""
    processes = getattr(pool, "_processes", None) or {}
    for process in list(processes.values()):  # (the pool's manager thread may change it)
        with contextlib.suppress(ProcessLookupError, TypeError):
            os.kill(process.pid, signal.SIGKILL)


def kill_forked_workers() -> None:
    """:func:`kill_pool_processes` of the last :func:`forked_pool`."""
    kill_pool_processes(_FORKED_POOL)


def forked_results(
    workers: int, task: Callable[..., Any], calls: Iterable[tuple[Any, ...]]
) -> Generator[Any, None, None]:
    """``task(*args)`` for each ``args`` of ``calls`` in a :func:`forked_pool` of ``workers``
    (forked here, before the caller starts any thread of its own); the results as they finish.
    A worker that dies raises BrokenProcessPool. Leaving the loop before the last result (an
    error, a signal, the generator closed) kills the workers: nothing is left to wait for."""
    gc.freeze()  # the workers' collections skip what they inherit (its pages stay shared)
    try:
        pool = forked_pool(workers, task)
        futures = [pool.submit(forked_task, *args) for args in calls]  # (forks at the first)
    finally:
        gc.unfreeze()  # this process collects its own garbage as before
    return _as_finished(pool, futures)


def _as_finished(
    pool: ProcessPoolExecutor, futures: list[Future[Any]]
) -> Generator[Any, None, None]:
    finished, pending = False, set(futures)
    try:
        while pending:
            # timed waits: a signal the kernel hands to another thread (the pool's manager,
            # tqdm's monitor) is handled when the main thread wakes, not when a task ends
            done, pending = wait(pending, timeout=SIGNAL_POLL_S, return_when=FIRST_COMPLETED)
            for future in done:
                yield future.result()
        finished = True
    finally:
        if not finished:
            kill_pool_processes(pool)
        pool.shutdown(wait=True, cancel_futures=True)
