"""One run, end to end: config -> system -> simulation -> summary.json, log.mcap, figures.

Outputs are written atomically. SIGINT/SIGTERM stop the loop at the next allocation period; the
run then writes complete outputs with status ``interrupted`` (exit 130).
"""

from __future__ import annotations

import contextlib
import json
import signal
import time
from pathlib import Path
from types import FrameType
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf

from slcli.assemble import assemble
from slcli.cli import EXIT_CONFIG, EXIT_FAILED_RUN, EXIT_INTERRUPTED, EXIT_OK, fail
from slcli.config import ConfigError
from slcli.io.atomic import write_json_atomic
from slcli.metrics import config_hash, summarize
from slcli.model.params import rotor_set_max_thrust_N
from slcli.sim import Outcome, simulate

EXIT_CODES = {
    "ok": EXIT_OK,
    "diverged": EXIT_FAILED_RUN,
    "infeasible": EXIT_FAILED_RUN,
    "interrupted": EXIT_INTERRUPTED,
}


class StopRequest:
    """Signal handler state: set by SIGINT/SIGTERM, polled by the loop once per period."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: dict[int, Any] = {}

    def __call__(self) -> bool:
        return self.requested

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True

    def __enter__(self) -> StopRequest:
        for sig in (signal.SIGINT, signal.SIGTERM):
            # outside the main thread (a launcher worker) no handler can be installed
            with contextlib.suppress(ValueError):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def summary_for(outcome: Outcome, cfg: DictConfig, wall_time_s: float) -> dict[str, Any]:
    quad = cfg.plant.quadrotor
    plant_max_thrust = rotor_set_max_thrust_N(quad.lift_constant, quad.rotor_speed_max_radps)
    return summarize(
        outcome.log,
        status=outcome.status,
        status_reason=outcome.status_reason,
        sim_time_s=outcome.sim_time_s,
        wall_time_s=wall_time_s,
        max_thrust_N=plant_max_thrust,
        settling_tolerance_m=float(cfg.scenario.settling_tolerance_m),
        lqr_gain=outcome.lqr_gain,
        cfg_hash=config_hash(cfg),
    )


#: libyaml's emitter when PyYAML has it (its wheels do): same text as OmegaConf.to_yaml, 6x faster.
_YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def resolved_yaml(cfg: DictConfig) -> str:
    """The resolved config as YAML (the text of ``OmegaConf.to_yaml(cfg, resolve=True)``)."""
    data = OmegaConf.to_container(cfg, resolve=True)
    return yaml.dump(data, Dumper=_YAML_DUMPER, sort_keys=False, allow_unicode=True)


def write_outputs(
    outcome: Outcome, summary: dict[str, Any], cfg: DictConfig, out_dir: Path
) -> None:
    """log.mcap, figures/ and summary.json (last, so a summary means the run dir is complete)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if cfg.logging.mcap:
        from slcli.io.mcap_log import write_run_mcap

        write_run_mcap(
            out_dir / "log.mcap",
            outcome.log,
            config_yaml=resolved_yaml(cfg),
            run_metadata={
                k: str(summary[k]) for k in ("status", "status_reason", "scenario", "config_hash")
            },
            scene_rate_hz=float(cfg.logging.scene_rate_hz),
        )
    if cfg.logging.figures:
        from slcli.plots import plot_run
        from slcli.plots_terrain import plot_terrain_figures

        plot_run(outcome.log, out_dir / "figures")
        plot_terrain_figures(outcome.log, out_dir / "figures")  # terrain runs only
    write_json_atomic(out_dir / "summary.json", summary)


TABLE_KEYS = (
    ("status", "status"),
    ("sim_time_s", "sim time [s]"),
    ("realtime_factor", "real-time factor"),
    ("pos_err_rms_m", "pos err RMS [m]"),
    ("pos_err_final_m", "pos err final [m]"),
    ("att_err_final_deg", "att err final [deg]"),
    ("settling_time_s", "settling time [s]"),
    ("separation_min_m", "min separation [m]"),
    ("separation_violation_max_pct", "max separation violation [%]"),
    ("cable_tension_min_N", "min tension [N]"),
    ("thrust_ratio_max", "max thrust ratio"),
    ("qp_failures", "QP failures"),
    ("qp_solve_time_median_us", "QP median [us]"),
)


def format_table(summary: dict[str, Any]) -> str:
    width = max(len(label) for _, label in TABLE_KEYS)
    lines = [f"scenario {summary['scenario']}: {summary['status_reason'] or 'completed'}"]
    for key, label in TABLE_KEYS:
        value = summary[key]
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        lines.append(f"  {label:<{width}}  {shown}")
    return "\n".join(lines)


FINISHED_STATUSES = ("ok", "diverged", "infeasible")


def finished_summary(cfg: DictConfig, out_dir: Path) -> dict[str, Any] | None:
    """The summary of an earlier finished run of this same config in ``out_dir``, if any."""
    path = out_dir / "summary.json"
    if not path.exists():
        return None
    try:
        summary = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    same = summary.get("config_hash") == config_hash(cfg)
    return summary if same and summary.get("status") in FINISHED_STATUSES else None


def run_config(cfg: DictConfig, out_dir: Path) -> int:
    """Run one composed config into ``out_dir``; returns the process exit code.

    With ``resume=true`` a run whose summary.json exists with the same config_hash is not rerun.
    """
    if cfg.resume:
        previous = finished_summary(cfg, out_dir)
        if previous is not None:
            print(f"slcli: resume: {out_dir} already done ({previous['status']}), skipped")
            return EXIT_CODES[previous["status"]]
    try:
        system = assemble(cfg)
    except ConfigError as error:
        write_json_atomic(
            out_dir / "summary.json", {"status": "invalid", "status_reason": str(error)}
        )
        return fail(str(error), EXIT_CONFIG)
    with StopRequest() as stop:
        start = time.perf_counter()
        outcome = simulate(system, should_stop=stop)
        wall = time.perf_counter() - start
        summary = summary_for(outcome, cfg, wall)
        write_outputs(outcome, summary, cfg, out_dir)
    if cfg.logging.table:
        print(format_table(summary))
        print(f"  outputs in {out_dir}")
    return EXIT_CODES[outcome.status]
