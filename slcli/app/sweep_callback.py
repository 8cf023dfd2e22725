"""The Hydra callback that closes a sweep: the table and plots of its jobs, idle workers stopped.

Hydra 1.3's ``on_multirun_end`` gets no job returns, so each job writes its own summary.json and
:func:`slcli.analysis.sweep.write_sweep_outputs` reads them back from the sweep directory.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from slcli.files import write_json_atomic


class SweepSummaryCallback(Callback):
    """Writes the sweep table and plots when a multirun ends (and notes where it runs)."""

    #: The running sweep's dir, for the table of an interrupted sweep (slcli.app.hydra_app).
    active_dir: Path | None = None

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        SweepSummaryCallback.active_dir = Path(config.hydra.sweep.dir)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        if not sweep_dir.exists():
            return
        from slcli.analysis.sweep import write_sweep_outputs  # lazy: Hydra builds this callback
        # for every run, single ones too; pandas and matplotlib only when a sweep ends

        plots = OmegaConf.to_container(config.get("sweep_plots", []), resolve=True)
        table = write_sweep_outputs(sweep_dir, plots if isinstance(plots, list) else [])
        if not table.empty and any(sweep_dir.glob("*/modes.json")):  # an analyze sweep
            from slcli.analysis.modes_plots import plot_root_locus  # lazy: matplotlib

            plot_root_locus(sweep_dir, table, sweep_dir / "root_locus.png")
        if config.get("tune") is not None:  # +sweep=tune_lqr, tune_robust: the Pareto front
            from slcli.app.tune import write_tuning_outputs  # lazy: matplotlib, tuning sweeps only

            overrides = list(config.hydra.overrides.task)
            write_tuning_outputs(sweep_dir, table, overrides, str(config.tune.get("study")))
        ok = int((table["status"] == "ok").sum()) if "status" in table else 0
        print(f"sweep: {len(table)} jobs, {ok} ok; table in {sweep_dir / 'sweep_summary.csv'}")
        # study shards -> one study table; a sweep of whole studies (shards = 1) keeps one each
        if config.get("study") is not None and int(config.study.get("shards", 1)) > 1:
            from slcli.app.study import merge_study_shards  # lazy: start-up time

            merge_study_shards(config, sweep_dir)
        stop_idle_workers()


def close_interrupted_sweep(sweep_dir: Path) -> None:
    """After Ctrl-C on a sweep: stop the workers, mark every job that had started but wrote no
    summary ``interrupted`` and write the sweep table of what there is."""
    from hydra_plugins.slcli_plugins.launcher import kill_workers  # lazy: after Hydra's scan

    kill_workers()  # the pool is broken: shutting it down would wait for it
    if not sweep_dir.exists():
        return
    for job_dir in sweep_dir.iterdir():
        if job_dir.is_dir() and job_dir.name.isdigit() and not (job_dir / "summary.json").exists():
            reason = "the sweep was interrupted before this job finished"
            write_json_atomic(
                job_dir / "summary.json", {"status": "interrupted", "status_reason": reason}
            )
    from slcli.analysis.sweep import write_sweep_outputs  # lazy: pandas only at a sweep's end

    table = write_sweep_outputs(sweep_dir, [])
    print(f"sweep interrupted: {len(table)} jobs in {sweep_dir / 'sweep_summary.csv'}")


def stop_idle_workers() -> None:
    """End the joblib launcher's (now idle) worker processes at once: left to interpreter exit,
    joblib waits for each to shut down (about 1.2 s on the 2-core machine, a tenth of a
    16-job sweep). A no-op when no launcher pool was started in this process."""
    loky = sys.modules.get("joblib.externals.loky.reusable_executor")
    executor = getattr(loky, "_executor", None)  # loky's reusable pool (module-level singleton)
    if executor is not None:
        executor.shutdown(wait=True, kill_workers=True)
