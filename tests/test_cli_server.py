"""The suite's warm ``python -m slcli`` (``tests/cli_server.py``): a child of the server must
start, run and end as a new interpreter would, and ``slcli`` falls back to one whenever the
server's start-up state could differ from it."""

from __future__ import annotations

import inspect
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.cli_server import note_test_start, shared_server

#: ``python -m probe MODE``: what a process can see of how it started, then ends by ``MODE``.
PROBE = """
import atexit, json, os, signal, sys, time
names = ("SIGINT", "SIGTERM", "SIGPIPE", "SIGXFSZ", "SIGCHLD", "SIGHUP", "SIGUSR1", "SIGALRM")
print(json.dumps({
    "argv": sys.argv, "path0": sys.path[0], "cwd": os.getcwd(), "name": __name__,
    "main": sys.modules["__main__"].__file__, "stdin": sys.stdin.read(),
    "probe_value": os.environ.get("PROBE_VALUE"), "fds": sorted(os.listdir("/proc/self/fd")),
    "handlers": {n: str(signal.getsignal(getattr(signal, n))) for n in names},
}))
print("to stderr", file=sys.stderr)
atexit.register(print, "atexit ran")
mode = sys.argv[1]
if mode == "raise":
    raise ValueError("probe failed")
if mode == "signal":
    sys.stdout.flush()
    os.kill(os.getpid(), signal.SIGTERM)
if mode == "hang":
    import subprocess
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    with open("pids", "w") as handle:
        handle.write(f"{os.getpid()} {sleeper.pid}")
    time.sleep(600)
sys.exit(int(mode))
"""


@pytest.fixture
def probe_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A working directory holding ``probe.py``, made the current one."""
    (tmp_path / "probe.py").write_text(PROBE)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def fresh_probe(mode: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "probe", mode],
        stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60,
    )  # fmt: skip


@pytest.mark.parametrize("mode", ["0", "2", "raise", "signal"])
def test_a_child_starts_and_ends_as_a_new_interpreter(
    mode: str, probe_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PROBE_VALUE", "the caller's")
    warm = shared_server().run([mode], timeout=60, module="probe")
    fresh = fresh_probe(mode)
    assert (warm.args, warm.returncode) == (fresh.args, fresh.returncode)
    assert warm.stdout == fresh.stdout, (warm.stdout, fresh.stdout)
    seen = json.loads(warm.stdout.splitlines()[0])
    assert seen["cwd"] == seen["path0"] == str(probe_dir)
    assert seen["probe_value"] == "the caller's" and seen["stdin"] == ""
    assert seen["argv"] == [str(probe_dir / "probe.py"), mode] and seen["name"] == "__main__"
    expected = {
        "0": (0, "atexit ran"),
        "2": (2, "atexit ran"),
        "raise": (1, "atexit ran"),
        "signal": (-signal.SIGTERM, None),
    }[mode]
    assert warm.returncode == expected[0]
    assert (warm.stdout.splitlines()[-1] if expected[1] else None) == expected[1]
    assert warm.stderr.splitlines()[0] == "to stderr"
    assert warm.stderr.splitlines()[-1] == fresh.stderr.splitlines()[-1]
    if mode == "raise":
        assert "Traceback" in warm.stderr
        assert warm.stderr.splitlines()[-1] == "ValueError: probe failed"


def _gone(pid: int) -> bool:
    """Whether process ``pid`` has ended (a zombie counts as ended), waiting up to 10 s."""
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            return True
        if state == "Z":
            return True
        time.sleep(0.05)
    return False


def test_a_timeout_kills_the_child_and_its_children_and_raises(probe_dir: Path) -> None:
    server = shared_server()
    start = time.monotonic()
    with pytest.raises(subprocess.TimeoutExpired) as raised:
        server.run(["hang"], timeout=3, module="probe")
    assert time.monotonic() - start < 30
    assert raised.value.timeout == 3 and raised.value.cmd[-2:] == ["probe", "hang"]
    child, sleeper = (int(pid) for pid in (probe_dir / "pids").read_text().split())
    assert _gone(child) and _gone(sleeper)
    assert server.run(["0"], timeout=60, module="probe").returncode == 0  # still serving


def test_a_changed_environment_gets_a_fresh_interpreter(
    slcli: Callable[..., subprocess.CompletedProcess[str]],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A variable read at start-up (here PYTHONPATH: a new interpreter imports the
    ``sitecustomize`` it finds there; the server's children never do) must reach a new one."""
    server = shared_server()
    assert server.serves(dict(os.environ))
    marker = tmp_path / "started"
    (tmp_path / "sitecustomize.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    assert not server.serves(dict(os.environ))
    assert slcli("--version").returncode == 0
    assert marker.exists()


def test_a_variable_left_set_by_an_earlier_test_gets_a_server_started_with_it(
    slcli: Callable[..., subprocess.CompletedProcess[str]],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A test starting in a changed environment (here: as if an earlier one had set PYTHONPATH
    for good) gets a server that started in it (it imported the ``sitecustomize``), and the
    commands run warm again (the children never import it)."""
    first = shared_server()
    marker = tmp_path / "started"
    (tmp_path / "sitecustomize.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    note_test_start()
    assert slcli("--version").returncode == 0
    assert shared_server() is not first and marker.exists()
    marker.unlink()
    assert slcli("--version").returncode == 0
    assert not marker.exists() and shared_server().serves(dict(os.environ))


@pytest.mark.parametrize("how", ["fresh=True", "SLCLI_TEST_FRESH=1", "warm"])
def test_fresh_is_chosen_by_keyword_or_variable(
    how: str,
    slcli: Callable[..., subprocess.CompletedProcess[str]],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fresh_runs: list[list[str]] = []
    conftest = inspect.getmodule(slcli)
    original = conftest._fresh  # type: ignore[union-attr]

    def counted(args: list[str], timeout: float) -> Any:
        fresh_runs.append(args)
        return original(args, timeout)

    monkeypatch.setattr(conftest, "_fresh", counted)
    if how == "SLCLI_TEST_FRESH=1":
        monkeypatch.setenv("SLCLI_TEST_FRESH", "1")
    result = slcli("--version", fresh=how == "fresh=True")
    assert result.returncode == 0 and result.stdout.startswith("slcli ")
    assert fresh_runs == ([] if how == "warm" else [["--version"]])


def test_a_hostile_row_says_the_same_both_ways(
    slcli: Callable[..., subprocess.CompletedProcess[str]], tmp_path: Path
) -> None:
    args = ("run", "scenario=hover", "wind=dryden", "wind.seed=-1", f"hydra.run.dir={tmp_path}")
    warm, fresh = slcli(*args), slcli(*args, fresh=True)
    assert warm.returncode == fresh.returncode == 2
    assert warm.stderr == fresh.stderr == "slcli: error: wind.seed=-1: must be >= 0\n"
    assert warm.stdout == fresh.stdout
