"""Monte-Carlo studies: the study table and statistics on a small N from real
``slcli run +study=monte_carlo`` subprocesses; reproducibility by seed, by sample alone, by
shard; the Wilson interval and the failure correlation."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from slcli.analysis.study import (
    EXCLUDED_KEYS,
    METRICS,
    StudySettings,
    failure_correlations,
    study_stats,
    wilson_interval,
)
from slcli.outputs.mcap import read_topic_messages
from tests.images import assert_drawn_png

#: A short, cheap study: 6 samples of 3 s of the nominal maneuver in light turbulence, the
#: whole wind from t = 0.
SMALL = [
    "+study=monte_carlo",
    "study.samples=6",
    "study.seed=3",
    "scenario.duration_s=3",
    "wind.intensity=light",
    "wind.mean_mps=[1,0,0]",
    "wind.onset_s=0",
    "study.failure_below={separation_min_m:1.43}",
]


def test_wilson_interval_known_values() -> None:
    """Textbook values (Brown, Cai & DasGupta 2001): 0/10 -> [0, 0.2775], 5/10 -> [0.2366,
    0.7634]; 1/1000 -> [0.000177, 0.005643] worked by hand from the score formula."""
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(1, 1000) == pytest.approx((0.000177, 0.005643), abs=2e-6)


def test_stats_pick_the_parameter_that_drives_failure() -> None:
    rng = np.random.default_rng(0)
    mass = rng.normal(0.4, 0.04, 400)
    noise = rng.normal(0.0, 1.0, 400)
    failed = mass + 0.01 * rng.normal(size=400) > 0.44
    table = pd.DataFrame(
        {
            "sample": np.arange(400),
            "failed": failed,
            "failure": np.where(failed, "separation_min_m < 1.0", ""),
            "draw:load_mass_kg": mass,
            "draw:cable_stiffness_Npm": 100 + noise,
            "status": "ok",
            "separation_min_m": 1.4 - mass,
        }
    )
    settings = StudySettings(samples=400, failure_below={"separation_min_m": 1.0})
    stats = study_stats(table, settings)
    assert stats["most_influential_parameter"] == "load_mass_kg"
    assert abs(stats["failure_correlation"]["cable_stiffness_Npm"]) < 0.15
    assert stats["failures"] == int(failed.sum())
    low, high = stats["failure_probability_wilson95"]
    assert low < failed.mean() < high
    separation = stats["metrics"]["separation_min_m"]
    assert separation["p50"] == pytest.approx(np.percentile(1.4 - mass, 50))
    assert separation["max"] == pytest.approx((1.4 - mass).max())
    assert failure_correlations(table.assign(failed=False)) == {}


def _study(
    slcli, out: Path, *extra: str, codes: tuple[int, ...] = (0,), fresh: bool = False
) -> pd.DataFrame:
    result = slcli("run", *SMALL, *extra, f"hydra.run.dir={out}", fresh=fresh)
    assert result.returncode in codes, result.stderr[-2000:]
    return pd.read_csv(out / "study_summary.csv")


@pytest.fixture(scope="module")
def plain_study(slcli, tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:
    """The table of the SMALL study as it is (the reference of the reproducibility checks), from
    a new interpreter: the studies checked against it share no start-up state with it (the
    string hash seed the warm ``slcli`` children all inherit)."""
    return _study(slcli, tmp_path_factory.mktemp("plain"), fresh=True)


@pytest.mark.slow
def test_study_table_stats_figures_and_reruns(
    slcli, plain_study: pd.DataFrame, tmp_path: Path
) -> None:
    table = _study(slcli, tmp_path / "a", "study.keep_logs=worst", "study.keep_worst=1")
    assert list(table["sample"]) == list(range(6))
    draws = [c for c in table.columns if c.startswith("draw:")]
    assert "draw:load_mass_kg" in draws and "draw:load_attachment_m[2,1]" in draws
    assert len(set(table["draw:load_mass_kg"])) == 6  # each sample its own plant
    assert {"status", "failed", "separation_min_m", "wind_speed_rms_mps"} <= set(table.columns)
    assert (table["wind_speed_rms_mps"] > 0.9).all()  # at least the 1 m/s mean wind
    stats = json.loads((tmp_path / "a" / "study_stats.json").read_text())
    assert stats["samples"] == 6 and stats["failures"] == int(table["failed"].sum())
    assert stats["controllers"].startswith("nominal design")
    for key in ("mean", "p5", "p50", "p95", "max"):
        assert key in stats["metrics"]["pos_err_max_m"]
    assert_drawn_png(tmp_path / "a" / "figures" / "study_cdfs.png")
    if stats["most_influential_parameter"] is not None:
        assert (tmp_path / "a" / "figures" / "failure_vs_parameter.png").exists()
    worst = list((tmp_path / "a" / "worst").iterdir())
    assert len(worst) == 1 and (worst[0] / "log.mcap").stat().st_size > 0
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["study_samples"] == 6 and summary["status"] == "ok"

    # same seed: the same table, bit for bit (keeping the worst logs changes no row)
    pd.testing.assert_frame_equal(table, plain_study)
    # sample 4 alone, with its full log: its row of the table
    alone = _study(slcli, tmp_path / "c", "study.only=4", codes=(0, 1))  # 1: not ok (as a run)
    pd.testing.assert_frame_equal(alone, table[table["sample"] == 4].reset_index(drop=True))
    assert (tmp_path / "c" / "figures" / "states.png").exists()
    wind = read_topic_messages(tmp_path / "c" / "log.mcap", "/wind")  # the wind at the load
    speed = [
        np.linalg.norm([m.velocity_x_mps, m.velocity_y_mps, m.velocity_z_mps]) for _, m in wind
    ]
    rms = float(np.sqrt(np.mean(np.square(speed))))
    assert rms == pytest.approx(alone["wind_speed_rms_mps"][0], rel=1e-12)


@pytest.mark.slow
def test_shards_merge_into_the_whole_study(
    slcli, plain_study: pd.DataFrame, tmp_path: Path
) -> None:
    """A multirun over study.shard=0,1,2 (the basic launcher standing in for submitit_slurm):
    the sweep dir's merged table is the unsharded study's table."""
    sweep = tmp_path / "sweep"
    result = slcli(
        "run", "-m", *SMALL, "study.shards=3", "study.shard=0,1,2", "hydra/launcher=basic",
        f"hydra.sweep.dir={sweep}",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    merged = pd.read_csv(sweep / "study_summary.csv")
    pd.testing.assert_frame_equal(merged, plain_study)
    assert json.loads((sweep / "study_stats.json").read_text())["samples"] == 6
    assert (sweep / "sweep_summary.csv").exists()


def _descendants(pid: int) -> list[int]:
    """The processes ``pid`` forked, and theirs (Linux's /proc children lists)."""
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in map(int, (task / "children").read_text().split()):
            found += [child, *_descendants(child)]
    return found


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_a_study_and_its_workers_cleanly(
    background: Any, alive: Any, tmp_path: Path, signum: int
) -> None:
    """SIGTERM or SIGINT to a study mid-way: exit 130 with one line and an ``interrupted``
    summary, no table, no traceback, and none of its workers (or their compile children) left.
    The study is paused (SIGSTOP) at its first progress line, so it is mid-way when signalled."""
    out = tmp_path / "study"
    process = background(
        "run", *SMALL, "study.samples=2000", "study.workers=2", f"hydra.run.dir={out}"
    )
    process.pause_when(lambda: "study: " in process.stderr, "a progress line")
    helpers = _descendants(process.popen.pid)
    assert len(helpers) >= 2, helpers  # the pool's workers
    process.signal_and_wait(signum)
    assert process.popen.returncode == 130, process.stderr
    assert "Traceback" not in process.stderr, process.stderr
    assert "study: interrupted before the last sample" in process.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert not (out / "study_summary.csv").exists()
    deadline = time.monotonic() + 10
    while any(map(alive, helpers)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [pid for pid in helpers if alive(pid)]


POOL_EXIT = """
import multiprocessing, signal, sys, threading, time
from slcli.processes import default_worker_signals

def parent_handler(signum, frame):  # as slcli's own: a Python-level handler
    raise SystemExit(130)

def start_worker():
    if sys.argv[1] == "slcli":
        default_worker_signals()
    threading.Thread(target=time.sleep, args=(600,), daemon=True).start()  # (tqdm's monitor)
    # the kernel must now hand a SIGTERM to the other thread, as it may do on its own
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})

context = multiprocessing.get_context("fork")
blocking = context.Semaphore(0)  # each worker says it is about to block

def wait_in_a_lock(_):  # the main thread asleep in C, as in the pool's task-queue lock
    lock = threading.Lock()
    lock.acquire()
    blocking.release()
    lock.acquire()

signal.signal(signal.SIGTERM, parent_handler)
pool = context.Pool(2, initializer=start_worker)
pool.map_async(wait_in_a_lock, range(2))
for _ in range(2):
    blocking.acquire()
pool.terminate()  # SIGTERM to each worker, then join them
print("pool left")
"""


def test_pool_workers_die_on_terminate_whichever_thread_takes_the_signal() -> None:
    """The hang a cold-cache study once hit: Pool.terminate SIGTERMs workers blocked in the
    task queue's lock; a worker that kept the parent's Python-level handler only handles it in
    its main thread, which never wakes when the signal lands on another thread. With the
    study's initializer the signal's default action ends the worker. (Checked: with ``plain``
    instead of ``slcli`` as the argument the script hangs and the test fails after 30 s.)"""
    script = subprocess.Popen(
        [sys.executable, "-c", POOL_EXIT, "slcli"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        out, err = script.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(script.pid, signal.SIGKILL)  # the script and its stuck workers
        script.communicate()
        pytest.fail("the pool's workers survived its terminate: the script hung")
    assert script.returncode == 0, err
    assert out.splitlines()[-1] == "pool left"


def test_the_study_metrics_are_the_numeric_keys_of_a_runs_summary(compose) -> None:
    """The names ``failure_below`` / ``failure_above`` / ``worst_by`` accept: every key of a
    real run's summary.json but its status, reason and the keys a study table leaves out."""
    from slcli.config.build import assemble
    from slcli.outputs.summary import summary_for
    from slcli.sim.loop import simulate

    system = assemble(compose("scenario=hover", "scenario.duration_s=0.1"))
    summary = summary_for(simulate(system), system, 1.0, "hash")
    expected = set(summary) - set(EXCLUDED_KEYS) - {"status", "status_reason"}
    assert set(METRICS) == expected
