"""Signals around forked helpers (slcli.processes): what a study's parent and workers do."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from slcli.processes import interrupt_on_signals


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_the_first_signal_interrupts_later_ones_wait_and_the_handlers_come_back(
    signum: int,
) -> None:
    before = signal.getsignal(signum)
    cleaned_up = False
    with pytest.raises(KeyboardInterrupt), interrupt_on_signals():
        try:
            os.kill(os.getpid(), signum)
            time.sleep(5)  # (the handler raises as soon as os.kill returns)
        except KeyboardInterrupt:
            os.kill(os.getpid(), signal.SIGTERM)  # while cleaning up: ignored
            os.kill(os.getpid(), signal.SIGINT)
            cleaned_up = True
            raise
    assert cleaned_up
    assert signal.getsignal(signum) is before


def test_outside_the_main_thread_nothing_is_installed() -> None:
    errors: list[BaseException] = []

    def enter() -> None:
        try:
            with interrupt_on_signals():
                pass
        except BaseException as error:  # noqa: BLE001 (reported below)
            errors.append(error)

    thread = threading.Thread(target=enter)
    thread.start()
    thread.join()
    assert errors == []


def test_a_forked_pool_runs_a_closure_it_never_pickles() -> None:
    """The task is a closure over an object pickle refuses (a lock): the workers inherit it at
    the fork and only the arguments and results travel; each task runs in a child of this
    process."""
    from slcli.processes import forked_pool, forked_task

    lock = threading.Lock()

    def task(k: int) -> tuple[int, int, bool]:
        return k * k, os.getppid(), lock.locked()

    pool = forked_pool(2, task)
    try:
        results = list(pool.map(forked_task, range(6)))
    finally:
        pool.shutdown(wait=True)
    assert [r[0] for r in results] == [k * k for k in range(6)]
    assert {r[1] for r in results} == {os.getpid()} and not any(r[2] for r in results)


def _assert_gone(pids: list[int]) -> None:
    """No process with any of these ids is left (killed and reaped)."""
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_killing_the_forked_workers_breaks_their_busy_pool() -> None:
    """What Ctrl-C on a sweep does (from the signal handler, whatever module object calls it):
    the busy workers die at once, the pool reports them broken, none is left."""
    from concurrent.futures.process import BrokenProcessPool

    from slcli.processes import forked_pool, forked_task, kill_forked_workers

    pool = forked_pool(2, time.sleep)
    futures = [pool.submit(forked_task, 60) for _ in range(2)]
    pids = list(pool._processes)  # (forked at the first submit)
    kill_forked_workers()
    with pytest.raises(BrokenProcessPool):
        futures[0].result(timeout=30)
    pool.shutdown(wait=True)
    _assert_gone(pids)


def test_killing_a_loky_pools_workers_leaves_none() -> None:
    """What Ctrl-C on a sweep does where the launcher keeps joblib's loky workers (not Linux):
    the same kill ends the reusable executor's busy workers at once."""
    from joblib.externals.loky import get_reusable_executor
    from joblib.externals.loky.process_executor import TerminatedWorkerError

    from slcli.processes import kill_pool_processes

    executor = get_reusable_executor(max_workers=2)
    futures = [executor.submit(time.sleep, 60) for _ in range(2)]
    pids = list(executor._processes)
    assert len(pids) == 2
    kill_pool_processes(executor)
    with pytest.raises(TerminatedWorkerError):
        futures[0].result(timeout=30)
    executor.shutdown(wait=True)
    _assert_gone(pids)


def test_leaving_forked_results_early_kills_the_busy_workers() -> None:
    """A study or sweep that stops taking results (a signal, an error) ends its forked pool at
    once: the workers still busy are killed, not waited for."""
    from slcli import processes

    def task(seconds: float) -> int:
        time.sleep(seconds)
        return os.getppid()

    results = processes.forked_results(2, task, [(0.0,), (60.0,), (60.0,)])
    pids = list(processes._FORKED_POOL._processes)  # (forked at the first submit)
    assert next(results) == os.getpid()  # the quick task, in a child of this process
    started = time.monotonic()
    results.close()
    assert time.monotonic() - started < 30
    _assert_gone(pids)
