"""Every script under benchmarks/ runs to its end at a tiny size, as a whole process in a scratch
directory, and prints what it measures: a benchmark nobody runs rots when the code it drives
changes (the timings themselves are never judged here; see ``slcli bench`` and docs)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: (script, the arguments of its tiniest meaningful size)
SCRIPTS = {
    "bare_plant.py": ["0.5"],
    "mpc_solve.py": ["5"],
    "mcap_writer_cost.py": ["--repeat", "1", "--duration-s", "3"],
    "run_benchmarks.py": ["--repeat", "1", "--sizes", "3", "4", "--out", "out"],
    "sweep_overhead.py": ["--jobs", "2", "--repeat", "1", "--sim-repeat", "1", "--duration-s", "3"],
    "whole_process.py": ["--pairs", "1", "--jobs", "2", "--skip-cold", "--duration-s", "3"],
}


def test_every_benchmark_script_is_smoke_tested() -> None:
    assert sorted(SCRIPTS) == sorted(p.name for p in (ROOT / "benchmarks").glob("*.py"))


def _numbers(value: object) -> list[float]:
    if isinstance(value, dict):
        return [n for v in value.values() for n in _numbers(v)]
    if isinstance(value, list):
        return [n for v in value for n in _numbers(v)]
    return [float(value)] if isinstance(value, int | float) and not isinstance(value, bool) else []


@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_benchmark_runs_at_a_tiny_size(script: str, tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / script), *SCRIPTS[script]],
        cwd=tmp_path, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    out = done.stdout.strip()
    assert out, f"{script} printed nothing"
    if out.startswith("{"):
        numbers = _numbers(json.loads(out))
        assert numbers and all(n == n for n in numbers), out  # measured, not NaN
    else:  # a Markdown table of its measurements
        rows = [line for line in out.splitlines() if line.startswith("|")]
        assert len(rows) >= 3, out
