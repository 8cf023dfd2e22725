"""End-to-end behaviour of the ``slcli`` command: real subprocesses, real files read back."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import pytest
import yaml

from slcli.app.sweep_callback import stop_idle_workers
from slcli.outputs.mcap import read_topic_messages
from tests.images import assert_drawn_png

SUMMARY_KEYS = [
    "status",
    "status_reason",
    "scenario",
    "n_quadrotors",
    "sim_time_s",
    "wall_time_s",
    "realtime_factor",
    "pos_err_rms_m",
    "pos_err_max_m",
    "pos_err_final_m",
    "att_err_rms_deg",
    "att_err_max_deg",
    "att_err_final_deg",
    "settling_time_s",
    "settled",
    "separation_min_m",
    "separation_violation_max_pct",
    "cable_tension_min_N",
    "cable_tension_max_N",
    "cable_slack_time_s",
    "thrust_max_N",
    "thrust_ratio_max",
    "qp_solves",
    "qp_failures",
    "qp_solve_time_median_us",
    "cable_force_final_N",
    "lqr_gain",
    "config_hash",
]


def _finite_tree(value: object) -> bool:
    if isinstance(value, list):
        return all(_finite_tree(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


# One scenario through the CLI as a process with every output; the others run in-process in
# tests/app/test_shipped_configs.py and test_status_matrix.py (a subprocess costs ~7 s here).
@pytest.mark.parametrize(("scenario", "duration_s"), [("offset_attachment", 3.0)])
def test_run_each_scenario_writes_complete_outputs(
    slcli: Any, tmp_path: Path, scenario: str, duration_s: float
) -> None:
    out = tmp_path / scenario
    result = slcli(
        "run", f"scenario={scenario}", f"scenario.duration_s={duration_s}", f"hydra.run.dir={out}"
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert set(SUMMARY_KEYS) <= set(summary)
    assert all(_finite_tree(summary[k]) for k in SUMMARY_KEYS)
    assert summary["status"] == "ok" and summary["scenario"] == scenario
    assert summary["sim_time_s"] == pytest.approx(duration_s)
    assert len(summary["cable_force_final_N"]) == 3
    assert len(summary["lqr_gain"]) == 6 and len(summary["lqr_gain"][0]) == 12
    for name in ("states", "errors", "forces_separation", "trajectory_3d"):
        png = out / "figures" / f"{name}.png"
        assert_drawn_png(png)
    assert (out / ".hydra" / "config.yaml").exists()
    assert "pos err RMS" in result.stdout  # the terminal summary table


@pytest.mark.parametrize("rate_hz", [50, 60])  # 60 Hz: 16.7 steps a sample (rc 134 before)
def test_mcap_log_has_expected_channels_counts_and_config(
    slcli: Any, tmp_path: Path, rate_hz: int
) -> None:
    out = tmp_path / "run"
    result = slcli(
        "run", "scenario=nominal", "scenario.duration_s=2", "logging.figures=false",
        f"logging.rate_hz={rate_hz}", f"hydra.run.dir={out}",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    load = read_topic_messages(out / "log.mcap", "/load")
    assert len(load) == 2 * rate_hz + 1  # duration x log rate, both ends included
    times = [t for t, _ in load]
    assert all(b > a for a, b in zip(times, times[1:], strict=False))
    quads = read_topic_messages(out / "log.mcap", "/quadrotors")
    assert len(quads) == len(load) and len(quads[0][1].quadrotors) == 3
    allocation = read_topic_messages(out / "log.mcap", "/allocation")
    assert len(allocation) == 40  # one per T_opt = 0.05 s
    final_position = load[-1][1]
    summary = json.loads((out / "summary.json").read_text())
    error = math.dist(
        (final_position.position_x_m, final_position.position_y_m, final_position.position_z_m),
        (
            final_position.desired_position_x_m,
            final_position.desired_position_y_m,
            final_position.desired_position_z_m,
        ),
    )
    assert error == pytest.approx(summary["pos_err_final_m"], rel=1e-9, abs=1e-12)


def test_unknown_scenario_lists_valid_names(slcli: Any) -> None:
    result = slcli("run", "scenario=nope")
    assert result.returncode == 2
    assert "nominal" in result.stderr and "offset_attachment" in result.stderr


def test_multirun_writes_sweep_summary_with_swept_columns(hover_sweep: Any) -> None:
    """The swept values first, then the job, its status and the headline metrics, the other
    overrides and metrics after; cells without a value are empty in both tables."""
    _, rows, sweep_dir = hover_sweep("allocation.safety_distance_m=1.3,1.45,1.6")
    assert len(rows) == 3
    assert sorted(float(r["allocation.safety_distance_m"]) for r in rows) == [1.3, 1.45, 1.6]
    assert all(r["status"] == "ok" for r in rows)
    for row in rows:  # the hover spreads the quadrotors exactly to d_s
        assert float(row["separation_min_m"]) == pytest.approx(
            float(row["allocation.safety_distance_m"]), abs=2e-3
        )
    columns = list(rows[0])
    assert columns[:5] == [
        "allocation.safety_distance_m",
        "job",
        "status",
        "status_reason",
        "pos_err_rms_m",
    ]
    assert (
        columns.index("settled")
        < columns.index("scenario.duration_s")
        < columns.index("agl_err_max_m")
    )
    assert all(row["fault_time_s"] == "" and row["settled"] == "True" for row in rows)
    markdown = (sweep_dir / "sweep_summary.md").read_text()
    header, _, *body = markdown.splitlines()
    assert header.startswith("| allocation.safety_distance_m | job | status | status_reason |")
    assert len(body) == 3 and "None" not in markdown and "nan" not in markdown.lower()
    names = [cell.strip() for cell in header.strip("|").split("|")]
    for line in body:
        cells = dict(zip(names, (cell.strip() for cell in line.strip("|").split("|")), strict=True))
        assert cells["fault_time_s"] == "" and cells["settled"] == "True"


def test_each_sweep_job_keeps_hydras_files(hover_sweep: Any) -> None:
    """Each job's .hydra/ holds what Hydra's output_subdir would: the task config, the job's own
    hydra node (its number, run dir and overrides) and its overrides."""
    _, _, sweep_dir = hover_sweep("allocation.safety_distance_m=1.3,1.45")
    for num, value in ((0, 1.3), (1, 1.45)):
        files = sweep_dir / str(num) / ".hydra"
        hydra = yaml.safe_load((files / "hydra.yaml").read_text())["hydra"]
        overrides = yaml.safe_load((files / "overrides.yaml").read_text())
        config = yaml.safe_load((files / "config.yaml").read_text())
        assert hydra["job"]["num"] == num
        assert Path(hydra["runtime"]["output_dir"]) == (sweep_dir / str(num)).resolve()
        assert f"allocation.safety_distance_m={value}" in overrides
        assert hydra["overrides"]["task"] == overrides
        assert "hydra" not in config and config["allocation"]["safety_distance_m"] == value


def test_a_sweep_prints_one_line_per_job_and_one_progress_bar(hover_sweep: Any) -> None:
    """Each finished job is one line naming its swept values (not the overrides every job
    shares), its status and two metrics; no job's table, no joblib lines; one bar to 2/2."""
    result, rows, _ = hover_sweep("plant.load.mass_kg=0.4,-1")
    lines = result.stdout.splitlines()
    by_job = {row["job"]: row for row in rows}
    assert sorted(lines[:2]) == [
        "job 0 plant.load.mass_kg=0.4: ok, pos err RMS "
        f"{float(by_job['0']['pos_err_rms_m']):.3g} m, max separation violation 0 %",
        "job 1 plant.load.mass_kg=-1: invalid (plant.load.mass_kg=-1.0: must be > 0)",
    ], result.stdout
    assert len(lines) == 3 and lines[2].startswith("sweep: 2 jobs, 1 ok; table in ")
    assert "completed" not in result.stdout and "scenario.duration_s" not in result.stdout
    assert "Done" not in result.stderr and "Parallel" not in result.stderr
    assert "sweep: 100%" in result.stderr and "2/2" in result.stderr


