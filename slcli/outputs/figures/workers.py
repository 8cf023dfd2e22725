"""A run's figures drawn by a forked helper while the run simulates and writes its log.

Importing matplotlib and drawing the four run figures costs more CPU than a 60-s simulation.
A single ``slcli run`` on Linux therefore forks a helper when it starts: the helper imports
matplotlib and warms its font and mathtext caches on the second core while the run composes,
builds and simulates on the first; then it reads the run log from a pipe, forks once more and
the two draw their shares of the figures side by side, while the run writes ``log.mcap``.
Forking shares everything already imported; a spawned interpreter would import numpy, numba
and slcli again. The PNGs are the ones :func:`draw_figures` writes in-process (sweep jobs, one
core, other systems), through the same atomic writes.

The helpers ignore SIGINT and SIGTERM and live in a process group of their own: the run stops
them (SIGKILL to the group) and removes what they left half-written, so one signal to the run
is enough whatever phase they are in.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import select
import signal
import threading
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

from slcli.errors import EXIT_INTERNAL, EXIT_OK, EXIT_OUTPUT, OutputError
from slcli.files import remove_part_files
from slcli.processes import kill_and_reap

if TYPE_CHECKING:
    from slcli.sim.runlog import RunLog

#: The figures of a run by name (the terrain pair only for terrain runs).
FIGURES = ("states", "errors", "forces_separation", "trajectory_3d", "terrain")
#: What each of the two helpers draws: about even (0.6-0.8 s each on the 2-core machine).
SHARES = (("states", "forces_separation"), ("errors", "trajectory_3d", "terrain"))


def draw_figures(log: RunLog, out_dir: Path, names: Sequence[str] = FIGURES) -> None:
    """Write the named figures of ``log`` into ``out_dir`` (report Figs. 2-5, terrain views)."""
    from slcli.outputs.figures.run import plot_run  # lazy: matplotlib only when drawing
    from slcli.outputs.figures.terrain import plot_terrain_figures  # lazy: start-up time

    plot_run(log, out_dir, names=[name for name in names if name != "terrain"])
    if "terrain" in names:
        plot_terrain_figures(log, out_dir)  # terrain runs only


class FigureWorkers:
    """The forked figure helper of one run (``with FigureWorkers() as workers:``).

    :meth:`draw` hands it the log (False, and nothing sent, when the log cannot be pickled:
    the caller draws in-process then); :meth:`wait` waits for the figures and raises
    :class:`~slcli.errors.OutputError` for one that could not be written. Leaving the block
    any other way stops the helpers and removes their half-written files.
    """

    def __init__(self) -> None:
        log_read, self._log_write = os.pipe()
        self._error_read, error_write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the helper: never returns into the run's code
            code = EXIT_INTERNAL
            try:
                os.close(self._log_write)
                os.close(self._error_read)
                code = _serve(log_read, error_write)
            finally:
                os._exit(code)
        with contextlib.suppress(OSError):  # (the helper does it too: whichever runs first)
            os.setpgid(pid, pid)
        os.close(log_read)
        os.close(error_write)
        self._pid = pid
        self._out_dir: Path | None = None
        self._writer: threading.Thread | None = None
        self._status: int | None = None

    def __enter__(self) -> FigureWorkers:
        return self

    def draw(self, log: RunLog, out_dir: Path) -> bool:
        try:
            data = pickle.dumps((log, out_dir))
        except (pickle.PicklingError, TypeError, AttributeError):
            return False
        self._out_dir = out_dir
        # the helper may still be importing: a thread writes the pipe, the run writes its log
        self._writer = threading.Thread(target=_send, args=(self._log_write, data), daemon=True)
        self._writer.start()
        return True

    def wait(self) -> None:
        """Until both drawers are done. Never one blocking call: a signal to the run may be
        delivered to another of its threads (tqdm's monitor, the pipe writer), and Python runs
        the handler in the main thread only when that returns to the interpreter."""
        assert self._writer is not None
        while self._writer.is_alive():
            self._writer.join(POLL_S)
        received = b""
        while chunk := _read_when_ready(self._error_read):
            received += chunk
        message = received.decode(errors="replace").strip()
        self._status = os.waitstatus_to_exitcode(os.waitpid(self._pid, 0)[1])
        if self._status == EXIT_OK:
            return
        line = message.splitlines()[-1] if message else f"exit code {self._status}"
        if self._status == EXIT_OUTPUT:  # "<path>: <OS error>", as OutputError has it
            path, _, reason = line.partition(": ")
            raise OutputError(path, OSError(0, reason))
        raise RuntimeError(f"the figure helper failed: {line}")

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Stop helpers still running (an exception or a signal in the run; or a run that drew
        nothing) and drop their half-written files."""
        if self._status is None:
            kill_and_reap(self._pid, group=True)  # the helper and its second drawer
        if self._writer is not None:
            self._writer.join()
        else:
            os.close(self._log_write)
        os.close(self._error_read)
        if kind is not None and self._out_dir is not None and self._out_dir.exists():
            remove_part_files(self._out_dir)


#: How often the run, waiting for its helpers, returns to the interpreter (to handle a signal).
POLL_S = 0.05


def _read_when_ready(fd: int) -> bytes:
    """The next bytes of ``fd`` (empty at its end), waiting in steps of :data:`POLL_S`."""
    while not select.select([fd], [], [], POLL_S)[0]:
        pass
    return os.read(fd, 4096)


def _send(fd: int, data: bytes) -> None:
    with contextlib.suppress(BrokenPipeError), os.fdopen(fd, "wb") as pipe:
        pipe.write(data)  # closing it tells the helper the log is complete


def _serve(log_fd: int, error_fd: int) -> int:
    """The helper: warm up, read the log, fork a second drawer, draw, report the first error."""
    os.setpgid(0, 0)  # its own group: the run stops both drawers with one killpg
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_IGN)  # the run decides when a helper stops
    from slcli.outputs.figures.common import warm_up  # lazy: matplotlib, while the run simulates

    warm_up()
    with os.fdopen(log_fd, "rb") as pipe:
        data = pipe.read()
    if not data:  # the run ended without figures
        return EXIT_OK
    log, out_dir = pickle.loads(data)
    drawer = os.fork()
    code = _draw_share(log, out_dir, SHARES[1 if drawer == 0 else 0], error_fd)
    if drawer == 0:
        os._exit(code)
    other = os.waitstatus_to_exitcode(os.waitpid(drawer, 0)[1])
    return code if code != EXIT_OK else other


def _draw_share(log: RunLog, out_dir: Path, names: Sequence[str], error_fd: int) -> int:
    """Draw ``names``; an error is written as one line to ``error_fd``."""
    try:
        draw_figures(log, out_dir, names)
    except OutputError as error:
        os.write(error_fd, f"{error.filename}: {error.strerror}\n".encode())
        return EXIT_OUTPUT
    except Exception as error:
        os.write(error_fd, f"{type(error).__name__}: {error}\n".encode())
        return EXIT_INTERNAL
    return EXIT_OK
