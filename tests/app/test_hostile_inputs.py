"""Hostile input to the newer features (studies, uncertainty, wind, faults, DEMs, tuning, sweeps)
and the side commands, run through the real command as a user would (a subprocess each).

One test per class of failure, each a table of rows: the command line, the exit code it must
give and the words its one ``slcli: error:`` line must contain. ``{tmp}`` in an argument is the
test's own folder, ``{assets}`` the session's shared files (broken GeoTIFFs, a read-only folder,
a config tree with a wrongly typed value). Every row is cheap: rejected before any simulation, or
a study of 2 samples of a 0.5-s hover.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin
from rasterio.windows import Window

from tests.conftest import BackgroundRun

Run = Callable[..., subprocess.CompletedProcess[str]]

#: A study that is cheap to run: 2 samples of a 0.5-s hover in still air.
STUDY = (
    "run", "+study=monte_carlo", "scenario=hover", "scenario.duration_s=0.5", "wind=none",
    "study.samples=2", "study.workers=1", "hydra.run.dir={tmp}/study",
)  # fmt: skip
HOVER = ("run", "scenario=hover", "scenario.duration_s=0.5", "hydra.run.dir={tmp}/run")
DEM = ("run", "scenario=terrain_following_real", "scenario.duration_s=1", "hydra.run.dir={tmp}/r")
TUNE = ("run", "+sweep=tune_lqr", "hydra.sweep.dir={tmp}/tune")


@dataclass(frozen=True)
class Row:
    """A hostile command line, the exit code it must give, the words of its error line."""

    args: tuple[str, ...]
    code: int
    says: tuple[str, ...] = ()


def row(args: tuple[str, ...], *extra: str, code: int = 2, says: tuple[str, ...] = ()) -> Row:
    return Row((*args, *extra), code, says)


@pytest.fixture(scope="session")
def assets(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Broken and hostile files the rows name as ``{assets}/...``."""
    folder = tmp_path_factory.mktemp("hostile")
    transform = from_origin(-84.3, 36.6, 1 / 1200, 1 / 1200)
    profile = dict(driver="GTiff", count=1, dtype="float32", crs="EPSG:4326", nodata=-9999.0)
    whole = folder / "whole.tif"
    with rasterio.open(whole, "w", width=64, height=64, transform=transform, **profile) as sink:
        sink.write(np.random.default_rng(0).normal(900, 5, (64, 64)).astype(np.float32), 1)
    data = whole.read_bytes()
    (folder / "truncated.tif").write_bytes(data[: len(data) // 2])
    with rasterio.open(
        folder / "one_cell.tif", "w", width=1, height=1, transform=transform, **profile
    ) as sink:
        sink.write(np.full((1, 1), 900.0, dtype=np.float32), 1)
    # 20 000 x 20 000 cells of 1 cm, sparse (nothing written): the window of a 5-s flight plus
    # the 100-m margin would be the whole raster, 1.6 GB of float32
    with rasterio.open(
        folder / "centimetre.tif", "w", width=20_000, height=20_000, crs="EPSG:32616",
        transform=from_origin(760_000, 4_050_000, 0.01, 0.01), tiled=True, blockxsize=256,
        blockysize=256, sparse_ok=True, driver="GTiff", count=1, dtype="float32", nodata=None,
    ) as sink:  # fmt: skip
        sink.write(np.full((256, 256), 900.0, dtype=np.float32), 1, window=Window(0, 0, 256, 256))
    read_only = folder / "read_only"  # root writes into any folder: it gets a read-only one
    if os.geteuid() == 0:
        read_only.symlink_to("/sys/fs")
    else:
        read_only.mkdir()
        read_only.chmod(stat.S_IRUSR | stat.S_IXUSR)
    (folder / "a_file").write_text("not a folder\n")
    typed = folder / "conf" / "plant"
    typed.mkdir(parents=True)
    report = (Path(__file__).parents[2] / "conf" / "plant" / "report.yaml").read_text()
    (typed / "typo.yaml").write_text(report.replace("  mass_kg: 0.4\n", "  mass_kg: abc\n"))
    return folder


def run_row(slcli: Run, case: Row, tmp: Path, assets: Path) -> subprocess.CompletedProcess[str]:
    args = [a.format(tmp=tmp, assets=assets) for a in case.args]
    done = slcli(*args, timeout=240)
    assert done.returncode == case.code, (args, done.returncode, done.stderr[-3000:])
    return done


def assert_error_line(done: subprocess.CompletedProcess[str], says: tuple[str, ...]) -> str:
    """The process ended with one ``slcli: error:`` line that says every word of ``says``, and
    no library's warning or log line beside it (slcli's own progress lines may precede it)."""
    assert "Traceback" not in done.stderr, done.stderr[-3000:]
    errors = [ln for ln in done.stderr.splitlines() if ln.startswith("slcli: error:")]
    assert len(errors) == 1, done.stderr[-3000:]
    assert "Warning: " not in done.stderr, done.stderr[-3000:]
    assert "[HYDRA]" not in done.stdout + done.stderr, (done.stdout + done.stderr)[-3000:]
    for words in says:
        assert words in errors[0], (words, errors[0])
    return errors[0]


# ---------------------------------------------------------------------------------------------
# 1. A user's mistake must never be a traceback (exit 3): one line, exit 2
# ---------------------------------------------------------------------------------------------

TRACEBACKS = {
    "failure-threshold-text": row(
        STUDY,
        "study.failure_below.separation_min_m=abc",
        says=("study.failure_below.separation_min_m=abc", "finite number"),
    ),
    "failure-threshold-nan": row(
        STUDY, "study.failure_above.thrust_ratio_max=nan", says=("failure_above.thrust_ratio_max",)
    ),
    "failure-not-a-mapping": row(STUDY, "study.failure_below=5", says=("study.failure_below",)),
    "samples-text": row(STUDY, "study.samples=abc", says=("study.samples",)),
    "samples-zero": row(STUDY, "study.samples=0", says=("study.samples=0",)),
    "seed-negative": row(STUDY, "study.seed=-1", says=("study.seed=-1",)),
    "seed-fraction": row(STUDY, "study.seed=1.5", says=("study.seed=1.5",)),
    "shard-beyond": row(STUDY, "study.shards=2", "study.shard=2", says=("study.shard=2", "0..1")),
    "only-beyond": row(STUDY, "study.only=2", says=("study.only=2",)),
    "keep-logs-mode": row(STUDY, "study.keep_logs=best", says=("study.keep_logs=best", "worst")),
    "workers-negative": row(STUDY, "study.workers=-1", says=("study.workers=-1",)),
    "chunk-zero": row(STUDY, "study.chunk_size=0", says=("study.chunk_size=0",)),
    "study-unknown-key": row(STUDY, "+study.sampels=3", says=("study.sampels", "samples")),
    "spread-text": row(
        STUDY,
        "uncertainty.parameters.load_mass_kg.relative=abc",
        says=("uncertainty.parameters.load_mass_kg.relative",),
    ),
    "spread-negative": row(
        STUDY,
        "uncertainty.parameters.load_mass_kg.relative=-0.1",
        says=("uncertainty.parameters.load_mass_kg.relative=-0.1",),
    ),
    "spread-unknown-parameter": row(
        STUDY,
        "+uncertainty.parameters.load_mas_kg.relative=0.1",
        says=("uncertainty.parameters.load_mas_kg", "load_mass_kg"),
    ),
    "spread-two-kinds": row(
        STUDY,
        "+uncertainty.parameters.load_mass_kg.absolute=0.01",
        says=("uncertainty.parameters.load_mass_kg", "exactly one of relative, absolute"),
    ),
    "truncation-zero": row(
        STUDY, "uncertainty.truncate_sigmas=0", says=("uncertainty.truncate_sigmas=0",)
    ),
    "truncation-tiny": row(
        STUDY, "uncertainty.truncate_sigmas=1e-9", says=("uncertainty.truncate_sigmas=1e-09",)
    ),
    "dryden-intensity": row(
        HOVER, "wind=dryden", "wind.intensity=extreme", says=("wind.intensity",)
    ),
    "dryden-none": row(
        HOVER, "wind=dryden", "wind.intensity=null", says=("wind.intensity=None", "sigma_mps")
    ),
    "dryden-sigma-length": row(
        HOVER, "wind=dryden", "wind.sigma_mps=[1,1]", says=("wind.sigma_mps=[1, 1]", "3 entries")
    ),
    "dryden-seed": row(HOVER, "wind=dryden", "wind.seed=-1", says=("wind.seed=-1",)),
    "dryden-height": row(HOVER, "wind=dryden", "wind.height_m=-1", says=("wind.height_m",)),
    "wind-nan": row(HOVER, "wind=constant", "wind.mean_mps=[nan,0,0]", says=("wind.mean_mps",)),
    "fault-quad": row(HOVER, "fault=quad_loss", "fault.quad=3", says=("fault.quad=3", "[0, 2]")),
    "fault-time": row(HOVER, "fault=quad_loss", "fault.time_s=1e9", says=("fault.time_s",)),
    "fault-efficiency": row(
        HOVER, "fault=motor_degradation", "fault.efficiency=1.5", says=("fault.efficiency=1.5",)
    ),
    "fault-more-kind": row(
        HOVER,
        "fault.more=[{{kind:explode,quad:0,time_s:0.1}}]",
        says=("fault.more.0.kind=explode",),
    ),
    "fault-more-time": row(
        HOVER, "fault.more=[{{kind:quad_loss,quad:0}}]", says=("fault.more.0.time_s",)
    ),
    "fault-more-list": row(HOVER, "fault.more=5", says=("fault.more",)),
    "dem-margin": row(DEM, "terrain.surface.margin_m=-1", says=("terrain.surface.margin_m=-1",)),
    "dem-origin-length": row(
        DEM, "terrain.surface.origin=[1,2,3]", says=("terrain.surface.origin",)
    ),
    "dem-band": row(
        DEM, "terrain=geotiff", "terrain.surface.band=2", says=("terrain.surface.band",)
    ),
    "dem-missing": row(
        DEM,
        "terrain=geotiff",
        "terrain.surface.path={assets}/none.tif",
        says=("terrain.surface.path", "file not found"),
    ),
    "hills-nan": row(
        HOVER,
        "terrain=rolling_hills",
        "terrain.surface.base_height_m=nan",
        says=("terrain.surface.base_height_m",),
    ),
    "feasibility-step-text": row(("feasibility", "step_deg=abc"), says=("step_deg=abc",)),
    "feasibility-sweep": row(
        ("feasibility", "sweep={assets}/none"), says=("sweep=", "not a sweep directory")
    ),
    "bench-repeat": row(("bench", "repeat=0"), says=("repeat=0",)),
    "analyze-step": row(
        ("analyze", "scenario=hover", "analyze.relative_step=0", "out={tmp}/a"),
        says=("analyze.relative_step=0",),
    ),
}


@pytest.mark.parametrize("case", TRACEBACKS.values(), ids=TRACEBACKS.keys())
def test_a_user_error_is_one_line_and_exit_2(
    case: Row, slcli: Run, tmp_path: Path, assets: Path
) -> None:
    done = run_row(slcli, case, tmp_path, assets)
    assert_error_line(done, case.says)
    assert not (tmp_path / "study" / "study_summary.csv").exists()


# ---------------------------------------------------------------------------------------------
# 2. Nonsense must not be accepted: a misspelt or meaningless name, an impossible combination
# ---------------------------------------------------------------------------------------------

NONSENSE = {
    "failure-metric-typo": row(
        STUDY,
        "+study.failure_below.sepration_min_m=1.0",
        says=("study.failure_below.sepration_min_m", "separation_min_m", "pos_err_max_m"),
    ),
    "failure-above-typo": row(
        STUDY, "+study.failure_above.thrust_ratio=0.9", says=("study.failure_above.thrust_ratio",)
    ),
    "worst-by-status": row(STUDY, "study.worst_by=status", says=("study.worst_by=status",)),
    "worst-by-typo": row(STUDY, "study.worst_by=separation", says=("study.worst_by=separation",)),
    "dem-origin-far": row(
        (
            "run",
            "scenario=terrain_following_real",
            "terrain.surface.origin=[0,0]",
            "hydra.run.dir={tmp}/r",
        ),  # fmt: skip
        says=("terrain.surface.origin=[0, 0]", "outside the raster"),
    ),
    "tune-no-trials": row(TUNE, "hydra.sweeper.n_trials=0", says=("hydra.sweeper.n_trials=0",)),
    "tune-no-jobs": row(TUNE, "hydra.sweeper.n_jobs=0", says=("hydra.sweeper.n_jobs=0",)),
    "feasibility-max": row(("feasibility", "max_deg=1e9"), says=("max_deg",)),
}


@pytest.mark.parametrize("case", NONSENSE.values(), ids=NONSENSE.keys())
def test_nonsense_is_refused_naming_what_is_allowed(
    case: Row, slcli: Run, tmp_path: Path, assets: Path
) -> None:
    done = run_row(slcli, case, tmp_path, assets)
    assert_error_line(done, case.says)
    assert not (tmp_path / "tune").exists()


# ---------------------------------------------------------------------------------------------
# 3. Messages must name the key the user gave (not an internal one, not "None")
# ---------------------------------------------------------------------------------------------

MISLEADING = {
    "dem-truncated": row(
        DEM,
        "terrain=geotiff",
        "terrain.surface.path={assets}/truncated.tif",
        says=("terrain.surface.path=", "truncated.tif"),
    ),
    "dem-one-cell": row(
        DEM,
        "terrain=geotiff",
        "terrain.surface.path={assets}/one_cell.tif",
        "terrain.surface.origin=null",
        says=("terrain.surface.path=", "one_cell.tif"),
    ),
    "typed-config-file": row(
        ("run", "--config-dir", "{assets}/conf", "plant=typo", "hydra.run.dir={tmp}/r"),
        says=("plant.load.mass_kg", "abc"),
    ),
    "division-by-zero": row(
        ("run", "scenario=terrain_following_real", "params.speed_mps=0", "hydra.run.dir={tmp}/r"),
        says=("scenario.duration_s", "division by zero"),
    ),
}


@pytest.mark.parametrize("case", MISLEADING.values(), ids=MISLEADING.keys())
def test_a_message_names_the_users_key(case: Row, slcli: Run, tmp_path: Path, assets: Path) -> None:
    line = assert_error_line(run_row(slcli, case, tmp_path, assets), case.says)
    assert "heights" not in line and "None" not in line, line


# ---------------------------------------------------------------------------------------------
# 4. Values that would take the machine's memory or hours: refused up front, with the bound
# ---------------------------------------------------------------------------------------------

BLOW_UPS = {
    "dryden-length-nano": row(
        HOVER,
        "wind=dryden",
        "wind.length_scale_m=[1e-9,1e-9,1e-9]",
        says=("wind.length_scale_m", ">="),
    ),
    "dryden-length-micro": row(
        HOVER, "wind=dryden", "wind.length_scale_m=[1e-6,1e-6,1e-6]", says=("wind.length_scale_m",)
    ),
    "dryden-grid": row(
        HOVER, "wind=dryden", "wind.points_per_length=1e9", says=("wind.points_per_length",)
    ),
    "dem-centimetre-cells": row(
        DEM,
        "terrain=geotiff",
        "terrain.surface.path={assets}/centimetre.tif",
        "terrain.surface.origin=null",
        "scenario.trajectory.frame=local",
        "scenario.trajectory.start=[0,0,0,0,0]",
        says=("terrain.surface.margin_m", "cells"),
    ),
    "study-samples-huge": row(STUDY, "study.samples=1000000000000", says=("study.samples",)),
    "study-workers-many": row(STUDY, "study.workers=100000", says=("study.workers=100000",)),
    "feasibility-step-nano": row(("feasibility", "step_deg=1e-9"), says=("step_deg=1e-9", ">=")),
    "feasibility-step-fine": row(("feasibility", "step_deg=0.1"), says=("step_deg=0.1",)),
}


@pytest.mark.parametrize("case", BLOW_UPS.values(), ids=BLOW_UPS.keys())
def test_a_blow_up_is_refused_with_its_bound(
    case: Row, slcli: Run, tmp_path: Path, assets: Path
) -> None:
    assert_error_line(run_row(slcli, case, tmp_path, assets), case.says)


# ---------------------------------------------------------------------------------------------
# 5. Outputs that cannot be written: exit 4, one line, checked before the work
# ---------------------------------------------------------------------------------------------

OUTPUTS = {
    "report-read-only": row(("report", "out={assets}/read_only/r"), code=4, says=("read_only",)),
    "report-file": row(("report", "out={assets}/a_file"), code=4, says=("a_file",)),
    "feasibility-read-only": row(
        ("feasibility", "out={assets}/read_only/f"), code=4, says=("read_only",)
    ),
    "feasibility-file": row(("feasibility", "out={assets}/a_file"), code=4, says=("a_file",)),
    "analyze-file": row(("analyze", "scenario=hover", "out={assets}/a_file"), code=4),
    "study-read-only": row(STUDY, "hydra.run.dir={assets}/read_only/s", code=4),
}


@pytest.mark.parametrize("case", OUTPUTS.values(), ids=OUTPUTS.keys())
def test_an_unwritable_output_is_exit_4_before_the_work(
    case: Row, slcli: Run, tmp_path: Path, assets: Path
) -> None:
    done = run_row(slcli, case, tmp_path, assets)
    assert_error_line(done, case.says)
    assert "cannot write" in done.stderr


# ---------------------------------------------------------------------------------------------
# 6. Half-written or leftover files, and data lost
# ---------------------------------------------------------------------------------------------


def test_an_empty_shard_is_a_valid_empty_study(slcli: Run, tmp_path: Path) -> None:
    done = slcli(*(a.format(tmp=tmp_path) for a in STUDY), "study.shards=5", "study.shard=4")
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / "study" / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["study_samples"] == 0
    assert (tmp_path / "study" / "study_summary.csv").read_text().startswith("sample,")


def test_a_study_on_a_full_disk_still_writes_its_summary(tmp_path: Path) -> None:
    """A file-size limit of 16 kB (writes beyond it fail with EFBIG, as on a full disk): the
    figures cannot be written, summary.json says so; no .part file is left."""
    import resource
    import sys

    out = tmp_path / "study"
    args = [a.format(tmp=tmp_path) for a in STUDY]
    done = subprocess.run(
        [sys.executable, "-m", "slcli", *args, "study.failure_below.separation_min_m=9"],
        capture_output=True, text=True, timeout=240,
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (16_000, 16_000)),
    )  # fmt: skip
    assert done.returncode == 4, done.stderr[-3000:]
    assert_error_line(done, ("cannot write",))
    summary = json.loads((out / "summary.json").read_text())
    assert "output_error" in summary and summary["status"] == "ok"
    assert not list(out.rglob("*.part"))


def test_a_second_study_leaves_no_figure_of_the_first(slcli: Run, tmp_path: Path) -> None:
    args = [a.format(tmp=tmp_path) for a in STUDY]
    first = slcli(*args, "study.samples=4", "study.failure_below.separation_min_m=1.4469")
    assert first.returncode == 0, first.stderr[-3000:]
    figure = tmp_path / "study" / "figures" / "failure_vs_parameter.png"
    stats = json.loads((tmp_path / "study" / "study_stats.json").read_text())
    assert figure.exists() == (stats["most_influential_parameter"] is not None)
    if not figure.exists():  # every sample failed or none did: no figure to go stale
        figure.parent.mkdir(exist_ok=True)
        figure.write_bytes(b"stale")
    second = slcli(*args)  # separation >= 1 m in every sample: nothing to correlate
    assert second.returncode == 0, second.stderr[-3000:]
    assert not figure.exists()


def test_two_sweeps_into_one_dir_the_second_is_refused(
    background: Callable[..., BackgroundRun], slcli: Run, tmp_path: Path
) -> None:
    sweep = tmp_path / "sweep"
    args = ["run", "-m", "scenario=hover", "scenario.duration_s=0.5,0.6", "logging.figures=false",
            "hydra/launcher=basic", f"hydra.sweep.dir={sweep}"]  # fmt: skip
    first = background(*args)
    first.pause_when(lambda: (sweep / "0").exists(), "the first job's dir")
    try:
        second = slcli(*args)
    finally:
        os.kill(first.popen.pid, signal.SIGCONT)
    assert second.returncode == 2, second.stderr[-3000:]
    assert_error_line(second, (str(sweep), "in use"))
    assert first.popen.wait(timeout=240) == 0, first.stderr[-3000:]
    assert len(list(sweep.glob("*/summary.json"))) == 2


@pytest.mark.parametrize("launcher", ["basic", "local_parallel", "submitit_local"])
def test_a_sweep_isolates_a_bad_job_and_exits_by_its_own_outcome(
    launcher: str, slcli: Run, tmp_path: Path, read_sweep_rows: Callable[[Path], list[dict]]
) -> None:
    sweep = tmp_path / "sweep"
    done = slcli(
        "run", "-m", "scenario=hover", "scenario.duration_s=0.5", "logging.figures=false",
        "plant.load.mass_kg=abc,0.4,-1", f"hydra/launcher={launcher}", f"hydra.sweep.dir={sweep}",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    statuses = {r["plant.load.mass_kg"]: r["status"] for r in read_sweep_rows(sweep)}
    assert statuses == {"abc": "invalid", "0.4": "ok", "-1": "invalid"}, statuses


# ---------------------------------------------------------------------------------------------
# 7. Signals in every phase: exit 130, the phase's own cleanup
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_a_study_writes_leaves_no_part_file(
    signum: int, background: Callable[..., BackgroundRun], tmp_path: Path
) -> None:
    out = tmp_path / "study"
    study = background(
        *(a.format(tmp=tmp_path) for a in STUDY), "study.samples=2",
        stop_in="slcli.app.study:write_study_outputs",
    )  # fmt: skip
    study.pause_when(study.stopped, "the study's outputs about to be written")
    assert "2/2 samples" in study.stderr
    study.signal_and_wait(signum)
    assert study.popen.returncode == 130, study.stderr[-3000:]
    assert not list(out.rglob("*.part")), list(out.rglob("*"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert "study: interrupted" in study.stderr


@pytest.mark.parametrize(
    "args",
    [("feasibility", "step_deg=5", "out={tmp}/f"), ("report", "out={tmp}/rep")],
    ids=["feasibility", "report"],
)
def test_a_signal_in_a_side_command_is_130_without_part_files(
    args: tuple[str, ...], background: Callable[..., BackgroundRun], tmp_path: Path
) -> None:
    command = background(*(a.format(tmp=tmp_path) for a in args))
    command.pause_when(lambda: (tmp_path / args[-1].split("/")[-1]).exists(), "its output dir")
    command.signal_and_wait(signal.SIGTERM)
    assert command.popen.returncode == 130, command.stderr[-3000:]
    assert "Traceback" not in command.stderr
    assert not list(tmp_path.rglob("*.part"))


def test_optunas_results_file_is_whole_or_absent(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The Optuna sweeper saves optimization_results.yaml with OmegaConf.save, which leaves a
    truncated file on a full disk: here its save fails part-way, as it does then."""
    import errno

    from hydra_plugins.slcli_plugins.sweeper import RESULTS_FILE, CheckedOptunaSweeper
    from slcli.errors import OutputError

    def save_on_a_full_disk(self: object, arguments: list[str]) -> None:
        (tmp_path / RESULTS_FILE).write_text("name: optuna\nsolutions:\n")
        raise OSError(errno.ENOSPC, "No space left on device")

    # the class it derives from: Hydra's plugin scan may have executed the Optuna sweeper's
    # module again since, so the name imported now can be another class object
    (optuna_sweeper,) = CheckedOptunaSweeper.__bases__
    monkeypatch.setattr(optuna_sweeper, "sweep", save_on_a_full_disk)
    sweeper = object.__new__(CheckedOptunaSweeper)
    sweeper.sweep_dir = tmp_path
    with pytest.raises(OutputError, match="No space left on device"):
        sweeper.sweep([])
    assert not (tmp_path / RESULTS_FILE).exists()
