"""A warm ``python -m slcli`` for the suite: one interpreter that has imported what every command
imports (Hydra, OmegaConf, numpy, scipy, numba, the config builder, the simulation loop) forks a
child per request, so a CLI test pays for its command and not for ~2.5 s of start-up.

``python -m tests.cli_server`` (exec'd, never a fork of pytest) reads one JSON request a line on
stdin: ``{"module", "argv", "cwd", "env", "stdout", "stderr"}`` (the last two: files the child
writes). It
answers ``{"pid": ...}`` once the child is forked and ``{"status": ...}`` (``os.waitpid``'s
status) once it has ended, and serves the next request; it ends when stdin closes.

The child is set up as a fresh ``python -m slcli`` would be: stdin from /dev/null, stdout and
stderr on the request's files, the request's working directory, environment and ``sys.path[0]``,
the signal handlers Python starts with, and the module (``slcli``: its ``__main__.py``) run as
``__main__`` with ``sys.argv`` set by :mod:`runpy` as ``-m`` sets it. It ends through the
interpreter's own exit (``SystemExit``, an uncaught exception's traceback and status 1, a
signal), as that process would.

:class:`CliServer` is the client ``tests/conftest.py`` uses.
"""

from __future__ import annotations

import atexit
import json
import locale
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: The handlers a fresh interpreter has (read before any import below can install its own).
FRESH_HANDLERS = {
    signum: handler
    for signum in signal.valid_signals()
    if (handler := signal.getsignal(signum)) is not None
}

#: Environment variables pytest changes per test (they are passed on, never compared).
PER_TEST_ENV = ("PYTEST_CURRENT_TEST",)

ROOT = Path(__file__).resolve().parent.parent


def _preload() -> None:
    """Import what ``slcli run`` imports before it reaches its command (``python -X importtime
    -m slcli run ...``), pandas (a study's tables, a report's, feasibility's) and the run
    figures' matplotlib (0.75 s of CPU in every run that draws them: its figure helpers find it
    imported, as they would after a warm-up; what they draw does not change), not joblib's
    loky (its presence changes how :func:`slcli.app.cli.entry` exits)."""
    import pandas  # noqa: F401

    import slcli.app.analyze  # noqa: F401
    import slcli.app.cli  # noqa: F401
    import slcli.app.hydra_app  # noqa: F401
    import slcli.config.build  # noqa: F401
    import slcli.control.allocation  # noqa: F401
    import slcli.outputs.figures.run  # noqa: F401
    import slcli.sim.loop  # noqa: F401


def serve() -> dict[str, Any] | None:
    """Serve requests until stdin closes (then None); in a forked child, return its request."""
    requests = os.fdopen(os.dup(0), "r")
    replies = os.fdopen(os.dup(1), "w")
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1):  # the protocol's pipes are the server's alone
        os.dup2(null, fd)
    os.close(null)
    _preload()
    for line in requests:
        job = json.loads(line)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            requests.close()
            replies.close()
            return job
        print(json.dumps({"pid": pid}), file=replies, flush=True)
        _, status = os.waitpid(pid, 0)
        print(json.dumps({"status": status}), file=replies, flush=True)
    return None


