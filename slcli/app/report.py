"""``slcli report``: rerun the report's three scenarios, write its Figures 2-13 and report.md."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from tqdm import tqdm

from slcli.analysis.report import SCENARIOS, figure_names, render_markdown
from slcli.app.experiment import Experiment, run_experiment
from slcli.errors import fail
from slcli.files import write_text_atomic


def write_report(out_dir: Path) -> dict[str, Experiment]:
    out_dir.mkdir(parents=True, exist_ok=True)
    results: dict[str, Experiment] = {}
    for scenario, _, first in tqdm(SCENARIOS, desc="report", unit="scenario"):
        run_dir = out_dir / scenario
        experiment = run_experiment([f"scenario={scenario}", "logging.table=false"], run_dir)
        results[scenario] = experiment
        for name, file in figure_names(first).items():
            shutil.copyfile(run_dir / "figures" / f"{name}.png", out_dir / file)
    write_text_atomic(
        out_dir / "report.md",
        render_markdown({k: (e.outcome.log, e.summary) for k, e in results.items()}),
    )
    return results


def report_command(args: list[str]) -> int:
    out = Path("results/report")
    for arg in args:
        key, _, value = arg.partition("=")
        if key != "out" or not value:
            return fail(f"{arg!r}: slcli report takes only out=DIR")
        out = Path(value)
    write_report(out)
    print(f"report written to {out / 'report.md'}", file=sys.stderr)
    return 0
