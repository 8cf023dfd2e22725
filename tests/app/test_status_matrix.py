"""Every way a run can end, with its exit code, its summary and its log.

The rows run ``slcli run`` in-process through the console entry point (``slcli.app.cli.main``:
the same Hydra app, validation and exit-code mapping as the installed command, without a fresh
interpreter per row); the signal rows need a real process to signal. Each row checks the exit
code, summary.json's status and reason (with the time it states) and that log.mcap is complete
up to that time, with the same status in its metadata.
"""

from __future__ import annotations

import json
import math
import re
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from slcli.app.cli import main
from slcli.outputs.mcap import read_topic_messages
from tests.conftest import pause_each_when

QUIET = ["sim.progress=false", "logging.figures=false", "logging.table=false"]
HOVER = ["scenario=hover"]
#: A filtered step disturbance (eq. 38) on the hover, from t = 0.2 s.
STEP = [
    "scenario.disturbance._target_=slcli.scenario.disturbance.FilteredStep",
    "+scenario.disturbance.start_time_s=0.2",
]

#: (name, overrides, exit code, status, reason fragment)
ROWS = [
    ("ok", [*HOVER, "scenario.duration_s=0.5"], 0, "ok", ""),
    (
        "quadrotor_tilt",  # at hover the quadrotors lean a little against the splayed cables
        [*HOVER, "scenario.duration_s=1", "sim.max_quad_tilt_deg=1"],
        1, "diverged", "quadrotor tilt beyond limit (quadrotor",
    ),
    (
        "load_tilt",  # the §5.1 maneuver rolls the load 10 degrees: past a 4-degree limit
        ["scenario=nominal", "scenario.duration_s=20", "sim.max_load_tilt_deg=4"],
        1, "diverged", "load tilt beyond limit (load)",
    ),
    (
        "cable_overstretch",  # the hover stretches the cables by 1-2 cm
        [*HOVER, "scenario.duration_s=1", "sim.max_cable_stretch_m=0.005"],
        1, "diverged", "cable stretch beyond limit (quadrotor",
    ),
    (
        "below_ground",  # 30 N down on a 0.4-kg load 0.1 m above the "ground"
        [*HOVER, "scenario.duration_s=3", "sim.ground_height_m=0.9", *STEP,
         "+scenario.disturbance.force_N=[0,0,-30]"],
        1, "diverged", "body below the ground (load)",
    ),
    (
        "non_finite",  # 1e308 N / 0.4 kg overflows to inf in the first step it acts
        [*HOVER, "scenario.duration_s=1", *STEP, "+scenario.disturbance.force_N=[0,0,1e308]"],
        1, "diverged", "non-finite state (load)",
    ),
    (
        "position_error",  # the §5.3 speed-up: the load lags 0.1 m at t = 2.7 s
        ["scenario=constant_velocity_disturbance", "scenario.duration_s=6",
         "sim.max_position_error_m=0.1"],
        1, "diverged", "position error 0.1",
    ),
    (
        "infeasible",  # the rear cable must carry half the weight, 1.96 N, over a 1.5-N limit
        [*HOVER, "scenario.duration_s=3", "allocation.max_force_N=1.5",
         "sim.infeasible_after_s=0.2", "allocation.initial_starts=1"],
        1, "infeasible", "allocation failed or relaxed its constraints continuously since",
    ),
    (
        "infeasible_relaxed",  # feasible until 3 N more push down from 0.2 s: the rear cable
        # then needs ~3.5 N over a 2.5-N limit and the elastic QP relaxes, period after period
        [*HOVER, "scenario.duration_s=2", "allocation.max_force_N=2.5",
         "sim.infeasible_after_s=0.2", *STEP, "+scenario.disturbance.force_N=[0,0,-3]"],
        1, "infeasible", "allocation failed or relaxed its constraints continuously since",
    ),
]  # fmt: skip