def test_sweep_end_stops_the_idle_launcher_workers() -> None:
    """The sweep callback ends the joblib pool's idle workers at once (instead of leaving them to
    interpreter exit); without a live pool it does nothing."""
    from joblib import Parallel, delayed

    stop_idle_workers()  # no pool, or an earlier one already stopped: nothing happens
    pids = set(Parallel(n_jobs=2, backend="loky")(delayed(os.getpid)() for _ in range(4)))
    assert os.getpid() not in pids
    stop_idle_workers()
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)  # gone (killed and reaped), not merely idle


def test_version_is_the_installed_package_version(slcli: Any) -> None:
    from importlib.metadata import version

    result = slcli("--version")
    assert result.returncode == 0 and result.stdout == f"slcli {version('slcli')}\n"


def test_help_commands(slcli: Any) -> None:
    top = slcli("--help")
    assert top.returncode == 0 and "run" in top.stdout and "bench" in top.stdout
    assert "terrain_following" in top.stdout and "4 outputs could not be written" in top.stdout
    run_help = slcli("run", "--help")
    assert run_help.returncode == 0 and "scenario" in run_help.stdout
    for command in ("bench", "report", "feasibility", "render", "export"):  # their usage
        own = slcli(command, "--help")
        usage = f"{command} RUN_DIR [" if command in ("render", "export") else f"{command} ["
        assert own.returncode == 0 and usage in own.stdout, (command, own.stderr)
        bad = slcli(command, "--repeat=3")
        assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
            f"slcli: error: {command}: unknown option '--repeat=3'; it takes key=value "
            "arguments only"
        ], bad.stderr


