"""The first run after installing (issue 15): numba compiles the kernel into its on-disk cache;
the run says so in one line before the progress bar, whose clock starts after compiling."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import slcli.sim.loop as loop
from slcli.config.build import assemble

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