def stated_time(reason: str) -> float:
    found = re.search(r"at t=([0-9.]+) s", reason) or re.search(r"since t=([0-9.]+) s", reason)
    assert found is not None, reason
    return float(found.group(1))


def check_log(out: Path, summary: dict[str, Any]) -> None:
    """log.mcap is complete (CRCs, summary section), ends at the run's end and records its
    status; every sample before a non-finite end is finite."""
    load = read_topic_messages(out / "log.mcap", "/load")
    assert load[-1][0] == pytest.approx(summary["sim_time_s"] * 1e9, abs=1e6)
    assert len(read_topic_messages(out / "log.mcap", "/quadrotors")) == len(load)
    assert all(math.isfinite(m.position_z_m) for _, m in load[:-1])
    with open(out / "log.mcap", "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        run = next(r for r in reader.iter_metadata() if r.name == "run").metadata
    assert run["status"] == summary["status"]
    assert run["config_hash"] == summary["config_hash"]


@pytest.mark.parametrize(("name", "overrides", "code", "status", "reason"), ROWS)
def test_status_row(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    overrides: list[str],
    code: int,
    status: str,
    reason: str,
) -> None:
    out = tmp_path / name
    assert main(["run", *overrides, *QUIET, f"hydra.run.dir={out}"]) == code
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == status
    assert reason in summary["status_reason"], summary["status_reason"]
    if status == "ok":
        assert summary["status_reason"] == "" and summary["sim_time_s"] == 0.5
    else:
        end = stated_time(summary["status_reason"])
        if status == "diverged":  # the divergence is stated at the last simulated step
            assert end == pytest.approx(summary["sim_time_s"], abs=1e-3)
        else:  # failing since `end`, ended sim.infeasible_after_s later
            assert summary["sim_time_s"] == pytest.approx(end + 0.2, abs=1e-9)
            assert summary["qp_failures"] + summary["qp_relaxed"] >= 4  # 0.2 s of T_opt periods
            if name == "infeasible_relaxed":  # relaxed steps, never an outright failure
                assert summary["qp_failures"] == 0 and summary["qp_relaxed"] >= 4
    check_log(out, summary)
    assert "Traceback" not in capsys.readouterr().err


def test_internal_error_exits_3_with_its_reason_in_the_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A bug inside the run (injected: the simulation raises) exits 3, with the traceback on
    stderr for a report and the reason in summary.json."""
    import slcli.app.run

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("injected failure")

    monkeypatch.setattr(slcli.app.run, "simulate", broken)
    out = tmp_path / "internal"
    assert main(["run", *HOVER, "scenario.duration_s=0.5", *QUIET, f"hydra.run.dir={out}"]) == 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary == {"status": "error", "status_reason": "internal error: injected failure"}
    err = capsys.readouterr().err
    assert "Traceback" in err and "RuntimeError: injected failure" in err


def test_error_escaping_the_command_exits_3(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """An exception outside any run (injected into the run command itself) is still an internal
    error: exit 3, one ``slcli: error: internal error`` line after the traceback."""
    import slcli.app.hydra_app

    def broken(args: list[str]) -> int:
        raise RuntimeError("injected failure")

    monkeypatch.setattr(slcli.app.hydra_app, "run_command", broken)
    assert main(["run", "scenario=hover"]) == 3
    err = capsys.readouterr().err
    assert "Traceback" in err
    assert err.strip().splitlines()[-1] == "slcli: error: internal error: injected failure"


def test_an_exception_a_signal_caused_exits_130(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """SIGTERM inside OmegaConf's code surfaces as the AttributeError its cleanup raises (seen in
    ``slcli report``): the command ends interrupted, with no traceback; the same exception with
    no signal is an internal error."""
    import slcli.app.report

    def cleanup_fails(signalled: bool) -> Callable[[list[str]], int]:
        def command(args: list[str]) -> int:
            try:
                if signalled:
                    signal.raise_signal(signal.SIGTERM)
                    time.sleep(10)  # the handler raises first
            except KeyboardInterrupt:
                pass
            raise AttributeError("'NoneType' object has no attribute '_invalidate_flags_cache'")

        return command

    monkeypatch.setattr(slcli.app.report, "report_command", cleanup_fails(signalled=True))
    assert main(["report"]) == 130
    assert "Traceback" not in capsys.readouterr().err
    monkeypatch.setattr(slcli.app.report, "report_command", cleanup_fails(signalled=False))
    assert main(["report"]) == 3
    assert "Traceback" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("plant.load.mass_kg=-1", "plant.load.mass_kg"),
        ("scenario=nope", "scenario"),
        ("sim.dt_s=0.5", "sim.dt_s"),
        ("plant.team.cable_length_m=[3,3]", "plant.team.cable_length_m"),
        ("plant.quadrotor.rotor_speed_max_radps=300", "plant.quadrotor.rotor_speed_max_radps"),
        ("sim.allocation_period_s=0.0505", "sim.allocation_period_s"),
        ("plant.load.mas_kg=1", "mas_kg"),
    ],
)
def test_bad_configuration_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], override: str, key: str
) -> None:
    """Through the entry point in-process (the validator runs before Hydra starts): exit 2, one
    line on stderr naming the key, no run directory."""
    out = tmp_path / "bad"
    assert main(["run", override, f"hydra.run.dir={out}"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and lines[0].startswith("slcli: error: "), lines
    assert not out.exists()


def test_time_step_bound_by_hand(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The step bound by hand: the fastest mode of the report's team is the load pitching
    against the cables' damping, C_d sum(x_i^2) / I_yy = 10 x 0.48 / 0.0057 = 842.1 1/s (the motor
    lag is 100, the yaw 835.8), so |lambda dt| <= 2.5 allows 2.969 ms: 3 ms is rejected with
    that bound (T_opt a whole multiple of it, so only the bound can object), 2.95 ms runs."""
    too_coarse = ["sim.dt_s=0.003", "sim.allocation_period_s=0.03"]
    assert main(["run", *too_coarse, f"hydra.run.dir={tmp_path / 'coarse'}"]) == 2
    assert "sim.dt_s=0.003: must be <= 0.002969 s" in capsys.readouterr().err
    out = tmp_path / "fine"
    overrides = [*HOVER, "scenario.duration_s=0.295", "sim.dt_s=0.00295",
                 "sim.allocation_period_s=0.0295", *QUIET, "logging.mcap=false"]  # fmt: skip
    assert main(["run", *overrides, f"hydra.run.dir={out}"]) == 0


