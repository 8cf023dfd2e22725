"""Shared fixtures: a synthetic run log (no simulator), composed configs, and ``slcli`` run as a
real subprocess with its sweep tables read back.

``slcli`` runs each command in a child forked by a warm server that has done the imports every
command does (:mod:`tests.cli_server`); ``SLCLI_TEST_FRESH=1`` runs each in a new interpreter
instead (``python -m slcli``), as a user's shell does.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from omegaconf import DictConfig

from slcli.config.build import assemble
from slcli.config.compose import compose_config
from slcli.sim.kernel import kernel_cached
from slcli.sim.loop import simulate
from slcli.sim.runlog import RunLog, quadrotor_pairs
from tests.cli_server import note_test_start, shared_server

#: Overrides that keep an in-process run quiet and free of output files.
QUIET = ["sim.progress=false", "logging.mcap=false", "logging.figures=false"]


def pytest_configure(config: pytest.Config) -> None:
    """Compile the simulation kernels into numba's cache once, before any test runs.

    With an empty cache (nox gives each session a fresh one) every process that reaches the
    kernel first compiles it (~20 s): both pytest-xdist workers and each ``slcli`` subprocess
    started before one of them has written the cache. Here the main process (xdist's
    controller, which runs no tests) compiles it alone; the workers and subprocesses load it.
    """
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        # A shell starts a background job with SIGINT ignored, and a child inherits that (Python
        # then installs no handler): the signal tests' SIGINT would do nothing to an ``slcli``
        # command that installs none of its own (render). A handler here gives children the default.
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if hasattr(config, "workerinput"):  # an xdist worker: the controller has compiled
        return
    if kernel_cached():
        return
    start = time.perf_counter()
    simulate(assemble(compose_config([*QUIET, "scenario=nominal", "scenario.duration_s=0.1"])))
    print(f"conftest: compiled the simulation kernels in {time.perf_counter() - start:.0f} s")


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    """Before a test's fixtures: the environment it starts with, for the ``slcli`` fixture."""
    note_test_start()


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The slow tests first: pytest-xdist hands tests out in this order, so no worker ends the
    session alone on a long one while the other idles (the same order in every worker)."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


def _yaw_quaternions(yaw_rad: np.ndarray) -> np.ndarray:
    half = 0.5 * yaw_rad
    q = np.zeros(yaw_rad.shape + (4,))
    q[..., 0] = np.cos(half)
    q[..., 3] = np.sin(half)
    return q


def synthetic_runlog(n: int = 3, duration_s: float = 2.0, rate_hz: float = 100.0) -> RunLog:
    """Load moving on a smooth path with yaw, quadrotors 3 m above their attachment points."""
    t = np.arange(int(round(duration_s * rate_hz)) + 1) / rate_hz
    s = np.clip(t / max(duration_s, 1e-9), 0.0, 1.0)
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    load_p = np.stack([2.0 * blend, 1.0 * blend, 1.0 + 0.5 * blend], axis=1)
    load_v = np.gradient(load_p, t, axis=0)
    load_a = np.gradient(load_v, t, axis=0)
    yaw = 0.5 * blend
    euler = np.stack([np.zeros_like(t), np.zeros_like(t), yaw], axis=1)
    angle = 2 * np.pi * np.arange(n) / n
    rho = np.stack([0.4 * np.cos(angle), 0.2 * np.sin(angle), np.full(n, 0.1)], axis=1)
    cable = np.full(n, 3.0)
    c, sn = np.cos(yaw), np.sin(yaw)
    rho_world = np.stack(
        [
            c[:, None] * rho[None, :, 0] - sn[:, None] * rho[None, :, 1],
            sn[:, None] * rho[None, :, 0] + c[:, None] * rho[None, :, 1],
            np.broadcast_to(rho[None, :, 2], (t.size, n)),
        ],
        axis=2,
    )
    splay = 0.3 * np.stack([np.cos(angle), np.sin(angle), np.zeros(n)], axis=1)
    quad_p = load_p[:, None, :] + rho_world + splay[None] + np.array([0.0, 0.0, 3.0])
    tension = np.full((t.size, n), 1.4) + 0.1 * np.sin(t)[:, None]
    direction = quad_p - (load_p[:, None, :] + rho_world)
    direction /= np.linalg.norm(direction, axis=2, keepdims=True)
    cable_force = tension[:, :, None] * direction
    pairs = quadrotor_pairs(n)
    separation = np.stack(
        [np.linalg.norm(quad_p[:, i] - quad_p[:, j], axis=1) for i, j in pairs], axis=1
    )
    n_alloc = int(duration_s / 0.05) + 1
    quad_q = np.broadcast_to(_yaw_quaternions(np.zeros(t.size))[:, None, :], (t.size, n, 4))
    return RunLog(
        t_s=t,
        load_position_m=load_p,
        load_velocity_mps=load_v,
        load_quaternion_wxyz=_yaw_quaternions(yaw),
        load_angular_velocity_radps=np.zeros((t.size, 3)),
        load_acceleration_mps2=load_a,
        load_euler_rad=euler,
        desired_position_m=load_p + 0.01,
        desired_velocity_mps=load_v,
        desired_acceleration_mps2=load_a,
        desired_euler_rad=euler,
        position_error_m=np.full((t.size, 3), 0.01),
        attitude_error_rad=np.full(t.size, 0.001),
        quad_position_m=quad_p,
        quad_velocity_mps=np.broadcast_to(load_v[:, None, :], (t.size, n, 3)).copy(),
        quad_quaternion_wxyz=quad_q.copy(),
        quad_angular_velocity_radps=np.zeros((t.size, n, 3)),
        rotor_speed_radps=np.full((t.size, n, 4), 650.0),
        thrust_N=np.full((t.size, n), 6.0),
        cable_tension_N=tension,
        cable_stretch_m=tension / 100.0,
        cable_force_on_load_N=cable_force,
        wrench_command=np.tile([0.0, 0.0, 3.924, 0.0, 0.0, 0.0], (t.size, 1)),
        allocated_force_N=cable_force,
        separation_m=separation,
        alloc_t_s=np.arange(n_alloc) * 0.05,
        qp_status=np.zeros(n_alloc, dtype=np.int64),
        qp_iterations=np.full(n_alloc, 7, dtype=np.int64),
        qp_solve_time_us=np.full(n_alloc, 60.0),
        qp_failed=np.zeros(n_alloc, dtype=bool),
        load_size_m=np.array([0.8, 0.4, 0.2]),
        load_attachment_m=rho,
        quad_attachment_m=np.zeros((n, 3)),
        cable_length_m=cable,
        rotor_arm_m=0.225,
        safety_distance_m=1.45,
        scenario="synthetic",
    )


