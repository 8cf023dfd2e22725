"""Every fault ends cleanly: signals in every phase, outputs that cannot be written,
a state that becomes NaN, a user's config tree, a poisoned or crashing sweep job, two runs into
one dir. Real subprocesses, real signals, a real full disk (tmpfs) when root; the signal tests
wait for a marker of the phase (the progress bar, a ``.part`` file, a job's summary) and pause
the process there (SIGSTOP) until it is signalled, never a sleep; a phase too short to catch from
outside (writing the log) is held by the run itself, which stops there.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

from slcli.app.hydra_app import prevalidate
from slcli.outputs.mcap import read_topic_messages
from slcli.processes import second_core_available

if TYPE_CHECKING:
    from tests.conftest import BackgroundRun

QUIET = ("logging.figures=false", "logging.table=false")
#: A long run (~4 s of loop on a quiet machine); the tests pause it (SIGSTOP) once it shows the
#: phase they signal it in, so it cannot finish first however fast the machine.
ENDLESS = ("scenario=hover", "allocation=slsqp", "scenario.duration_s=600")


def _assert_clean_exit(process: BackgroundRun, out: Path) -> None:
    assert process.popen.returncode == 130, process.stderr
    assert "Traceback" not in process.stderr, process.stderr
    assert not list(out.rglob("*.part")), list(out.rglob("*.part"))


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signal_in_the_loop_writes_the_part_that_ran(
    background: Any, tmp_path: Path, signum: int
) -> None:
    out = tmp_path / "run"
    process = background("run", *ENDLESS, *QUIET, f"hydra.run.dir={out}")
    process.pause_when_looping()
    if signum == signal.SIGINT:  # meanwhile, a second run into the same dir is refused
        second = subprocess.run(
            [sys.executable, "-m", "slcli", "run", "scenario=hover", f"hydra.run.dir={out}"],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        assert second.returncode == 2, second.stderr
        assert second.stderr.strip().splitlines() == [
            f"slcli: error: {out} is in use by another slcli run "
            f"(pid {process.popen.pid}); give this run its own hydra.run.dir"
        ]
    process.signal_and_wait(signum)
    _assert_clean_exit(process, out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and 0 < summary["sim_time_s"] < 600
    load = read_topic_messages(out / "log.mcap", "/load")
    assert load[-1][0] == pytest.approx(summary["sim_time_s"] * 1e9, abs=1e6)
    assert (out / ".hydra" / "config.yaml").exists() and "allocation" in (
        out / ".hydra" / "config.yaml"
    ).read_text()
    assert not (out / "hydra_app.log").exists()


def test_signal_at_start_up_exits_130_without_traceback(background: Any, tmp_path: Path) -> None:
    """The run stops itself as ``run`` starts (before the config is composed) and is signalled
    there: the signal lands before the loop."""
    out = tmp_path / "run"
    process = background(
        "run", *ENDLESS, f"hydra.run.dir={out}", stop_in="slcli.app.hydra_app:run_command"
    )
    process.pause_when(process.stopped, "the start of run")
    process.signal_and_wait(signal.SIGTERM)
    _assert_clean_exit(process, out)
    assert len(process.stderr.strip().splitlines()) <= 1, process.stderr
    assert not (out / "summary.json").exists()


def test_signal_while_writing_drops_the_file_being_written(background: Any, tmp_path: Path) -> None:
    """The run stops itself as its log.mcap is written (.part open) and is signalled there."""
    out = tmp_path / "run"
    process = background(
        "run", "scenario=hover", "scenario.duration_s=2", *QUIET, f"hydra.run.dir={out}",
        stop_in="slcli.outputs.mcap.container:write_mcap",
    )  # fmt: skip
    process.pause_when(process.stopped, "the log's write")
    assert list(out.glob(".log.mcap.*.part"))
    process.signal_and_wait(signal.SIGINT)
    _assert_clean_exit(process, out)
    # a signal held back until the write ended would leave the finished log under its name
    assert not (out / "log.mcap").exists() and not (out / "summary.json").exists()


def test_signal_while_the_figure_helpers_draw_drops_their_files(
    background: Any, tmp_path: Path
) -> None:
    """A single run's figures are drawn by forked helpers: a signal to the run while
    they write stops them too, and nothing half-written or a summary is left."""
    out = tmp_path / "run"
    process = background(
        "run", "scenario=hover", "scenario.duration_s=120", "logging.mcap=false",
        "sim.progress=false", "logging.table=false", f"hydra.run.dir={out}",
    )  # fmt: skip
    process.pause_when(lambda: bool(list(out.glob("figures/.*.part"))), "a figure's .part")
    (helper,) = _children(process.popen.pid)
    os.killpg(helper, signal.SIGSTOP)  # both drawers held mid-write: they cannot finish first
    assert list(out.glob("figures/.*.part"))
    process.signal_and_wait(signal.SIGTERM)
    _assert_clean_exit(process, out)
    assert not (out / "summary.json").exists()
    with pytest.raises(ProcessLookupError):
        os.kill(helper, 0)


def test_ctrl_c_on_a_sweep_stops_workers_and_keeps_the_table(
    background: Any, tmp_path: Path
) -> None:
    sweep = tmp_path / "sweep"
    process = background(
        "run", "-m", *ENDLESS[:2], "scenario.duration_s=0.2,600", *QUIET,
        f"hydra.sweep.dir={sweep}",
    )  # fmt: skip
    process.pause_when(
        lambda: (sweep / "0" / "summary.json").exists() and (sweep / "1" / ".hydra").exists(),
        "job 0 done and job 1 started",
    )  # the launcher is paused; its worker runs on (job 1 takes seconds of loop)
    workers = _children(process.popen.pid)
    process.signal_and_wait(signal.SIGINT)
    assert process.popen.returncode == 130, process.stderr
    assert "Traceback" not in process.stderr
    with open(sweep / "sweep_summary.csv", newline="") as handle:
        rows = {row["job"]: row for row in csv.DictReader(handle)}
    assert rows["0"]["status"] == "ok" and rows["1"]["status"] == "interrupted"
    for pid in workers:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def _children(pid: int) -> list[int]:
    """The worker processes of ``pid`` (its resource trackers left out: they end after it)."""
    text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    pids = [int(p) for p in text.split()]
    return [p for p in pids if b"resource_tracker" not in Path(f"/proc/{p}/cmdline").read_bytes()]


# ---------------------------------------------------------------------------------------------
# Outputs that cannot be written: exit 4, one line with the path and the OS error
# ---------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _tmpfs(path: Path, options: str) -> Iterator[bool]:
    """A real tmpfs at ``path`` (root only); yields whether it is mounted."""
    path.mkdir()
    mounted = os.geteuid() == 0 and (
        subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)]).returncode == 0
    )
    try:
        yield mounted
    finally:
        if mounted:
            subprocess.run(["umount", str(path)], check=True)


def test_disk_full_exits_4_and_keeps_the_real_status(slcli: Any, tmp_path: Path) -> None:
    small = tmp_path / "small"
    with _tmpfs(small, "size=64k") as mounted:
        if not mounted:  # not root: fill the disk by a writer that fails as a full disk does
            pytest.fail("needs root for a tmpfs (CI runs as root)")
        out = small / "run"
        result = slcli(
            "run", "scenario=hover", "scenario.duration_s=2", *QUIET, f"hydra.run.dir={out}"
        )
        assert result.returncode == 4, result.stderr
        assert result.stderr.strip().splitlines() == [
            f"slcli: error: cannot write {out / 'log.mcap'}: No space left on device"
        ]
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "ok" and "No space left" in summary["output_error"]
        assert not list(out.rglob("*.part"))


def test_read_only_dir_and_bad_path_exit_4(slcli: Any, tmp_path: Path) -> None:
    bad = slcli("run", "scenario=hover", "hydra.run.dir=/proc/slcli/run")
    assert bad.returncode == 4, bad.stderr
    lines = bad.stderr.strip().splitlines()  # the path is the folder that could not be made
    assert len(lines) == 1 and lines[0].startswith("slcli: error: cannot write /proc/slcli")
    assert lines[0].endswith(": No such file or directory"), lines
    frozen = tmp_path / "frozen"
    with _tmpfs(frozen, "ro,size=64k") as mounted:
        assert mounted, "needs root for a tmpfs (CI runs as root)"
        result = slcli("run", "scenario=hover", f"hydra.run.dir={frozen / 'run'}")
        assert result.returncode == 4, result.stderr
        assert result.stderr.strip().splitlines() == [
            f"slcli: error: cannot write {frozen / 'run'}: Read-only file system"
        ]


# ---------------------------------------------------------------------------------------------
# A state that becomes NaN: diverged, exit 1, summary.json with nulls
# ---------------------------------------------------------------------------------------------


def test_non_finite_state_is_diverged_with_null_metrics(slcli: Any, tmp_path: Path) -> None:
    """Quadrotors of 1e-9 kg m^2 blow the RK4 step up; the limits are opened so that only the
    non-finite check can stop the run."""
    out = tmp_path / "nan"
    result = slcli(
        "run", "scenario=hover", "scenario.duration_s=1",
        "plant.quadrotor.inertia_kgm2=[1e-9,1e-9,1e-9]", "sim.max_quad_tilt_deg=180",
        "sim.max_load_tilt_deg=180", "sim.max_cable_stretch_m=1e300",
        "sim.max_position_error_m=1e300", "sim.ground_height_m=-1e300",
        "sim.infeasible_after_s=1e300", *QUIET, f"hydra.run.dir={out}",
    )  # fmt: skip
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "diverged"
    assert summary["status_reason"].startswith("non-finite state")
    assert all(v is None or not isinstance(v, float) or math.isfinite(v) for v in summary.values())
    read_topic_messages(out / "log.mcap", "/load")  # a valid, finished log (CRCs checked)


# ---------------------------------------------------------------------------------------------
# --config-dir / -cd: a user's tree before the built-in one
# ---------------------------------------------------------------------------------------------


def _user_tree(root: Path) -> Path:
    scenario = root / "scenario"
    scenario.mkdir(parents=True)
    (scenario / "mine.yaml").write_text(
        "defaults:\n  - hover\n  - _self_\nname: mine\nduration_s: 0.5\n"
    )
    (scenario / "nominal.yaml").write_text(  # replaces the built-in nominal
        "defaults:\n  - hover\n  - _self_\nname: nominal\nduration_s: 0.3\n"
    )
    (scenario / "broken.yaml").write_text("name: [unclosed\n")
    (scenario / "negative.yaml").write_text("defaults:\n  - hover\n  - _self_\nduration_s: -1\n")
    return root


def test_config_dir_adds_and_overrides_scenarios(slcli: Any, tmp_path: Path) -> None:
    tree = _user_tree(tmp_path / "conf")
    for flag, scenario, duration in (("-cd", "mine", 0.5), ("--config-dir", "nominal", 0.3)):
        out = tmp_path / scenario
        result = slcli(
            "run", flag, str(tree), f"scenario={scenario}", *QUIET, f"hydra.run.dir={out}"
        )
        assert result.returncode == 0, result.stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["scenario"] == scenario and summary["sim_time_s"] == pytest.approx(duration)
    broken = slcli("run", "-cd", str(tree), "scenario=broken")
    assert broken.returncode == 2 and len(broken.stderr.strip().splitlines()) == 1, broken.stderr


def test_config_dir_is_read_by_the_validation(tmp_path: Path) -> None:
    tree = _user_tree(tmp_path / "conf")
    assert prevalidate(["scenario=mine"], tree) is None
    message = prevalidate(["scenario=negative"], tree)
    assert message == "scenario.duration_s=-1.0: must be > 0"
    assert "mine" in (prevalidate(["scenario=mine"]) or "")  # unknown without the tree


# ---------------------------------------------------------------------------------------------
# A sweep survives a job it cannot compose and a job whose process dies
# ---------------------------------------------------------------------------------------------


def test_sweep_value_that_cannot_be_composed_gets_its_row(hover_sweep: Any) -> None:
    result, table, sweep = hover_sweep("plant.load.mass_kg=0.4,abc")
    rows = {r["plant.load.mass_kg"]: r for r in table}
    assert rows["0.4"]["status"] == "ok"
    assert rows["abc"]["status"] == "invalid" and "mass_kg" in rows["abc"]["status_reason"]
    text = (sweep / "sweep_summary.csv").read_text()
    header = text.splitlines()[0].split(",")
    ok_row = next(csv.reader(text.splitlines()[1:]))
    assert ok_row[header.index("qp_solves")].isdigit()  # an integer column stays integer
    assert "leaked semaphore" not in result.stderr


CRASHING_APP = textwrap.dedent(
    """
    import os, sys
    import hydra
    from omegaconf import OmegaConf
    @hydra.main(config_path=None, version_base="1.3")
    def job(cfg):
        if cfg.x == 2:
            os.abort()  # a real crash of the job's process (SIGABRT), as heap corruption gives
        from hydra.core.hydra_config import HydraConfig
        out = HydraConfig.get().runtime.output_dir
        open(os.path.join(out, "summary.json"), "w").write('{"status": "ok"}')
    sys.argv = [sys.argv[0], "-m", "+x=1,2,3", "hydra/launcher=joblib",
                "hydra.launcher._target_=hydra_plugins.slcli_plugins.launcher.IsolatingJoblibLauncher",
                "hydra.sweep.dir=" + sys.argv[1]]
    job()
    """
)


def test_a_job_whose_process_dies_is_marked_crashed(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep"
    result = subprocess.run(
        [sys.executable, "-c", CRASHING_APP, str(sweep)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    statuses = [
        json.loads((sweep / str(k) / "summary.json").read_text())["status"] for k in range(3)
    ]
    assert statuses == ["ok", "crashed", "ok"]
    lines = sorted(line for line in result.stdout.splitlines() if line.startswith("job "))
    assert lines[0] == "job 0 x=1: ok" and lines[2] == "job 2 x=3: ok", result.stdout
    assert lines[1].startswith("job 1 x=2: crashed (the job's process died: "), result.stdout


FORKED_APP = textwrap.dedent(
    """
    import json, os, sys, types
    import hydra
    from hydra.core.hydra_config import HydraConfig
    sys.modules["state_of_the_sweep_process"] = types.ModuleType("state_of_the_sweep_process")
    @hydra.main(config_path=None, version_base="1.3")
    def job(cfg):
        out = HydraConfig.get().runtime.output_dir
        seen = {"pid": os.getpid(), "parent": os.getppid(),
                "inherited": "state_of_the_sweep_process" in sys.modules}
        open(os.path.join(out, "summary.json"), "w").write(json.dumps({"status": "ok", **seen}))
    sys.argv = [sys.argv[0], "-m", "+x=1,2,3,4", "hydra/launcher=joblib",
                "hydra.launcher._target_=hydra_plugins.slcli_plugins.launcher.IsolatingJoblibLauncher",
                "hydra.sweep.dir=" + sys.argv[1]]
    print(os.getpid())
    job()
    """
)


@pytest.mark.skipif(not second_core_available(), reason="forked workers: Linux, 2 cores")
def test_a_sweeps_workers_are_forked_from_the_sweep_process(tmp_path: Path) -> None:
    """Every job runs in a child of the sweep's process that did not start anew: it holds what
    the parent had imported (a loky worker, a new interpreter, would not)."""
    sweep = tmp_path / "sweep"
    result = subprocess.run(
        [sys.executable, "-c", FORKED_APP, str(sweep)], capture_output=True, text=True,
        timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    sweep_pid = int(result.stdout.split()[0])
    seen = [json.loads((sweep / str(k) / "summary.json").read_text()) for k in range(4)]
    assert {s["parent"] for s in seen} == {sweep_pid}
    assert all(s["inherited"] for s in seen)
    assert sweep_pid not in {s["pid"] for s in seen}


def test_non_finite_metrics_are_null_and_an_ok_run_diverged(make_runlog: Any) -> None:
    import numpy as np

    from slcli.outputs.metrics import summarize

    log = make_runlog()
    log.position_error_m[-1, 0] = np.nan
    log.cable_force_on_load_N[-1, 0, 2] = np.inf
    summary = summarize(
        log, status="ok", status_reason="", sim_time_s=2.0, wall_time_s=1.0, max_thrust_N=11.9,
        settling_tolerance_m=0.05, lqr_gain=np.zeros((6, 12)), cfg_hash="x",
    )  # fmt: skip
    assert summary["status"] == "diverged"
    assert summary["status_reason"].startswith("non-finite pos_err_rms_m, pos_err_max_m")
    assert summary["pos_err_max_m"] is None and summary["cable_force_final_N"][0][2] is None
    json.dumps(summary, allow_nan=False)  # what summary.json needs


def test_a_second_degradation_of_a_rotor_takes_its_share_of_what_is_left(compose) -> None:
    """0.5, then 0.9 of the same rotor leaves 0.45 of its lift (not 0.9: no repair)."""
    from slcli.config.faults import fault_plan

    cfg = compose(
        "scenario=hover", "fault=motor_degradation", "fault.quad=1", "fault.rotor=2",
        "fault.efficiency=0.5", "fault.time_s=1",
        "fault.more=[{kind:motor_degradation,quad:1,rotor:2,efficiency:0.9,time_s:2},"
        "{kind:motor_degradation,quad:0,rotor:2,efficiency:0.8,time_s:3}]",
    )  # fmt: skip
    plan = fault_plan(cfg, 3, 0.468)
    assert plan is not None
    assert [e.efficiency for e in plan.events] == pytest.approx([0.5, 0.45, 0.8])