# ---------------------------------------------------------------------------------------------
# Interrupted: a real process, signalled mid-loop
# ---------------------------------------------------------------------------------------------

#: 600 s with the SLSQP reference allocator: seconds of loop, and paused (SIGSTOP) once looping,
#: so the run is still looping when the signal lands however fast the machine.
LONG_RUN = ("scenario=nominal", "scenario.duration_s=600", "allocation=slsqp")


def test_sigint_and_sigterm_finish_the_log_and_summary(background: Any, tmp_path: Path) -> None:
    """Both runs side by side, one signalled with SIGINT and one with SIGTERM once looping: each
    exits 130 with status interrupted, the time it stopped in its reason and a complete log up
    to it."""
    runs = {
        sig: background(
            "run", *LONG_RUN, "logging.figures=false", f"hydra.run.dir={tmp_path / sig}"
        )
        for sig in ("SIGINT", "SIGTERM")
    }
    pause_each_when([(run, run.looping) for run in runs.values()], "progress bar")
    for sig, run in runs.items():
        run.signal_and_wait(signal.Signals[sig])
        assert run.popen.returncode == 130, (sig, run.popen.returncode, run.stderr[-2000:])
        out = tmp_path / sig
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "interrupted"
        assert 0 < summary["sim_time_s"] < 600
        assert stated_time(summary["status_reason"]) == pytest.approx(summary["sim_time_s"])
        check_log(out, summary)
