"""Every figure slcli writes, drawn from realistic data and checked for readability
(:mod:`tests.figure_checks`): no text on text, no legend on a data line, a unit on every
numeric axis, no squashed 3-D view. The run figures come from real runs of the report's three
scenarios (report Figs. 2-13 are these), a fault and two terrain runs (a DEM's)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from slcli.analysis.feasibility import FeasibilityPoint, plot_feasibility
from slcli.analysis.mode_records import KickValidation, Mode
from slcli.analysis.modes_plots import plot_kick, plot_pole_map, plot_root_locus
from slcli.analysis.robust_tuning import ROBUST_OBJECTIVES, plot_robust_front, robust_front
from slcli.analysis.study_plots import plot_cdfs, plot_failure_vs
from slcli.analysis.sweep_plots import plot_sweep_heatmap, plot_sweep_line, plot_sweep_panels
from slcli.analysis.tuning import OBJECTIVES, plot_pareto
from slcli.config.build import assemble
from slcli.outputs.figures.workers import draw_figures
from slcli.sim.loop import simulate
from tests.figure_checks import checked_savefig

RUN_FIGURES = {"states.png", "errors.png", "forces_separation.png", "trajectory_3d.png"}
TERRAIN_FIGURES = {"terrain_profile.png", "terrain_3d.png"}


def assert_readable(found: dict[str, list[str]], expected: set[str]) -> None:
    assert set(found) == expected
    problems = [
        f"{name}: {problem}" for name, found_here in found.items() for problem in found_here
    ]
    assert not problems, "\n".join(problems)


@pytest.mark.slow
@pytest.mark.parametrize(
    "scenario",
    ["nominal", "offset_attachment", "constant_velocity_disturbance", "quad_failure",
     "terrain_following", "terrain_following_real"],
)  # fmt: skip
def test_run_figures_are_readable(scenario: str, compose: Any, tmp_path: Path) -> None:
    """The whole scenario as shipped (the report's Figs. 2-13 are the first three)."""
    outcome = simulate(assemble(compose(f"scenario={scenario}")))
    assert outcome.status == "ok", outcome.status_reason
    with checked_savefig() as found:
        draw_figures(outcome.log, tmp_path)
    terrain = TERRAIN_FIGURES if outcome.log.terrain is not None else set()
    assert_readable(found, RUN_FIGURES | terrain)


@pytest.fixture
def sweep_table() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "plant.load.mass_kg": [0.5, 1.0, 1.5, 2.0] * 2,
            "plant.n_quadrotors": [3] * 4 + [4] * 4,
            "pos_err_rms_m": [0.01, 0.02, np.nan, 0.04, 0.015, 0.025, 0.035, 0.3],
            "status": ["ok", "ok", "diverged", "ok", "ok", "ok", "ok", "infeasible"],
        }
    )


def test_sweep_plots_are_readable(sweep_table: pd.DataFrame, tmp_path: Path) -> None:
    mass, n, metric = "plant.load.mass_kg", "plant.n_quadrotors", "pos_err_rms_m"
    categories = pd.DataFrame(
        {"scenario": ["hover", "nominal", "offset_attachment"], metric: [0.01, 0.03, 0.02]}
    )
    failed = pd.DataFrame({mass: [1.0, 2.0], metric: [np.nan, np.nan], "status": ["diverged"] * 2})
    with checked_savefig() as found:
        plot_sweep_line(sweep_table, mass, metric, tmp_path / "line.png")
        plot_sweep_line(sweep_table, mass, metric, tmp_path / "grouped.png", group=n)
        plot_sweep_line(categories, "scenario", metric, tmp_path / "categories.png")
        plot_sweep_line(failed, mass, metric, tmp_path / "failed.png")
        plot_sweep_heatmap(sweep_table, mass, n, metric, tmp_path / "heat.png")
        plot_sweep_heatmap(failed.assign(b=[1, 2]), mass, "b", metric, tmp_path / "nan.png")
    assert_readable(
        found,
        {"line.png", "grouped.png", "categories.png", "failed.png", "heat.png", "nan.png"},
    )