@pytest.mark.slow
def test_report_writes_twelve_figures_and_both_columns(slcli: Any, tmp_path: Path) -> None:
    """The real report runs (without MCAP logs): Figures 2-13, every claim in the default and
    the report-faithful column, a note for every row that disagrees, the probes run."""
    result = slcli("report", f"out={tmp_path}", "logging.mcap=false", timeout=1800)
    assert result.returncode == 0, result.stderr
    for number in range(2, 14):
        png = tmp_path / f"fig{number:02d}.png"
        assert_drawn_png(png)
    text = (tmp_path / "report.md").read_text()
    assert "| default | agrees | faithful | agrees |" in text and "fig13.png" in text
    rows = [line for line in text.splitlines() if line.startswith("| §5")]
    assert len(rows) >= 20
    for row in rows:
        cells = [cell.strip() for cell in row.split("|")]
        assert cells[5] in ("yes", "**no**") and cells[7] in ("yes", "**no**"), row
        if "**no**" in (cells[5], cells[7]):
            note = cells[8].split("(#")[-1].rstrip(")")
            assert f'<a id="{note}"></a>' in text, row
    assert "probe: load_controller.design_model=physical" in text
    for column in ("default", "faithful"):
        summary = json.loads((tmp_path / column / "offset_attachment" / "summary.json").read_text())
        assert summary["status"] == "ok"


def test_a_report_of_short_runs_exits_0_with_the_unjudged_claims_marked(
    slcli: Any, tmp_path: Path
) -> None:
    """``slcli report scenario.duration_s=8``, a quick look: the runs end before the §5.1
    maneuver does, so every claim on them reads "not judged"; the static limits are measured."""
    result = slcli("report", f"out={tmp_path}", "scenario.duration_s=8", "logging.mcap=false")
    assert result.returncode == 0, result.stderr
    rows = [line for line in (tmp_path / "report.md").read_text().splitlines() if "| §5" in line]
    cells = {row.split("|")[2].strip(): [c.strip() for c in row.split("|")] for row in rows}
    compensated = cells["x error grows while accelerating, then is compensated"]
    assert compensated[5] == compensated[7] == "not judged"
    assert compensated[4] == "not judged: runs end at 8 s, the criterion needs 35 s"
    static = cells["attitude limited to ≈ 30° for φ or θ, ≈ 20° for both"]  # needs no run time
    assert static[4].startswith("static: roll ") and static[5] in ("yes", "**no**")


def test_report_rejects_a_bad_override_with_exit_2(slcli: Any, tmp_path: Path) -> None:
    result = slcli("report", f"out={tmp_path}", "load_controller.feedforward=eq16")
    assert result.returncode == 2
    assert "load_controller.feedforward=eq16: allowed: full, gravity" in result.stderr


def test_submitit_local_launcher_runs_a_sweep(
    slcli: Any, read_sweep_rows: Any, tmp_path: Path
) -> None:
    """The cluster launcher path (submitit), exercised with its local executor."""
    sweep_dir = tmp_path / "submitit"
    result = slcli(
        "run", "-m", "hydra/launcher=submitit_local", "scenario=hover", "scenario.duration_s=1",
        "logging.figures=false", "allocation.safety_distance_m=1.4,1.5",
        f"hydra.sweep.dir={sweep_dir}",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    rows = read_sweep_rows(sweep_dir)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert sorted(float(r["separation_min_m"]) for r in rows) == pytest.approx([1.4, 1.5], abs=2e-3)
