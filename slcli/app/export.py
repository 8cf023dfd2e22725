"""``slcli export``: a run's time series as files for other tools.

    slcli export RUN_DIR [format=csv|parquet|npz] [out=DIR]

writes one file per channel of ``RUN_DIR/log.mcap`` (``load.csv``, ``quadrotors.csv``, ...) into
DIR (default ``RUN_DIR/export``); docs/export.md describes the columns.
"""

from __future__ import annotations

from pathlib import Path

from slcli.app.arguments import key_values, run_dir_arguments
from slcli.errors import EXIT_OUTPUT, ConfigError, OutputError, fail
from slcli.files import check_writable
from slcli.outputs.run_data import FORMATS, export_run, load_run, log_path

USAGE = "export RUN_DIR [format=csv|parquet|npz] [out=DIR]"


def export_command(args: list[str]) -> int:
    fmt, out = "csv", None
    try:
        run_dir, rest = run_dir_arguments(args, USAGE)
        for _, key, value in key_values(rest, USAGE):
            if key == "format":
                if value not in FORMATS:
                    raise ConfigError(f"format={value}: allowed: {', '.join(FORMATS)}")
                fmt = value
            elif key == "out":
                out = Path(value)
            else:
                raise ConfigError(f"{key}={value}: unknown key; allowed: format, out")
        log_path(run_dir)
        if fmt == "parquet":
            _require_pyarrow()
    except (ConfigError, FileNotFoundError) as error:
        return fail(str(error))
    out = run_dir / "export" if out is None else out
    try:
        check_writable(out)
        paths = export_run(load_run(run_dir), out, fmt)
    except OutputError as error:
        return fail(str(error), EXIT_OUTPUT)
    print(f"slcli: wrote {len(paths)} {fmt} files into {out}")
    return 0


def _require_pyarrow() -> None:
    try:
        import pyarrow  # noqa: F401  # lazy: the optional extra parquet
    except ImportError:
        raise ConfigError(
            "format=parquet needs pyarrow: pip install 'slcli[parquet]' (or use format=csv|npz)"
        ) from None
