"""``slcli.load_run`` and ``slcli export``: a run's channels read back from log.mcap as tables,
checked against the decoded MCAP messages and the logged arrays, and written as CSV, Parquet
and npz files that read back to the same values."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml

from slcli import load_run
from slcli.outputs.mcap import read_messages, write_run_mcap
from slcli.sim.runlog import RunLog

CONFIG = {"scenario": {"name": "synthetic"}, "sim": {"dt_s": 0.001}}
RUN = {"status": "ok", "status_reason": "", "scenario": "synthetic", "config_hash": "0" * 16}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory, make_runlog: Any) -> tuple[Path, RunLog]:
    """A run dir of a synthetic 4-quadrotor log: log.mcap and summary.json."""
    log = make_runlog(n=4, duration_s=2.0, rate_hz=100.0)
    folder = tmp_path_factory.mktemp("run")
    write_run_mcap(folder / "log.mcap", log, config_yaml=yaml.safe_dump(CONFIG), run_metadata=RUN)
    (folder / "summary.json").write_text(json.dumps({"status": "ok", "pos_err_rms_m": 0.01}))
    return folder, log


def _field(message: Any, column: str) -> float:
    """The value a column name (``quadrotors[2].thrust_N``, ``distance_m[1]``) names."""
    value = message
    for part in column.split("."):
        name, _, index = part.partition("[")
        value = getattr(value, name)
        if index:
            value = value[int(index.rstrip("]"))]
    return float(value)


def test_load_run_tables_equal_the_decoded_messages(run_dir: tuple[Path, RunLog]) -> None:
    """Every column of every channel equals the field it names in each decoded message."""
    folder, _ = run_dir
    run = load_run(folder)
    messages = read_messages(folder / "log.mcap")
    assert list(run.channels) == ["/load", "/quadrotors", "/control", "/separation", "/allocation"]
    for topic, frame in run.channels.items():
        decoded = [message for _, message in messages[topic]]
        assert len(frame) == len(decoded), topic
        for column in frame.columns:
            expected = [_field(message, column) for message in decoded]
            np.testing.assert_array_equal(frame[column].to_numpy(), expected, err_msg=column)


def test_load_run_columns_are_the_logged_arrays(run_dir: tuple[Path, RunLog]) -> None:
    """Columns hold the RunLog's values in SI units: positions, per-quadrotor thrust, the
    separation of each pair, the allocation's iterations; plus the summary and the config."""
    folder, log = run_dir
    run = load_run(str(folder))
    np.testing.assert_array_equal(run["load"]["position_y_m"], log.load_position_m[:, 1])
    np.testing.assert_array_equal(run["/load"]["timestamp_s"], log.t_s)
    np.testing.assert_array_equal(run["quadrotors"]["quadrotors[3].thrust_N"], log.thrust_N[:, 3])
    np.testing.assert_array_equal(
        run["quadrotors"]["quadrotors[2].cable_force_z_N"], log.cable_force_on_load_N[:, 2, 2]
    )
    assert [c for c in run["separation"].columns if c.startswith("distance_m")] == [
        f"distance_m[{k}]" for k in range(6)
    ]
    np.testing.assert_array_equal(run["separation"]["distance_m[5]"], log.separation_m[:, 5])
    np.testing.assert_array_equal(run["allocation"]["iterations"], log.qp_iterations)
    assert run.summary == {"status": "ok", "pos_err_rms_m": 0.01}
    assert run.config == CONFIG
    assert run.run_metadata == RUN
    with pytest.raises(KeyError, match="no channel 'wind'"):
        run["wind"]


def _read_back(path: Path, fmt: str) -> pd.DataFrame:
    if fmt == "csv":
        return pd.read_csv(path, float_precision="round_trip")  # the exact parser
    if fmt == "parquet":
        return pd.read_parquet(path)
    with np.load(path, allow_pickle=False) as arrays:
        return pd.DataFrame({name: arrays[name] for name in arrays.files})


@pytest.mark.parametrize("fmt", ["csv", "parquet", "npz"])
def test_export_files_read_back_to_the_channels(
    run_dir: tuple[Path, RunLog], tmp_path: Path, slcli: Any, fmt: str
) -> None:
    """``slcli export`` writes one file per channel whose columns and values (bit for bit, CSV
    included) are those of load_run."""
    folder, _ = run_dir
    out = tmp_path / "export"
    result = slcli("export", str(folder), f"format={fmt}", f"out={out}")
    assert result.returncode == 0, result.stderr
    run = load_run(folder)
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(f"{t.strip('/')}.{fmt}" for t in run.channels)
    for topic, frame in run.channels.items():
        back = _read_back(out / f"{topic.strip('/')}.{fmt}", fmt)
        assert list(back.columns) == list(frame.columns)
        np.testing.assert_array_equal(back.to_numpy(), frame.to_numpy(), err_msg=topic)


def test_export_defaults_to_csv_in_the_run_dir(tmp_path: Path, run_dir: Any, slcli: Any) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "log.mcap").write_bytes((run_dir[0] / "log.mcap").read_bytes())
    result = slcli("export", str(folder))
    assert result.returncode == 0, result.stderr
    assert (folder / "export" / "quadrotors.csv").is_file()


def test_export_bad_input_is_one_line_exit_2(
    run_dir: Any, tmp_path: Path, slcli: Any, one_line_error: Any
) -> None:
    """No RUN_DIR, a missing dir, a dir without log.mcap, an unknown format or key: exit 2,
    one line naming what is wrong, nothing written."""
    folder, _ = run_dir
    empty = tmp_path / "empty"
    empty.mkdir()
    one_line_error(slcli("export"), 2, "RUN_DIR")
    one_line_error(slcli("export", str(tmp_path / "nope")), 2, "not a run directory")
    one_line_error(slcli("export", str(empty)), 2, "no log.mcap")
    one_line_error(slcli("export", str(folder), "format=xlsx"), 2, "format=xlsx", "csv")
    one_line_error(slcli("export", str(folder), "colour=red"), 2, "colour=red", "format")
    assert not (folder / "export").exists()
    assert list(empty.iterdir()) == []


def test_export_into_an_unwritable_place_is_exit_4_before_reading(
    run_dir: Any, tmp_path: Path, slcli: Any, one_line_error: Any
) -> None:
    folder, _ = run_dir
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    one_line_error(slcli("export", str(folder), f"out={blocker}/x"), 4, str(blocker))
    assert blocker.read_text() == ""


def test_parquet_without_pyarrow_is_one_line_exit_2(
    run_dir: Any, tmp_path: Path, slcli: Any, one_line_error: Any
) -> None:
    """With pyarrow unimportable (a package of that name that raises ImportError, first on the
    path), format=parquet says how to install it; nothing is written."""
    folder, _ = run_dir
    stub = tmp_path / "stub" / "pyarrow"
    stub.mkdir(parents=True)
    (stub / "__init__.py").write_text("raise ImportError('no pyarrow here')\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(stub.parent), *sys.path])}

    result = subprocess.run(
        [sys.executable, "-m", "slcli", "export", str(folder), "format=parquet",
         f"out={tmp_path / 'out'}"],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    one_line_error(result, 2, "format=parquet needs pyarrow", "slcli[parquet]")
    assert not (tmp_path / "out").exists()
