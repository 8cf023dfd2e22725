"""Every shipped config runs: each plugin variant end to end (in-process, short horizons), each
shipped sweep composed and validated at its grid's corners, one of them run through the sweep
machinery (basic launcher: parallelism is not the point), and the §5.3 scenario through its
disturbance with its post-disturbance numbers pinned.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import ChoiceSweep, IntervalSweep, RangeSweep

from slcli.config.build import assemble
from slcli.files import conf_dir
from slcli.outputs.metrics import summarize
from slcli.sim.loop import Outcome, simulate

#: A 0.5-N step along x on the hover from t = 0 (eq. 38 filter).
PUSH_X = [
    "scenario.disturbance._target_=slcli.scenario.disturbance.FilteredStep",
    "+scenario.disturbance.start_time_s=0.0",
    "+scenario.disturbance.force_N=[0.5,0,0]",
]


def _run(compose: Any, *overrides: str) -> Outcome:
    outcome = simulate(assemble(compose(*overrides)))
    assert outcome.status == "ok", (overrides, outcome.status_reason)
    return outcome


def _separations(outcome: Outcome) -> np.ndarray:
    return np.asarray(outcome.log.separation_m)


def test_least_norm_keeps_the_cables_vertical(compose: Any) -> None:
    """Eq. 20 only: at hover the quadrotors sit above their attachment points, so the two front
    ones are 0.4 m apart (Table 3: y = +-0.2 m), far inside d_s (the baseline's known flaw)."""
    outcome = _run(compose, "scenario=hover", "scenario.duration_s=0.5", "allocation=least_norm")
    assert _separations(outcome).min() == pytest.approx(0.4, abs=1e-6)


def test_slsqp_reference_spreads_the_team_to_the_safety_distance(compose: Any) -> None:
    """The exact-constraint reference allocator holds the closest pair at d_s = 1.45 m (to the
    few 0.1 mm the quadrotors move about their allocated positions in 0.5 s)."""
    outcome = _run(compose, "scenario=hover", "scenario.duration_s=0.5", "allocation=slsqp")
    assert _separations(outcome).min() == pytest.approx(1.45, abs=1e-3)


def test_integral_variants_reject_a_constant_push(compose: Any) -> None:
    """A 0.5-N push for 30 s: without an integral the load settles F / K_p = 0.5 / 0.5 = 1 m
    downwind (eq. 36's K_p; 0.99 at 30 s, the slow pole not quite settled); the report's K_pI
    integral brings it to a few cm; the LQI states to under 1 cm (measured 0.037 m, 0.008 m)."""
    final = {}
    for name, controller in (
        ("none", ["load_controller.integral=none"]),
        ("report", []),
        ("lqi", ["load_controller=lqi"]),
    ):
        outcome = _run(compose, "scenario=hover", "scenario.duration_s=30", *PUSH_X, *controller)
        final[name] = outcome.log.position_error_m[-1]
    assert final["none"][0] == pytest.approx(-1.0, abs=0.02)  # desired - actual: pushed +x
    assert 0.02 < final["report"][0] < 0.06
    assert np.linalg.norm(final["lqi"]) < 0.015
    assert final["lqi"].shape == (3,)


def test_lqi_gain_has_the_integral_columns(compose: Any) -> None:
    outcome = _run(compose, "scenario=nominal", "scenario.duration_s=1", "load_controller=lqi")
    assert outcome.lqr_gain is not None and outcome.lqr_gain.shape == (6, 15)


def test_quadrotor_feedforward_matters_in_a_maneuver(compose: Any) -> None:
    """Eq. 23's feed-forward A v_des + m a_des: without it (``feedforward=none``, gravity only)
    the quadrotors lag the §5.1 maneuver and the load's error grows about tenfold (measured RMS
    over 6 s: 0.027 m with it, 0.25 m without)."""
    rms = {}
    for mode in ("load_desired", "none"):
        outcome = _run(
            compose,
            "scenario=nominal",
            "scenario.duration_s=6",
            f"quad_controller.feedforward={mode}",
        )
        error = np.linalg.norm(outcome.log.position_error_m, axis=1)
        rms[mode] = float(np.sqrt(np.mean(error**2)))
    assert rms["load_desired"] < 0.05
    assert rms["none"] > 5 * rms["load_desired"]


@pytest.mark.parametrize(
    "overrides",
    [
        ("scenario=nominal", "scenario.duration_s=2", "load_controller.design_model=physical"),
        ("scenario=hover", "scenario.duration_s=1", "plant.cable.damping=while_taut"),
        ("scenario=terrain_following", "scenario.duration_s=2"),
        ("scenario=terrain_following", "scenario.duration_s=2", "terrain=flat"),
        ("scenario=terrain_following", "scenario.duration_s=2", "terrain=heightmap"),
        ("scenario=terrain_following", "scenario.duration_s=2",
         "scenario.trajectory.lookahead.enabled=true"),
        ("scenario=offset_attachment", "scenario.duration_s=2"),
    ],
)  # fmt: skip
def test_plugin_variant_runs_and_holds_its_cables(compose: Any, overrides: tuple[str, ...]) -> None:
    """Each remaining variant composes, builds and flies: status ok, every cable taut above the
    0.2-N minimum the allocation asks for, the load within 0.1 m of its reference."""
    outcome = _run(compose, *overrides)
    assert np.asarray(outcome.log.cable_tension_N).min() > 0.2
    assert np.linalg.norm(outcome.log.position_error_m, axis=1).max() < 0.1


#: Every option of every config group, found on disk (conf/<group>/*.yaml), so that a new YAML
#: is run as it is added; sweeps and studies have their own tests (below, tests/analysis).
OPTIONS = sorted(
    (path.parent.name, path.stem)
    for path in conf_dir().glob("*/*.yaml")
    if path.parent.name not in ("hydra", "sweep", "study")
)


#: The scenario a group's options are flown in when the default one cannot carry them (a
#: terrain under the nominal maneuver's straight climb).
PARTNER = {"terrain": "scenario=terrain_following"}


@pytest.mark.parametrize(("group", "option"), OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_every_shipped_option_builds_and_flies(compose: Any, group: str, option: str) -> None:
    """Each shipped option composes on the defaults, validates, builds and flies its first
    0.2 s (status ok; the option's own timing, e.g. a fault's, is validated as shipped)."""
    selection = f"+{group}={option}" if group == "experiment" else f"{group}={option}"
    system = assemble(compose(*filter(None, (PARTNER.get(group), selection))))
    system.settings.duration_s = 0.2
    outcome = simulate(system)
    assert outcome.status == "ok", (group, option, outcome.status_reason)


SWEEPS = sorted(p.stem for p in (conf_dir() / "sweep").glob("*.yaml"))
#: What a study job writes to its summary.json (slcli.app.study), for a sweep of studies.
STUDY_SUMMARY_KEYS = {
    "study_samples", "study_failures", "failure_probability", "failure_probability_low",
    "failure_probability_high",
}  # fmt: skip


def _ends(key: str, values: Any) -> list[Any]:
    """The first and last value a swept key takes, as Hydra's override grammar reads it: the
    basic sweeper's lists and ranges, the Optuna sweeper's (tagged) intervals and choices."""
    sweep = OverridesParser.create().parse_override(f"{key}={values}").value()
    if isinstance(sweep, IntervalSweep):
        return [sweep.start, sweep.end]
    if isinstance(sweep, ChoiceSweep):
        return [sweep.list[0], sweep.list[-1]]
    if isinstance(sweep, RangeSweep):
        items = list(np.arange(sweep.start, sweep.stop, sweep.step))
        return [items[0], items[-1]]
    return [sweep]


def _corners(ends: list[tuple[Any, Any]]) -> list[tuple[Any, ...]]:
    """Every corner of a grid of up to three keys; for more keys (tune_lqr has six: 64 corners,
    each an LQR design, 30 s) all first ends, all last ends, and each key alone at its last end
    (every value of every key, k + 2 corners)."""
    if len(ends) <= 3:
        return list(itertools.product(*ends))
    first = tuple(low for low, _ in ends)
    flips = [first[:k] + (ends[k][1],) + first[k + 1 :] for k in range(len(ends))]
    return [first, tuple(high for _, high in ends), *flips]


@pytest.mark.parametrize("name", SWEEPS)
def test_shipped_sweep_composes_and_validates_at_its_corners(
    compose: Any, make_runlog: Any, name: str
) -> None:
    """Each conf/sweep file: its swept keys exist, every corner of its grid composes and builds
    (interpolations resolved, values valid), and its plots name swept keys and summary metrics."""
    spec = yaml.safe_load((conf_dir() / "sweep" / f"{name}.yaml").read_text())
    grid = {key: _ends(key, values) for key, values in spec["hydra"]["sweeper"]["params"].items()}
    assert grid and spec["hydra"]["mode"] == "MULTIRUN"
    for corner in _corners([(values[0], values[-1]) for values in grid.values()]):
        overrides = [f"+sweep={name}", *(f"{k}={v}" for k, v in zip(grid, corner, strict=True))]
        system = assemble(compose(*overrides))
        assert system.settings.duration_s > 0
    summary_keys = set(
        summarize(
            make_runlog(), status="ok", status_reason="", sim_time_s=1.0, wall_time_s=1.0,
            max_thrust_N=1.0, settling_tolerance_m=0.01, lqr_gain=np.zeros((6, 12)), cfg_hash="",
        )
    )  # fmt: skip
    if any("study" in str(entry) for entry in spec.get("defaults", [])):  # a sweep of studies
        summary_keys |= STUDY_SUMMARY_KEYS
    swept = {key.lstrip("+") for key in grid}  # +experiment=...: the table's "experiment"
    for plot in spec.get("sweep_plots", []):
        for key in ("metric", "low", "high"):
            assert key not in plot or plot[key] in summary_keys, plot
        for axis in ("x", "y", "group", "panels"):
            assert axis not in plot or plot[axis] in swept, plot


def test_one_shipped_sweep_runs_with_its_table_and_plot(
    slcli: Any, read_sweep_rows: Any, tmp_path: Path
) -> None:
    """``+sweep=attachment_offsets`` cut to two 2-s jobs (no offset and the largest), in-process
    jobs one after another: both ok, the swept value in each row, its line plot written; the
    offsets barely change the separation (README §5.2: 0.7 % violation)."""
    sweep_dir = tmp_path / "offsets"
    result = slcli(
        "run", "+sweep=attachment_offsets", "hydra/launcher=basic", "params.offset_m=0.0,0.08",
        "params.offset_azimuth_deg=0", "scenario.duration_s=2", f"hydra.sweep.dir={sweep_dir}",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    rows = read_sweep_rows(sweep_dir)
    assert sorted(float(r["params.offset_m"]) for r in rows) == [0.0, 0.08]
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert all(float(r["separation_min_m"]) > 1.4 for r in rows)
    png = sweep_dir / "violation_vs_offset.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def disturbed(compose: Any) -> Outcome:
    """§5.3 up to 40 s: the speed-up to 2 m/s, then 5 s of the (0, 2, -1) N step from 35 s."""
    return _run(compose, "scenario=constant_velocity_disturbance", "scenario.duration_s=40")


#: Pinned from this code at dt = 1 ms (2026-12, commit of this test). Tolerance: 10x the change
#: when dt is halved (measured: 2e-4 m, 2e-4 m, 9e-5 m, 0.004 deg), i.e. what is not physics.
PINNED_53 = {
    "max_error_after_m": (2.9412, 2e-3),
    "error_y_40s_m": (-2.4929, 2e-3),
    "error_z_40s_m": (1.3405, 2e-3),
    "separation_min_after_m": (0.8618, 1e-3),
    "attitude_error_max_after_deg": (23.756, 0.04),
}


def test_constant_velocity_disturbance_through_its_step(disturbed: Outcome) -> None:
    """The step pushes the load along +y and down (errors are desired - actual), the soft LQR
    (K_p = 0.5 N/m) lets it drift metres before the integral acts, the team closes to 0.86 m
    (the README's §5.3 minimum separation): pinned values with their tolerances."""
    log = disturbed.log
    t = np.asarray(log.t_s)
    after = t >= 35.0
    error = np.asarray(log.position_error_m)
    measured = {
        "max_error_after_m": float(np.linalg.norm(error[after], axis=1).max()),
        "error_y_40s_m": float(error[-1, 1]),
        "error_z_40s_m": float(error[-1, 2]),
        "separation_min_after_m": float(np.asarray(log.separation_m)[after].min()),
        "attitude_error_max_after_deg": float(np.degrees(log.attitude_error_rad[after].max())),
    }
    for key, (value, tolerance) in PINNED_53.items():
        assert measured[key] == pytest.approx(value, abs=tolerance), (key, measured[key])
    before = t < 35.0  # the disturbance is what moves it: before, within 0.4 m (speed-up lag)
    assert np.linalg.norm(error[before], axis=1).max() < 0.4
    i0, i1 = np.searchsorted(t, 35.0), np.searchsorted(t, 35.3)
    kick = np.asarray(log.load_velocity_mps)[i1] - np.asarray(log.load_velocity_mps)[i0]
    assert kick[1] > 0.5 and kick[2] < 0 and abs(kick[0]) < 0.2  # along (0, 2, -1) N
