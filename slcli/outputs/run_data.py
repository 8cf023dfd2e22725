"""A finished run read back from its run dir: the channels of log.mcap as pandas DataFrames, the
summary and the resolved config (``slcli.load_run``, ``slcli export``).

    >>> import slcli
    >>> run = slcli.load_run("results/runs/my_run")
    >>> run["load"][["timestamp_s", "position_x_m", "desired_position_x_m"]]
    >>> run.summary["pos_err_rms_m"], run.config["sim"]["dt_s"]
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from slcli.files import atomic_path
from slcli.outputs.mcap.container import read_metadata
from slcli.outputs.mcap.tables import read_tables

if TYPE_CHECKING:
    import pandas as pd

LOG_NAME = "log.mcap"
SUMMARY_NAME = "summary.json"


@dataclass(frozen=True)
class RunData:
    """One run's data. ``channels`` maps each time-series topic (``/load``, ``/quadrotors``,
    ``/control``, ``/separation``, ``/allocation``, ``/wind`` with wind) to a DataFrame with one
    row per message and one column per field (:mod:`slcli.outputs.mcap.tables` names them);
    ``run["load"]`` is ``run.channels["/load"]``."""

    run_dir: Path
    channels: dict[str, pd.DataFrame]
    summary: dict[str, Any] | None  # summary.json (None if the run dir has none)
    config: dict[str, Any]  # the resolved config the run was made with (log.mcap's metadata)
    run_metadata: dict[str, str]  # log.mcap's "run" record: status, status_reason, scenario, ...

    def __getitem__(self, topic: str) -> pd.DataFrame:
        key = topic if topic.startswith("/") else f"/{topic}"
        if key not in self.channels:
            raise KeyError(f"no channel {topic!r}; channels: {', '.join(self.channels)}")
        return self.channels[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.channels)


def log_path(run_dir: Path | str) -> Path:
    """``RUN_DIR/log.mcap``; FileNotFoundError (one line) when the dir or the log is missing."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"{run_dir}: not a run directory")
    path = run_dir / LOG_NAME
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir}: no {LOG_NAME} (a run with logging.mcap=false?)")
    return path


def load_run(run_dir: Path | str) -> RunData:
    """Read the run in ``run_dir`` (a ``slcli run`` output dir) back from its log.mcap (CRCs
    checked) and summary.json."""
    import pandas as pd  # lazy: slcli render reads the log without it

    path = log_path(run_dir)
    metadata = read_metadata(path)
    tables = read_tables(path)
    summary_path = path.parent / SUMMARY_NAME
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else None
    return RunData(
        run_dir=path.parent,
        channels={topic: pd.DataFrame(columns) for topic, columns in tables.items()},
        summary=summary,
        config=yaml.safe_load(metadata.get("config", {}).get("yaml", "")) or {},
        run_metadata=metadata.get("run", {}),
    )


#: ``slcli export`` formats: file suffix of each.
FORMATS = {"csv": ".csv", "parquet": ".parquet", "npz": ".npz"}


def export_run(run: RunData, out_dir: Path, fmt: str) -> list[Path]:
    """One file per channel in ``out_dir`` (``load.csv``, ``quadrotors.csv``, ...), each written
    atomically: CSV with a header row of the column names, Parquet (pyarrow), or an ``.npz``
    of one array per column (``np.load(path)["position_x_m"]``)."""
    paths = []
    for topic, frame in run.channels.items():
        path = out_dir / f"{topic.strip('/').replace('/', '_')}{FORMATS[fmt]}"
        with atomic_path(path) as tmp:
            if fmt == "csv":
                frame.to_csv(tmp, index=False)
            elif fmt == "parquet":
                frame.to_parquet(tmp, index=False)
            else:
                with open(tmp, "wb") as stream:  # a path would get ".npz" appended
                    # every column is numeric, so savez pickles nothing (numpy < 2.1 has no
                    # allow_pickle argument here and would store it as an array); the stubs
                    # fear a column named allow_pickle, which the channels do not have
                    columns = {name: frame[name].to_numpy() for name in frame.columns}
                    np.savez(stream, **columns)  # type: ignore[arg-type]
        paths.append(path)
    return paths