def test_sweep_panels_are_readable(tmp_path: Path) -> None:
    """+sweep=wind_envelope's figure: a panel per turbulence, a line per design, intervals."""
    speeds, designs, w20 = [0, 3, 6, 9, 12], ["report_design", "tuned", "wind_robust"], [0, 7.716]
    rows = [(v, d, w) for w in w20 for d in designs for v in speeds]
    p = np.linspace(0.0, 1.0, len(rows))
    table = pd.DataFrame(
        {
            "params.wind_speed_mps": [r[0] for r in rows],
            "experiment": [r[1] for r in rows],
            "wind.wind_at_6m_mps": [r[2] for r in rows],
            "failure_probability": p,
            "failure_probability_low": np.maximum(p - 0.2, 0.0),
            "failure_probability_high": np.minimum(p + 0.2, 1.0),
        }
    )
    with checked_savefig() as found:
        plot_sweep_panels(
            table, "params.wind_speed_mps", "failure_probability", tmp_path / "panels.png",
            panels="wind.wind_at_6m_mps", group="experiment",
            interval=("failure_probability_low", "failure_probability_high"),
            title="P(failure), 95 % Wilson, vs mean wind speed [m/s]; panels: W_20 [m/s]",
        )  # fmt: skip
    assert_readable(found, {"panels.png"})


def test_study_plots_are_readable(tmp_path: Path) -> None:
    """A 200-sample study: k/k_nominal and the load mass drawn, failures at low lift."""
    rng = np.random.default_rng(3)
    lift = rng.normal(1.0, 0.05, 200)
    mass = rng.normal(0.4, 0.02, 200)
    separation = 1.45 - 4.0 * np.clip(0.97 - lift, 0.0, None) + rng.normal(0, 0.01, 200)
    table = pd.DataFrame(
        {
            "sample": np.arange(200),
            "failed": separation < 1.35,
            "draw:lift_constant": lift,
            "draw:load_mass_kg": mass,
            "separation_min_m": separation,
            "pos_err_max_m": rng.gamma(2.0, 0.05, 200),
            "att_err_max_deg": rng.gamma(2.0, 1.0, 200),
            "cable_tension_max_N": rng.normal(2.0, 0.1, 200),
            "thrust_ratio_max": rng.normal(0.6, 0.02, 200),
            "wind_speed_rms_mps": np.zeros(200),
        }
    )
    metrics = [c for c in table.columns if c not in ("sample", "failed") and ":" not in c]
    with checked_savefig() as found:
        plot_cdfs(table, metrics, tmp_path / "study_cdfs.png")
        plot_failure_vs(table, "draw:lift_constant", "separation_min_m", tmp_path / "lift.png")
        plot_failure_vs(table, "draw:load_mass_kg", None, tmp_path / "mass.png")
    assert_readable(found, {"study_cdfs.png", "lift.png", "mass.png"})


def _modes() -> list[Mode]:
    """Closed-loop modes over the range ``slcli analyze`` finds (slow load swing to fast rotor)."""
    eigenvalues = [-0.05 + 0.6j, -0.3 + 2.5j, -1.5 + 6.0j, -4.0 + 0.0j, -30.0 + 80.0j, 0.02 + 1.2j]
    modes = []
    for lam in eigenvalues:
        omega = abs(lam)
        modes.append(
            Mode(
                discrete=complex(np.exp(lam * 0.05)),
                continuous=lam,
                frequency_hz=abs(lam.imag) / (2 * math.pi),
                natural_frequency_hz=omega / (2 * math.pi),
                damping_ratio=-lam.real / omega,
                time_constant_s=1.0 / -lam.real if lam.real < 0 else math.inf,
                dominant_states=[("load.pos_x", 0.8)],
                right=np.zeros(2),
                left=np.zeros(2),
            )  # fmt: skip
        )
    return sorted(modes, key=lambda m: m.damping_ratio)


def test_modes_plots_are_readable(tmp_path: Path) -> None:
    t = np.linspace(0.0, 10.0, 501)
    response = 0.1 * np.exp(-0.3 * t) * np.cos(2 * math.pi * 0.4 * t)
    kick = KickValidation(
        state="load.pos_x_m", kick_size=0.1, duration_s=10.0, linear_frequency_hz=0.4,
        nonlinear_frequency_hz=0.41, linear_decay_per_s=0.3, nonlinear_decay_per_s=0.31,
        frequency_error=0.02, decay_error=0.03, relaxed_periods=0, t_s=t, signal=response,
        prediction=response * 1.02, tolerance=0.1,
    )  # fmt: skip
    sweep_dir = tmp_path / "sweep"
    scales = [1.0, 3.0, 10.0, 30.0]
    for job, scale in enumerate(scales):
        modes = [{"eigenvalue": [m.continuous.real * scale, m.continuous.imag]} for m in _modes()]
        (sweep_dir / str(job)).mkdir(parents=True)
        (sweep_dir / str(job) / "modes.json").write_text(json.dumps({"modes": modes}))
    table = pd.DataFrame({"job": range(4), "load_controller.q_scale": scales})
    with checked_savefig() as found:
        plot_pole_map(_modes(), tmp_path / "poles.png", title="hover: closed-loop modes")
        plot_kick(kick, tmp_path / "kick.png")
        plot_root_locus(sweep_dir, table, tmp_path / "root_locus.png")
    assert_readable(found, {"poles.png", "kick.png", "root_locus.png"})


