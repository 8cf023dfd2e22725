"""Shared helpers of the end-to-end tests: run ``slcli`` as a real subprocess, read sweep tables."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path


def slcli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """``slcli ARGS`` in a fresh interpreter, output captured as text."""
    return subprocess.run(
        [sys.executable, "-m", "slcli", *args], capture_output=True, text=True, timeout=timeout
    )


def hover_sweep_args(sweep_dir: Path, *swept: str) -> list[str]:
    """``slcli`` arguments of a 1-s hover sweep over the ``swept`` overrides into ``sweep_dir``."""
    return [
        "run", "-m", "scenario=hover", "scenario.duration_s=1", "logging.figures=false",
        *swept, f"hydra.sweep.dir={sweep_dir}",
    ]  # fmt: skip


def read_sweep_rows(sweep_dir: Path) -> list[dict[str, str]]:
    """The rows of a sweep's sweep_summary.csv."""
    with open(sweep_dir / "sweep_summary.csv", newline="") as handle:
        return list(csv.DictReader(handle))
