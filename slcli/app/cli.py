"""Console entry point: ``slcli run | analyze | report | bench``; a thin dispatcher in front of
Hydra.

Configuration errors are caught before Hydra starts (one line, exit 2); the run's own exit code
(0 ok, 1 diverged/infeasible, 3 internal error, 4 outputs not written, 130 interrupted) becomes
the process's. SIGTERM is handled as SIGINT from the first line on, so a signal in any phase
(start-up, simulation, writing) ends with 130 and no traceback.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import traceback
from types import FrameType

from slcli.app.usage import COMMANDS, OWN_ARGUMENTS, USAGE
from slcli.errors import EXIT_CONFIG, EXIT_INTERNAL, EXIT_INTERRUPTED, fail

#: Set by the first SIGINT/SIGTERM. A KeyboardInterrupt raised inside OmegaConf's or Hydra's
#: code can surface as another exception (their cleanup fails on the half-changed state, e.g. an
#: AttributeError about ``_invalidate_flags_cache``): after a signal, any exception is its
#: consequence and the command ends as interrupted, not as an internal error.
_signalled = False


def _interrupt(signum: int, frame: FrameType | None) -> None:
    """SIGINT and SIGTERM: KeyboardInterrupt (a run's own handler comes later)."""
    global _signalled
    _signalled = True
    raise KeyboardInterrupt


def _stop_at_once(signum: int, frame: FrameType | None) -> None:
    """SIGINT/SIGTERM while ``slcli run`` starts up: exit 130 at once. A KeyboardInterrupt raised
    there lands inside Hydra's or OmegaConf's composition and can leave their state broken (an
    exit 2 about ``_invalidate_flags_cache``, or the interrupt escaping as a kill by SIGINT);
    nothing of the run is half-written yet (its files are written atomically), and the run's own
    handler (:class:`slcli.app.run.StopRequest`, the sweep's) takes over from here on."""
    sys.stderr.flush()
    os._exit(EXIT_INTERRUPTED)


def main(argv: list[str] | None = None) -> int:
    global _signalled
    _signalled = False
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, _interrupt)
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(USAGE)
        return 0 if args else EXIT_CONFIG
    if args[0] == "--version":
        from importlib.metadata import version  # lazy: start-up time

        print(f"slcli {version('slcli')}")
        return 0
    command, rest = args[0], args[1:]
    if command in OWN_ARGUMENTS and any(a in ("-h", "--help") for a in rest):
        print(USAGE)  # (run and analyze pass --help on to Hydra: its help lists the config)
        return 0
    options = [a for a in rest if a.startswith("-")]
    if command == "report":  # a user's config tree, as for run and analyze
        options = [a for a in options if a.partition("=")[0] not in ("--config-dir", "-cd")]
    if command in OWN_ARGUMENTS and (option := next(iter(options), None)):
        return fail(f"{command}: unknown option {option!r}; it takes key=value arguments only")
    try:
        if command == "run":
            for signum in (signal.SIGINT, signal.SIGTERM):
                signal.signal(signum, _stop_at_once)
            from slcli.app.hydra_app import run_command  # lazy: start-up time

            return run_command(rest)
        if command == "analyze":
            from slcli.app.analyze import analyze_command  # lazy: start-up time

            return analyze_command(rest)
        if command == "report":
            from slcli.app.report import report_command  # lazy: start-up time

            return report_command(rest)
        if command == "bench":
            from slcli.app.bench import bench_command  # lazy: start-up time

            return bench_command(rest)
        if command == "feasibility":
            from slcli.app.feasibility import feasibility_command  # lazy: start-up time

            return feasibility_command(rest)
        if command == "render":
            from slcli.app.render import render_command  # lazy: start-up time

            return render_command(rest)
        if command == "export":
            from slcli.app.export import export_command  # lazy: start-up time

            return export_command(rest)
        if command == "completion":
            from slcli.app.completion import completion_command  # lazy: start-up time

            return completion_command(rest)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except Exception as error:  # an internal error: say so plainly, keep the trace for a report
        if _signalled:
            return EXIT_INTERRUPTED
        traceback.print_exc()
        return fail(f"internal error: {error}", EXIT_INTERNAL)
    return fail(f"unknown command {command!r}; allowed: {', '.join(COMMANDS)}")


def entry() -> None:
    """The console script and ``python -m slcli``: :func:`main`, then exit without the
    interpreter's teardown (~0.5 s after a run: freeing numba's and Hydra's state, a final
    garbage collection) once everything is written: every output file is complete and closed
    by then, stdout, stderr and the logging handlers are flushed here. A process that started
    joblib workers (a sweep) exits normally: their resource tracker expects it."""
    code = main()
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    if "joblib.externals.loky" in sys.modules:
        sys.exit(code)
    os._exit(code)


if __name__ == "__main__":
    entry()