def test_feasibility_map_is_readable(tmp_path: Path) -> None:
    angles = np.arange(-40.0, 41.0, 10.0)
    points = [
        FeasibilityPoint(r, p, abs(r) + abs(p) - 50.0, abs(r) + abs(p) < 50.0)
        for r in angles
        for p in angles
    ]
    grid = [(r, p) for r in (-30.0, 0.0, 30.0) for p in (-30.0, 0.0, 30.0)]
    dynamic = pd.DataFrame(
        {
            "params.final_roll_deg": [r for r, _ in grid],
            "params.final_pitch_deg": [p for _, p in grid],
            "status": ["ok" if abs(r) + abs(p) < 50 else "infeasible" for r, p in grid],
            "att_err_max_deg": [2.0 + abs(r) / 10 for r, _ in grid],
        }
    )
    with checked_savefig() as found:
        plot_feasibility(points, tmp_path / "static.png")
        plot_feasibility(points, tmp_path / "feasibility.png", dynamic)
    assert_readable(found, {"static.png", "feasibility.png"})


def test_tuning_front_is_readable(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    table = pd.DataFrame(
        {
            OBJECTIVES[0]: rng.lognormal(0.0, 1.0, 60),
            OBJECTIVES[1]: rng.uniform(10.0, 70.0, 60),
            OBJECTIVES[2]: rng.uniform(1.0, 20.0, 60),
            "status": ["ok"] * 55 + ["diverged"] * 5,
        }
    )
    reference = {OBJECTIVES[0]: 9.24, OBJECTIVES[1]: 40.6, OBJECTIVES[2]: 5.0}
    chosen = {OBJECTIVES[0]: 0.143, OBJECTIVES[1]: 45.0, OBJECTIVES[2]: 6.0}
    with checked_savefig() as found:
        plot_pareto(table, reference, tmp_path / "pareto.png", chosen=chosen)
    assert_readable(found, {"pareto.png"})


def test_robust_tuning_front_is_readable(tmp_path: Path) -> None:
    """The shape of the measured study: most trials at the failed samples' 90° tail."""
    rng = np.random.default_rng(6)
    failure = rng.choice([0.1875, 0.25, 0.3125, 0.375, 0.5, 1.0], 24)
    table = pd.DataFrame(
        {
            ROBUST_OBJECTIVES[0]: failure,
            ROBUST_OBJECTIVES[1]: np.where(failure < 0.25, rng.uniform(70.0, 80.0, 24), 90.0),
            "status": ["ok"] * 24,
        }
    )
    start = {ROBUST_OBJECTIVES[0]: 0.375, ROBUST_OBJECTIVES[1]: 90.0}
    with checked_savefig() as found:
        plot_robust_front(table, robust_front(table), start, tmp_path / "robust_pareto.png")
    assert_readable(found, {"robust_pareto.png"})


def test_the_checks_find_each_kind_of_problem() -> None:
    """A figure with every fault the checks look for, each reported; its mended copy is clean."""
    from matplotlib.figure import Figure

    from tests.figure_checks import figure_problems

    def draw(broken: bool) -> Figure:
        fig = Figure(figsize=(4.0, 3.0), layout="constrained")
        ax = fig.add_subplot()
        x = np.linspace(0.0, 1.0, 50)
        ax.plot(x, np.full_like(x, 0.95 if broken else 0.2), label="flat")
        ax.set_xticks([0.0, 0.01, 0.02] if broken else [0.0, 0.5, 1.0])
        ax.set_xlabel("time" if broken else "time [s]")
        ax.set_ylabel("height [m]")
        ax.set_ylim(0.0, 1.0)
        ax.legend(loc="upper left")
        if broken:
            fig.text(0.9, 0.5, "a note that runs past the edge")
        return fig

    problems = figure_problems(draw(broken=True))
    assert any("'0.01' overlaps '0.02'" in p for p in problems), problems
    assert any("legend 'flat' covers the line 'flat'" in p for p in problems), problems
    assert any("'time' (ticks 0.00...) names no [unit]" in p for p in problems), problems
    assert any("'a note that runs past the edge' is cut off" in p for p in problems), problems
    assert figure_problems(draw(broken=False)) == []
    strip = Figure(figsize=(6.0, 5.0))
    view = strip.add_subplot(projection="3d")
    view.set_box_aspect((1.0, 0.03, 0.03))  # 140 m along x, 4 m across, at true scale
    assert any("the data box fills" in p for p in figure_problems(strip))
