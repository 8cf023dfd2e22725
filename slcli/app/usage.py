"""What ``slcli --help`` says and the commands it names: read by the entry point
(:mod:`slcli.app.cli`) and by the shell completion (:mod:`slcli.app.completion`) alike."""

from __future__ import annotations

from slcli.files import conf_dir

_USAGE = """usage: slcli <command> [overrides...]

commands:
  run [-m] [key=value ...]   simulate one scenario (or sweep with -m / +sweep=NAME)
  analyze [-m] [key=value ...] [out=DIR]
                             closed-loop modes about a trim (hover, or the steady end of a
                             scenario): modes.json, modes.csv, pole_map.png; -m: root locus
  report [--config-dir DIR] [out=DIR] [key=value ...]
                             rerun the report's scenarios (defaults and report-faithful),
                             write fig02..fig13.png + report.md with the claim table
  bench [scenario=NAME] [repeat=N] [key=value ...]
                             benchmark a scenario; prints one JSON object
  feasibility [out=DIR] [step_deg=2.5] [sweep=DIR] [key=value ...]
                             static attitude-feasibility map (beside a sweep's map)
  feasibility mode=wind [out=DIR] [direction_step_deg=15] [load_attitude=level|free]
              [load_euler_deg=R,P,Y]
                             static wind envelope of plant=report and four_corners
  render RUN_DIR [out=FILE.mp4|.gif] [speed=1] [fps=20]
                             an animation of a finished run from its log.mcap
  export RUN_DIR [format=csv|parquet|npz] [out=DIR]
                             a run's time series, one file per channel
  completion bash|zsh        a shell completion script (commands, config groups, keys);
                             in ~/.bashrc: eval "$(slcli completion bash)", ~/.zshrc: zsh
  run --help                 config groups and options (Hydra help)
  --version                  the installed slcli version

scenarios: {scenarios}
examples:
  slcli run scenario=offset_attachment
  slcli run scenario=nominal allocation=least_norm sim.dt_s=0.0005
  slcli run -m +sweep=attitude_limits
  slcli run +study=monte_carlo study.samples=1000 study.seed=1   (Monte-Carlo study)
  slcli analyze scenario=hover load_controller.design_model=physical
  slcli analyze -m scenario=hover load_controller.integral_gain=0.05,0.1,0.2
  slcli run +sweep=tune_lqr hydra.sweeper.n_trials=40
  slcli run --config-dir ~/my_conf scenario=my_scenario   (-cd DIR: your tree first)
exit codes: 0 ok, 1 diverged or infeasible, 2 bad configuration, 3 internal error,
            4 outputs could not be written, 130 interrupted
"""


def scenario_names() -> list[str]:
    """The shipped scenarios: the files of the config tree's ``scenario`` group."""
    return sorted(path.stem for path in (conf_dir() / "scenario").glob("*.yaml"))


USAGE = _USAGE.format(scenarios=", ".join(scenario_names()))


#: Commands that read their own key=value arguments (not through Hydra's command line).
OWN_ARGUMENTS = ("report", "bench", "feasibility", "render", "export")
COMMANDS = ("run", "analyze", *OWN_ARGUMENTS, "completion")