def _fresh(args: list[str], timeout: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "slcli", *args], capture_output=True, text=True, timeout=timeout
    )


def run_slcli(
    *args: str, timeout: float = 300, fresh: bool = False
) -> subprocess.CompletedProcess[str]:
    """``slcli ARGS``, output captured as text, as ``subprocess.run`` of ``python -m slcli``.

    A child of a warm server (:mod:`tests.cli_server`, one per pytest process, started on the
    first call with the environment the test started with) unless ``fresh``,
    ``SLCLI_TEST_FRESH=1`` (the whole suite the fresh way), or an environment (the test's own
    ``monkeypatch.setenv``) or interpreter other than the server's: then a new interpreter.
    ``fresh=True`` for whatever is about a new process (its imports, its first-run compile
    message, its start-up).
    """
    if fresh or os.environ.get("SLCLI_TEST_FRESH") == "1":
        return _fresh(list(args), timeout)
    server = shared_server()
    if not server.serves(dict(os.environ)):
        return _fresh(list(args), timeout)
    return server.run(list(args), timeout)


#: ``python -c`` of ``slcli`` whose function ``{1}`` of module ``{0}`` first stops the process
#: (SIGSTOP): a phase too short, or too early, to catch from outside is held there.
STOP_IN = """
import os, signal, {0} as module
function = module.{1}
def stopped(*args, **kwargs):
    os.kill(os.getpid(), signal.SIGSTOP)
    return function(*args, **kwargs)
module.{1} = stopped
from slcli.app.cli import entry
entry()
"""


