"""``slcli analyze`` end to end: files, a bad trim time, a scenario with a fault, a sweep's root
locus."""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from pathlib import Path
from subprocess import CompletedProcess

import matplotlib.image
import pytest

MODE_KEYS = {"frequency_hz", "damping_ratio", "eigenvalue", "dominant_states"}


def _png_shape(path: Path) -> tuple[int, ...]:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return matplotlib.image.imread(path).shape


def test_analyze_hover_writes_modes_and_pole_map(
    slcli: Callable[..., CompletedProcess[str]], tmp_path: Path
) -> None:
    out = tmp_path / "hover"
    done = slcli("analyze", "scenario=hover", f"out={out}")
    assert done.returncode == 0, done.stderr[-2000:]
    assert "least damped first" in done.stdout
    document = json.loads((out / "modes.json").read_text())
    modes = document["modes"]
    assert len(modes) > 20 and all(set(m) >= MODE_KEYS for m in modes)
    zetas = [m["damping_ratio"] for m in modes]
    assert zetas == sorted(zetas) and zetas[0] > 0  # least damped first, and hover is stable
    assert all(len(m["eigenvalue"]) == 2 for m in modes)
    assert len(document["states"]) == 72  # 12 + 16 n + 3 + 3 n for n = 3
    with open(out / "modes.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == len(modes)
    assert abs(float(rows[0]["frequency_hz"]) - modes[0]["frequency_hz"]) < 1e-7
    height, width, _ = _png_shape(out / "pole_map.png")
    assert width > 1000 and height > 300
    _png_shape(out / "kick.png")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["kick_frequency_error"] < 0.1


def test_analyze_rejects_a_time_that_is_not_steady(
    slcli: Callable[..., CompletedProcess[str]], tmp_path: Path
) -> None:
    done = slcli("analyze", "scenario=nominal", "analyze.time_s=10", f"out={tmp_path}")
    assert done.returncode == 2
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "analyze.time_s=10" in lines[0]


@pytest.mark.parametrize(
    ("overrides", "named"),
    [
        (["scenario=quad_failure"], "fault=quad_loss (quadrotor 1 at t=10 s)"),
        (["scenario=hover", "fault=motor_degradation"], "fault=motor_degradation (quadrotor 1"),
    ],
)
def test_analyze_refuses_a_scenario_with_a_fault(
    slcli: Callable[..., CompletedProcess[str]],
    tmp_path: Path,
    overrides: list[str],
    named: str,
) -> None:
    """The trim and its modes belong to the intact team: a fault is refused, not dropped."""
    done = slcli("analyze", *overrides, f"out={tmp_path}")
    assert done.returncode == 2
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"slcli: error: analyze {named}"), lines
    assert "fault=none" in lines[0] and "slcli run" in lines[0]
    assert not (tmp_path / "modes.json").exists()
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "invalid"


def test_analyze_with_the_fault_removed_takes_the_intact_team(
    slcli: Callable[..., CompletedProcess[str]], tmp_path: Path
) -> None:
    """What the refusal suggests works: the four-quadrotor team of quad_failure, all flying."""
    done = slcli(
        "analyze", "scenario=quad_failure", "fault=none", "analyze.validate=false",
        f"out={tmp_path}",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["n_states"] == 12 + 16 * 4 + 3 + 3 * 4


def test_analyze_sweep_draws_a_root_locus(
    slcli: Callable[..., CompletedProcess[str]], tmp_path: Path
) -> None:
    done = slcli(
        "analyze", "-m", "scenario=hover", "load_controller.design_model=report,physical",
        "analyze.validate=false", "hydra/launcher=basic", f"out={tmp_path}",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    with open(tmp_path / "sweep_summary.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["load_controller.design_model"] for r in rows] == ["report", "physical"]
    assert all(r["status"] == "ok" and float(r["least_damped_damping_ratio"]) > 0 for r in rows)
    _png_shape(tmp_path / "root_locus.png")
