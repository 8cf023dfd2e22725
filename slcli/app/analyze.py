"""``slcli analyze [overrides] [out=DIR]``: the closed-loop modes about a trim.

A Hydra app like ``slcli run``: overrides and sweeps (``-m``) work the same way. Each job writes
modes.json, modes.csv, pole_map.png, kick.png and summary.json into its directory (default
``results/analyze/<scenario>/<timestamp>/``); a sweep also gets root_locus.png.
"""

from __future__ import annotations

import sys
from pathlib import Path

from omegaconf import DictConfig

from slcli.app.hydra_app import run_command
from slcli.config.build import assemble
from slcli.errors import EXIT_CONFIG, EXIT_FAILED_RUN, EXIT_OK, ConfigError, fail
from slcli.files import write_json_atomic

RUN_DIR = "results/analyze/${scenario.name}/${now:%Y-%m-%d_%H-%M-%S}"
SWEEP_DIR = "results/analyze/sweeps/${now:%Y-%m-%d_%H-%M-%S}"


def analyze_config(cfg: DictConfig, out_dir: Path) -> int:
    """Analyse one composed config into ``out_dir``; returns the process exit code."""
    from slcli.analysis.modes import analyze_system  # lazy: the simulation, in a job only
    from slcli.analysis.modes_files import (  # lazy: as above
        format_modes,
        kick_mismatch_line,
        write_analysis,
    )
    from slcli.analysis.period_map import AnalysisError  # lazy: as above

    settings = cfg.analyze
    time_s = float(cfg.scenario.duration_s if settings.time_s is None else settings.time_s)
    try:
        system = assemble(cfg)
        analysis = analyze_system(
            system,
            time_s,
            float(settings.relative_step),
            float(settings.kick_size),
            float(settings.kick_cycles),
            bool(settings.validate),
        )
    except ConfigError as error:
        write_json_atomic(
            out_dir / "summary.json", {"status": "invalid", "status_reason": str(error)}
        )
        return fail(str(error), EXIT_CONFIG)
    except AnalysisError as error:
        write_json_atomic(
            out_dir / "summary.json", {"status": "failed", "status_reason": str(error)}
        )
        return fail(str(error), EXIT_FAILED_RUN)
    write_analysis(analysis, out_dir)
    if cfg.logging.table:
        print(format_modes(analysis))
        print(f"  outputs in {out_dir}")
    if analysis.validation is not None and analysis.validation.mismatch:
        # the modes are written, but the nonlinear loop does not confirm them: said even
        # without the table
        print(f"slcli: warning: {kick_mismatch_line(analysis.validation)}", file=sys.stderr)
    return EXIT_OK


def analyze_command(args: list[str]) -> int:
    """``out=DIR`` names the output (or sweep) directory; everything else is a Hydra override."""
    rest, dirs = [], {"hydra.run.dir": RUN_DIR, "hydra.sweep.dir": SWEEP_DIR}
    for arg in args:
        key, _, value = arg.partition("=")
        if key == "out":
            if not value:
                return fail("out=: needs a directory (out=DIR)")
            dirs = {"hydra.run.dir": value, "hydra.sweep.dir": value}
        else:
            rest.append(arg)
    given = {a.partition("=")[0] for a in rest}
    defaults = [f"{k}={v}" for k, v in dirs.items() if k not in given]
    return run_command([*rest, *defaults], work=analyze_config)
