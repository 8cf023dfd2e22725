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

from slcli.errors import EXIT_CONFIG, EXIT_INTERNAL, EXIT_INTERRUPTED, fail
from slcli.files import conf_dir

_USAGE = """usage: slcli <command> [overrides...]

commands:
  run [-m] [key=value ...]   simulate one scenario (or sweep with -m / +sweep=NAME)
  analyze [-m] [key=value ...] [out=DIR]
                             closed-loop modes about a trim (hover, or the steady end of a
                             scenario): modes.json, modes.csv, pole_map.png; -m: root locus
  report [--config-dir DIR] [out=DIR] [key=value ...]
                             rerun the report's scenarios (defaults and report-faithful),
                             write fig02..fig13.png + report.md with the claim table
  bench [scenario=NAME] [repeat=N] [key=value ...]
                             benchmark a scenario; prints one JSON object
  feasibility [out=DIR] [step_deg=2.5] [sweep=DIR] [key=value ...]
                             static attitude-feasibility map (beside a sweep's map)
  feasibility mode=wind [out=DIR] [direction_step_deg=15] [load_attitude=level|free]
                             static wind envelope of plant=report and four_corners
  render RUN_DIR [out=FILE.mp4|.gif] [speed=1] [fps=20]
                             an animation of a finished run from its log.mcap
  export RUN_DIR [format=csv|parquet|npz] [out=DIR]
                             a run's time series, one file per channel
  completion bash|zsh        a shell completion script (commands, config groups, keys);
                             in ~/.bashrc: eval "$(slcli completion bash)", ~/.zshrc: zsh
  run --help                 config groups and options (Hydra help)
  --version                  the installed slcli version

scenarios: {scenarios}
examples:
  slcli run scenario=offset_attachment
  slcli run scenario=nominal allocation=least_norm sim.dt_s=0.0005
  slcli run -m +sweep=attitude_limits
  slcli run +study=monte_carlo study.samples=1000 study.seed=1   (Monte-Carlo study)
  slcli analyze scenario=hover load_controller.design_model=physical
  slcli analyze -m scenario=hover load_controller.integral_gain=0.05,0.1,0.2
  slcli run +sweep=tune_lqr hydra.sweeper.n_trials=40
  slcli run --config-dir ~/my_conf scenario=my_scenario   (-cd DIR: your tree first)
exit codes: 0 ok, 1 diverged or infeasible, 2 bad configuration, 3 internal error,
            4 outputs could not be written, 130 interrupted
"""


def scenario_names() -> list[str]:
    """The shipped scenarios: the files of the config tree's ``scenario`` group."""
    return sorted(path.stem for path in (conf_dir() / "scenario").glob("*.yaml"))


USAGE = _USAGE.format(scenarios=", ".join(scenario_names()))


def _terminate(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt  # SIGTERM takes the SIGINT path (a run's own handler comes later)


def _stop_at_once(signum: int, frame: FrameType | None) -> None:
    """SIGINT/SIGTERM while ``slcli run`` starts up: exit 130 at once. A KeyboardInterrupt raised
    there lands inside Hydra's or OmegaConf's composition and can leave their state broken (an
    exit 2 about ``_invalidate_flags_cache``, or the interrupt escaping as a kill by SIGINT);
    nothing of the run is half-written yet (its files are written atomically), and the run's own
    handler (:class:`slcli.app.run.StopRequest`, the sweep's) takes over from here on."""
    sys.stderr.flush()
    os._exit(EXIT_INTERRUPTED)


#: Commands that read their own key=value arguments (not through Hydra's command line).
OWN_ARGUMENTS = ("report", "bench", "feasibility", "render", "export")
COMMANDS = ("run", "analyze", *OWN_ARGUMENTS, "completion")


def main(argv: list[str] | None = None) -> int:
    signal.signal(signal.SIGTERM, _terminate)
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