def become_fresh(job: dict[str, Any]) -> None:
    """Set up this forked child as a new ``python -m MODULE`` process of ``job``."""
    for fd, path, flags in (
        (0, os.devnull, os.O_RDONLY),
        (1, job["stdout"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC),
        (2, job["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC),
    ):
        opened = os.open(path, flags, 0o600)
        os.dup2(opened, fd)
        os.close(opened)
    os.chdir(job["cwd"])
    os.environ.clear()
    os.environ.update(job["env"])
    for signum, handler in FRESH_HANDLERS.items():
        if signal.getsignal(signum) != handler:
            signal.signal(signum, handler)
    signal.set_wakeup_fd(-1)
    sys.path[0] = job["cwd"]  # ``-m`` puts the working directory first
    sys.argv[1:] = job["argv"]


def _descendants(pid: int) -> list[int]:
    """``pid`` and every process below it, each stopped (SIGSTOP) as it is found so that none
    starts another meanwhile."""
    found, queue = [], [pid]
    while queue:
        parent = queue.pop()
        try:
            os.kill(parent, signal.SIGSTOP)
        except ProcessLookupError:
            continue
        found.append(parent)
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue
            if int(fields[1]) == parent:
                queue.append(int(stat.parent.name))
    return found


class CliServer:
    """A running ``tests.cli_server``, started with environment ``env`` (a copy)."""

    def __init__(self, env: dict[str, str]) -> None:
        self.env = dict(env)
        self.executable = sys.executable
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 (open while the server runs)
        self._process = subprocess.Popen(
            [self.executable, "-m", "tests.cli_server"],
            cwd=ROOT, env=self.env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=self._log,
        )  # fmt: skip
        self._buffer = b""

    def serves(self, env: dict[str, str]) -> bool:
        """Whether a child of this server would start as ``sys.executable`` with ``env`` would:
        the same interpreter and the environment its imports read."""
        return (
            sys.executable == self.executable
            and self._process.poll() is None
            and _compared(env) == _compared(self.env)
        )

    def run(
        self, argv: list[str], timeout: float, module: str = "slcli"
    ) -> subprocess.CompletedProcess[str]:
        """``python -m MODULE ARGV`` in the caller's working directory and environment, as
        ``subprocess.run(..., capture_output=True, text=True, timeout=timeout)`` runs it."""
        args = [self.executable, "-m", module, *argv]
        with tempfile.TemporaryDirectory(prefix="slcli-") as scratch:
            out, err = Path(scratch, "stdout"), Path(scratch, "stderr")
            job = {
                "module": module, "argv": argv, "cwd": os.getcwd(), "env": dict(os.environ),
                "stdout": str(out), "stderr": str(err),
            }  # fmt: skip
            stdin = self._process.stdin
            assert stdin is not None
            stdin.write((json.dumps(job) + "\n").encode())
            stdin.flush()
            pid = self._reply(None)["pid"]
            deadline = time.monotonic() + timeout
            reply = self._reply(deadline)
            if reply is None:  # as subprocess.run: kill, wait, raise
                for process in _descendants(pid):
                    os.kill(process, signal.SIGKILL)
                self._reply(None)
                raise subprocess.TimeoutExpired(args, timeout, _text(out), _text(err))
            code = os.waitstatus_to_exitcode(reply["status"])
            return subprocess.CompletedProcess(args, code, _text(out), _text(err))

    def _reply(self, deadline: float | None) -> Any:
        """The server's next reply line; None once ``deadline`` (monotonic) has passed first."""
        stdout = self._process.stdout
        assert stdout is not None
        while b"\n" not in self._buffer:
            wait = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not select.select([stdout], [], [], wait)[0]:
                return None
            chunk = os.read(stdout.fileno(), 65536)
            if not chunk:
                self._log.seek(0)
                log = self._log.read().decode(errors="replace")
                raise RuntimeError(f"tests.cli_server ended: {log}")
            self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\n", 1)
        return json.loads(line)

    def close(self) -> None:
        """End the server (stdin closed: it returns from :func:`serve`)."""
        if self._process.stdin is not None:
            self._process.stdin.close()
        try:
            self._process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        self._log.close()


#: The environment the current test started with (before its fixtures), see :func:`note_test_start`.
_test_env = dict(os.environ)
_shared: list[CliServer] = []


def note_test_start() -> None:
    """Note the environment a test starts with: what it changes itself (``monkeypatch.setenv``)
    gets a new interpreter; what an earlier test left changed for good (a library that sets a
    variable on import, as rasterio does) gets a server started with it."""
    global _test_env
    _test_env = dict(os.environ)


def shared_server() -> CliServer:
    """This process's server for the environment the current test started with: started on the
    first call, started again when that environment is another, ended when the process exits."""
    if _shared and _compared(_shared[0].env) != _compared(_test_env):
        _shared.pop().close()
    if not _shared:
        _shared.append(CliServer(_test_env))
    return _shared[0]


@atexit.register
def _end_shared() -> None:
    while _shared:
        _shared.pop().close()


def _compared(env: dict[str, str]) -> dict[str, str]:
    return {key: value for key, value in env.items() if key not in PER_TEST_ENV}


def _text(path: Path) -> str:
    """A captured stream as ``subprocess.run(..., text=True)`` decodes it (universal newlines)."""
    raw = path.read_bytes() if path.exists() else b""
    text = raw.decode(locale.getpreferredencoding(False))
    return text.replace("\r\n", "\n").replace("\r", "\n")


if __name__ == "__main__":
    request = serve()
    if request is not None:
        import runpy

        become_fresh(request)
        runpy.run_module(request["module"], run_name="__main__", alter_sys=True)
