"""The first run after installing: numba compiles the kernel into its on-disk cache;
the run says so in one line before the progress bar, whose clock starts after compiling."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

import slcli.sim.loop as loop
from slcli.config.build import assemble
from slcli.processes import second_core_available
from slcli.sim import compile_ahead

CACHED = [
    sys.executable,
    "-c",
    "from slcli.sim.kernel import kernel_cached; print(kernel_cached())",
]


def _kernel_cached_in(cache_dir: str) -> str:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    return subprocess.run(CACHED, env=env, capture_output=True, text=True, check=True).stdout


def test_an_empty_cache_is_seen_as_not_compiled(tmp_path: Path) -> None:
    assert _kernel_cached_in(str(tmp_path)).strip() == "False"


def test_the_cache_a_run_leaves_is_seen_as_compiled(tmp_path: Path) -> None:
    cache = os.environ.get("NUMBA_CACHE_DIR", str(tmp_path / "numba"))  # the session's (warm)
    run = subprocess.run(
        [sys.executable, "-m", "slcli", "run", "scenario=hover", "scenario.duration_s=0.1",
         "logging.figures=false", "logging.mcap=false", f"hydra.run.dir={tmp_path / 'run'}"],
        env=dict(os.environ, NUMBA_CACHE_DIR=cache), capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert _kernel_cached_in(cache).strip() == "True"
    assert "compiling" not in subprocess.run(
        [sys.executable, "-m", "slcli", "run", "scenario=hover", "scenario.duration_s=0.1",
         "logging.figures=false", "logging.mcap=false", f"hydra.run.dir={tmp_path / 'again'}"],
        env=dict(os.environ, NUMBA_CACHE_DIR=cache), capture_output=True, text=True, timeout=600,
    ).stderr  # fmt: skip


@pytest.mark.parametrize("progress", [True, False])
def test_a_cold_kernel_is_announced_before_the_bar(
    compose: Any,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    progress: bool,
) -> None:
    monkeypatch.setattr(loop, "kernel_cached", lambda: False)
    cfg = compose("scenario=hover", "scenario.duration_s=0.2", f"sim.progress={progress}")
    loop.simulate(assemble(cfg))
    err = capsys.readouterr().err
    message = (
        f"slcli: compiling the simulation kernels (first run only, ~{loop.COMPILE_ESTIMATE_S} s)"
    )
    if progress:  # the one line, first (the bar, if any, comes after it)
        assert err.splitlines()[0] == message
    else:  # quiet runs (sweep jobs, tests) stay quiet
        assert "compiling" not in err


COLD_RUN = """
from slcli.config.build import assemble
from slcli.config.compose import compose_config
from slcli.sim import compile_ahead
from slcli.sim.kernel import advance
from slcli.sim.loop import simulate

system = assemble(compose_config(["scenario=nominal", "scenario.duration_s=0.1",
                                  "sim.progress=false", "logging.mcap=false"]))
simulate(system)
child = compile_ahead._child_signatures(
    system.plant, system.controller_plant, system.quad_controller.gains(), system.settings.limits)
for function, _ in child:  # compiled by the child, loaded here from the cache
    print(function.__name__, len(function.signatures), sum(function.stats.cache_hits.values()))
for function in compile_ahead.PARENT_SHARE + (advance,):  # compiled here, once each
    print(function.__name__, len(function.signatures), sum(function.stats.cache_hits.values()))
"""


@pytest.mark.skipif(not second_core_available(), reason="needs Linux, 2 cores")
def test_a_cold_run_compiles_on_two_cores_with_the_signatures_advance_uses(
    tmp_path: Path,
) -> None:
    """An empty cache: the child's three functions load from the cache in the run (one signature
    each: the child compiled exactly what ``advance`` calls), the run's own share and
    ``advance`` are compiled once each. A signature that drifted from ``advance``'s would show
    as a second one (the run compiling the function again). No compile warning is printed."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    out = subprocess.run(
        [sys.executable, "-c", COLD_RUN], env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr
    assert "Warning" not in out.stderr, out.stderr  # a compile warning reaches a user's first run
    counts = {
        name: (int(n), int(hits)) for name, n, hits in map(str.split, out.stdout.split("\n")[:-1])
    }
    for name in ("rk4_step", "check_divergence", "geometric_control"):
        assert counts.pop(name) == (1, 1), name
    assert counts == {name: (1, 0) for name in counts} and len(counts) == 5


class _SlowCompile:
    """Stands in for a dispatcher whose compile takes ``seconds``."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds

    def compile(self, types: tuple[Any, ...]) -> None:
        time.sleep(self.seconds)


#: The run's kernel inputs for :meth:`CompileAhead.finish` (``_run_signatures`` is replaced in
#: these tests: they are not read).
UNREAD_INPUTS: Any = None


def _ahead(monkeypatch: pytest.MonkeyPatch, seconds: float) -> compile_ahead.CompileAhead:
    monkeypatch.setattr(compile_ahead, "kernel_cached", lambda: False)
    monkeypatch.setattr(compile_ahead, "second_core_available", lambda: True)
    monkeypatch.setattr(
        compile_ahead, "_child_signatures", lambda *_: [(_SlowCompile(seconds), ())]
    )
    monkeypatch.setattr(compile_ahead, "_run_signatures", lambda *_: [])
    return compile_ahead.CompileAhead(None, None, None, None)  # type: ignore[arg-type]


def test_finish_waits_for_the_child(monkeypatch: pytest.MonkeyPatch, alive: Any) -> None:
    start = time.monotonic()
    with _ahead(monkeypatch, 0.5) as ahead:
        pid = ahead._pid
        assert pid is not None
        ahead.finish(lambda: False, UNREAD_INPUTS)
    assert time.monotonic() - start >= 0.5 and not alive(pid)


@pytest.mark.parametrize("how", ["stop", "error"])
def test_a_stopped_or_failed_run_stops_the_child(
    monkeypatch: pytest.MonkeyPatch, alive: Any, how: str
) -> None:
    """``should_stop`` while waiting, or an exception before :meth:`finish`: the child (60 s
    of compile) is killed and reaped at once."""
    start = time.monotonic()
    failing = pytest.raises(RuntimeError) if how == "error" else contextlib.nullcontext()
    with failing, _ahead(monkeypatch, 60.0) as ahead:
        pid = ahead._pid
        assert pid is not None
        if how == "error":
            raise RuntimeError("the run failed before the kernel")
        ahead.finish(lambda: True, UNREAD_INPUTS)
    assert time.monotonic() - start < 10 and not alive(pid)


def test_the_child_dies_with_a_run_that_is_killed(
    monkeypatch: pytest.MonkeyPatch, alive: Any
) -> None:
    """A run that ends without leaving the block (a study worker its pool terminates, a
    SIGKILL) takes the child (60 s of compile) with it: no orphan keeps compiling."""
    read, write = os.pipe()
    run = os.fork()
    if run == 0:  # the run: start the child, say its pid, end at once without any cleanup
        try:
            ahead = _ahead(monkeypatch, 60.0)
            os.write(write, str(ahead._pid).encode())
        finally:
            os._exit(0)
    os.close(write)
    child = int(os.read(read, 32))
    os.close(read)
    os.waitpid(run, 0)
    deadline = time.monotonic() + 10
    while alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(child)