class BackgroundRun:
    """``slcli ARGS`` started in the background, its stderr collected as it comes.

    A run caught in a phase (looping, writing) is paused with SIGSTOP at once, so however fast
    the machine it cannot leave that phase before the test signals it: :meth:`signal_and_wait`
    queues the signal and then resumes the process, which handles the signal first.
    """

    def __init__(self, *args: str, stop_in: str | None = None) -> None:
        entry = ["-m", "slcli"] if stop_in is None else ["-c", STOP_IN.format(*stop_in.split(":"))]
        self.popen = subprocess.Popen(
            [sys.executable, *entry, *args],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        self.chunks: list[str] = []
        stream = self.popen.stderr
        assert stream is not None
        threading.Thread(
            target=lambda: self.chunks.extend(iter(lambda: stream.read(1), "")), daemon=True
        ).start()

    @property
    def stderr(self) -> str:
        return "".join(self.chunks)

    def stopped(self) -> bool:
        """Whether the process is stopped (its ``stop_in`` reached)."""
        return Path(f"/proc/{self.popen.pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "T"

    def pause_when(self, condition: Callable[[], bool], what: str) -> None:
        """Poll ``condition`` every 5 ms; once true, stop the process (SIGSTOP) where it is."""
        pause_each_when([(self, condition)], what)

    def looping(self) -> bool:
        """Whether the run is mid-loop: tqdm's progress bar appears after 2 s in the loop."""
        return "period" in self.stderr

    def pause_when_looping(self) -> None:
        self.pause_when(self.looping, "progress bar")

    def signal_and_wait(self, signum: int) -> float:
        """Send ``signum`` (and resume a paused process); the seconds until it has ended."""
        start = time.monotonic()
        self.popen.send_signal(signum)
        self.popen.send_signal(signal.SIGCONT)
        self.popen.wait(timeout=60)
        return time.monotonic() - start


def pause_each_when(
    waits: list[tuple[BackgroundRun, Callable[[], bool]]], what: str, timeout_s: float = 240
) -> None:
    """Poll each run's condition every 5 ms and pause (SIGSTOP) each as soon as its own holds."""
    deadline = time.monotonic() + timeout_s
    while waits:
        for run, condition in list(waits):
            if condition():
                os.kill(run.popen.pid, signal.SIGSTOP)
                waits.remove((run, condition))
            else:
                assert run.popen.poll() is None, f"ended before {what}: {run.stderr}"
        assert time.monotonic() < deadline, f"no {what} within {timeout_s} s"
        time.sleep(0.005)


def _hover_sweep_args(sweep_dir: Path, *swept: str) -> list[str]:
    """``slcli`` arguments of a 1-s hover sweep over the ``swept`` overrides into ``sweep_dir``."""
    return [
        "run", "-m", "scenario=hover", "scenario.duration_s=1", "logging.figures=false",
        *swept, f"hydra.sweep.dir={sweep_dir}",
    ]  # fmt: skip


def _read_sweep_rows(sweep_dir: Path) -> list[dict[str, str]]:
    """The rows of a sweep's sweep_summary.csv."""
    with open(sweep_dir / "sweep_summary.csv", newline="") as handle:
        return list(csv.DictReader(handle))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.fixture(scope="session")
def alive() -> Callable[[int], bool]:
    """``alive(pid)``: whether process ``pid`` exists (a zombie counts: reap it first)."""
    return _alive


@pytest.fixture(scope="session")
def make_runlog() -> Callable[..., RunLog]:
    """``make_runlog(n=3, duration_s=2.0, rate_hz=100.0)``: a synthetic RunLog."""
    return synthetic_runlog


def _one_line_error(result: subprocess.CompletedProcess[str], code: int, *words: str) -> None:
    assert result.returncode == code, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("slcli: error: "), result.stderr
    for word in words:
        assert word in lines[0], lines[0]


@pytest.fixture(scope="session")
def one_line_error() -> Callable[..., None]:
    """``one_line_error(result, code, *words)``: the process exited ``code`` with exactly one
    line ``slcli: error: ...`` on stderr, containing each of ``words``."""
    return _one_line_error


@pytest.fixture(scope="session")
def compose() -> Callable[..., DictConfig]:
    """``compose(*overrides)``: the config ``slcli run`` would compose, quiet and file-free."""
    return lambda *overrides: compose_config([*QUIET, *overrides])


@pytest.fixture(scope="session")
def slcli() -> Callable[..., subprocess.CompletedProcess[str]]:
    """``slcli(*args, timeout=300, fresh=False)``: the CLI as a subprocess, output captured
    (:func:`run_slcli`)."""
    return run_slcli


@pytest.fixture(scope="session")
def hover_sweep_args() -> Callable[..., list[str]]:
    """``hover_sweep_args(sweep_dir, *swept)``: a 1-s hover sweep's ``slcli`` arguments."""
    return _hover_sweep_args


@pytest.fixture(scope="session")
def read_sweep_rows() -> Callable[[Path], list[dict[str, str]]]:
    """``read_sweep_rows(sweep_dir)``: the rows of sweep_summary.csv."""
    return _read_sweep_rows


HoverSweep = tuple[subprocess.CompletedProcess[str], list[dict[str, str]], Path]


@pytest.fixture
def hover_sweep(tmp_path: Path) -> Callable[..., HoverSweep]:
    """``hover_sweep(*swept)``: a 1-s hover sweep over the ``swept`` overrides into
    ``tmp_path / "sweep"``, checked to exit 0; (the process, the rows of sweep_summary.csv, the
    sweep directory)."""

    def run(*swept: str) -> HoverSweep:
        sweep_dir = tmp_path / "sweep"
        result = run_slcli(*_hover_sweep_args(sweep_dir, *swept))
        assert result.returncode == 0, result.stderr
        return result, _read_sweep_rows(sweep_dir), sweep_dir

    return run


@pytest.fixture
def background() -> Iterator[Callable[..., BackgroundRun]]:
    """``background(*args, stop_in=None)``: ``slcli ARGS`` started in the background (a
    :class:`BackgroundRun`), stopping itself on entering ``stop_in`` ("module:function") if
    given; whatever is still running at the end of the test is killed."""
    started: list[BackgroundRun] = []

    def start(*args: str, stop_in: str | None = None) -> BackgroundRun:
        started.append(BackgroundRun(*args, stop_in=stop_in))
        return started[-1]

    yield start
    for run in started:
        if run.popen.poll() is None:
            run.popen.kill()
            run.popen.wait()
