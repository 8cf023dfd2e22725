"""The plugin templates (slcli/control/templates) as docs/adding-a-plugin.md uses them: its
commands run verbatim in an empty folder, then each template goes through ``slcli run``, a sweep,
a 4-sample study, ``slcli analyze`` and ``slcli report`` from that user's tree."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[2] / "docs" / "adding-a-plugin.md"

#: family -> (config group, the tree's option, a numeric parameter to sweep: two values)
TEMPLATES = {
    "load_controller": ("load_controller", "my_load_controller", "position_gain_Npm=0.4,0.6"),
    "allocator": ("allocation", "my_allocator", "weights=[1,1,1],[1,2,1]"),
    "quad_controller": ("quad_controller", "my_quad_controller", "damping_ratio=0.6,0.8"),
}


def _doc_commands() -> str:
    """The page's first bash block."""
    text = DOC.read_text()
    start = text.index("```bash\n") + len("```bash\n")
    return text[start : text.index("```", start)]


def _environment(folder: Path) -> dict[str, str]:
    bin_dir = str(Path(sys.executable).parent)  # this interpreter's python and slcli first
    return {
        **os.environ,
        "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
        "PYTHONPATH": str(folder / "my_plugins"),
    }


@pytest.fixture(scope="module")
def user_tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An empty folder after the page's commands (which also run the load controller)."""
    folder = tmp_path_factory.mktemp("user")
    done = subprocess.run(
        ["bash", "-e", "-c", _doc_commands()],
        cwd=folder, env={**_environment(folder), "PYTHONPATH": ""}, capture_output=True,
        text=True, timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    (folder / "out" / "commands.stdout").write_text(done.stdout)  # what the page's user reads
    return folder


def _slcli(folder: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "slcli", *args],
        cwd=folder, env=_environment(folder), capture_output=True, text=True, timeout=900,
    )  # fmt: skip


def _summary(path: Path) -> dict[str, object]:
    summary: dict[str, object] = json.loads((path / "summary.json").read_text())
    return summary


def test_the_pages_commands_run_the_load_controller_everywhere(user_tree: Path) -> None:
    """A controller without a linear gain or an integral state: the run's ``lqr_gain`` is null,
    the sweep's two jobs and the study's four samples ran, the analysis found the trim and says
    what it does without the two capabilities."""
    out = user_tree / "out"
    run = _summary(out / "run")
    assert run["status"] == "ok" and run["lqr_gain"] is None
    with (out / "sweep" / "sweep_summary.csv").open() as table:
        rows = list(csv.DictReader(table))
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert rows[0]["pos_err_rms_m"] != rows[1]["pos_err_rms_m"]  # the gain did change
    assert _summary(out / "study")["study_samples"] == 4
    modes = json.loads((out / "analyze" / "modes.json").read_text())
    assert modes["trim"]["residual"] < 1e-2
    assert not any(s.startswith("lqr.") for s in modes["states"])  # no integral states
    printed = (out / "commands.stdout").read_text()
    assert "load_controller: no linear_gain capability: there is no feedback gain" in printed
    assert "load_controller: no integral_state capability: the trim is searched from" in printed


@pytest.mark.parametrize("family", ["allocator", "quad_controller"])
def test_template_runs_sweeps_and_studies(user_tree: Path, family: str) -> None:
    group, option, swept = TEMPLATES[family]
    out = user_tree / "out" / family
    common = ["--config-dir", "my_conf", f"{group}={option}"]
    done = _slcli(user_tree, "run", *common, "scenario.duration_s=5", f"hydra.run.dir={out}/run")
    assert done.returncode == 0, done.stderr[-2000:]
    assert _summary(out / "run")["status"] == "ok"
    done = _slcli(
        user_tree, "run", "-m", *common, f"{group}.{swept}", "scenario.duration_s=3",
        f"hydra.sweep.dir={out}/sweep",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    with (out / "sweep" / "sweep_summary.csv").open() as table:
        assert [r["status"] for r in csv.DictReader(table)] == ["ok", "ok"]
    done = _slcli(
        user_tree, "run", *common, "+study=monte_carlo_nominal", "study.samples=4",
        "scenario.duration_s=3", f"hydra.run.dir={out}/study",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert _summary(out / "study")["study_samples"] == 4


def test_analyze_says_what_it_cannot_do_without_constraint_rows(user_tree: Path) -> None:
    """The template allocator declares no constraint rows: one line naming them, exit 2; the
    quadrotor template (the eq. 22 allocator kept) is analysed."""
    out = user_tree / "out" / "analyze_allocator"
    done = _slcli(
        user_tree, "analyze", "--config-dir", "my_conf", "allocation=my_allocator",
        "scenario=hover", f"out={out}",
    )  # fmt: skip
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert lines[0].startswith("slcli: error: allocation (my_allocator.TemplateAllocator)")
    assert "constraint_rows" in lines[0]
    out = user_tree / "out" / "analyze_quad"
    done = _slcli(
        user_tree, "analyze", "--config-dir", "my_conf", "quad_controller=my_quad_controller",
        "scenario=hover", "analyze.validate=false", f"out={out}",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert _summary(out)["status"] == "ok"


@pytest.mark.parametrize(
    ("family", "capability"), [("load_controller", "linear_gain"), ("allocator", "constraint_rows")]
)
def test_report_names_what_a_template_does_not_give_it(
    user_tree: Path, family: str, capability: str, tmp_path: Path
) -> None:
    """A template without the linear gain or the constraint rows still gets the report's claims
    judged on its runs; the notes (which read the gain and the rows) are not written, and the
    claims that read the rows are not judged, each saying which capability is missing."""
    group, option, _ = TEMPLATES[family]
    done = _slcli(
        user_tree, "report", "--config-dir", "my_conf", f"{group}={option}",
        "scenario.duration_s=3", "logging.mcap=false", f"out={tmp_path}",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    text = (tmp_path / "report.md").read_text()
    notes = next(line for line in text.splitlines() if line.startswith("Not written: "))
    assert f"({option}." in notes and f"does not declare the {capability} capability" in notes
    static = next(line for line in text.splitlines() if "attitude limited to" in line)
    judged = "not judged: the allocation" not in static
    assert judged == (family == "load_controller"), static


def test_report_reruns_the_report_with_the_quadrotor_template(user_tree: Path) -> None:
    out = user_tree / "out" / "report"
    done = _slcli(
        user_tree, "report", "--config-dir", "my_conf", "quad_controller=my_quad_controller",
        "logging.mcap=false", "scenario.duration_s=8", f"out={out}",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    rows = [line for line in (out / "report.md").read_text().splitlines() if "| §5.3" in line]
    assert rows, "no §5.3 row"  # every run of both columns, with the user's controller
