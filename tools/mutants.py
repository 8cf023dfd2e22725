"""Mutation testing with curated operators: does the suite notice a plausible one-line bug?

Each mutant below is one textual edit of the source (``old`` must occur exactly once in
``file``) that a reviewer could plausibly make or miss: a sign, a dropped term, a check switched
off, a wrong constant. For every mutant the script

1. copies the source tree once into ``--work`` (default ``$TMPDIR/slcli-mutants``) and runs the
   union of the selected tests there unmutated (they must pass, or no score is given);
2. applies the edit to the copy, runs only the tests that could kill it (``tests``/``k``), with
   ``-x`` and ``-m "not slow"``, a fresh ``NUMBA_CACHE_DIR`` and bytecode prefix and its own LQR
   gain cache, then restores the file (with its time stamp);
3. counts it *killed* when pytest fails (exit 1) or exceeds ``--timeout``, *survived* when the
   selected tests pass, and reports any other pytest outcome as an error (the session exits 1):
   a collection error must not count as a kill.

Fresh compiled caches: numba's ``cache=True`` keys a cached function on its own file's stamp
only, so a function that inlines a helper from an edited file would load stale machine code.
Each mutant's cache directory is a copy of the unmutated run's cache *without* the entries of the
edited module and of every module that imports it (directly or not): nothing stale can load, and
only what the edit can reach is recompiled (a cold compile of the whole kernel costs ~1 min here).

Why not mutmut or cosmic-ray: both generate hundreds of mutants per file from generic operators,
most of them in logging, formatting or dead-equivalent spots, and neither knows about numba's
cache; on a shared 2-core machine with a ~1-min cold compile that is hours per session.

    python tools/mutants.py                 # every mutant; writes results/mutants/report.md
    python tools/mutants.py --only lqi_integral_sign,cone_loosened
    python tools/mutants.py --list
"""

from __future__ import annotations

import argparse
import ast
import functools
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
print = functools.partial(print, flush=True)  # noqa: A001  (progress shows in a log file)


@dataclass(frozen=True)
class Mutant:
    name: str
    file: str
    old: str
    new: str
    tests: tuple[str, ...]  # test files (missing ones are skipped)
    k: str | None = None  # pytest -k expression within them
    why: str = ""  # the bug it stands for
    tags: tuple[str, ...] = field(default_factory=tuple)


PHYS = "tests/model/test_physics.py"
CTRL = "tests/control/test_control.py"
ORACLE = "tests/control/test_oracles.py"
STATUS = "tests/app/test_status_matrix.py"
SHIPPED = "tests/app/test_shipped_configs.py"
OUTS = "tests/outputs/test_run_outputs.py"
METRICS = "tests/outputs/test_metrics_oracle.py"
CLI = "tests/app/test_cli.py"
REL = "tests/app/test_reliability.py"
TERRAIN = "tests/scenario/test_terrain.py"
TRAJ = "tests/scenario/test_trajectory.py"
MCAP = "tests/outputs/test_mcap_log.py"
FAULTS = "tests/app/test_faults.py"

MUTANTS: tuple[Mutant, ...] = (
    # --- model and disturbance -------------------------------------------------------------
    Mutant(
        "disturbance_force_sign",
        "slcli/model/dynamics.py",
        "total_force = (disturbance[0], disturbance[1], disturbance[2])",
        "total_force = (-disturbance[0], -disturbance[1], -disturbance[2])",
        (PHYS, ORACLE),
        "disturb",
        "the load is pushed the other way",
    ),
    Mutant(
        "disturbance_moment_sign",
        "slcli/model/dynamics.py",
        "(disturbance[3], disturbance[4], disturbance[5])",
        "(-disturbance[3], -disturbance[4], -disturbance[5])",
        (PHYS, ORACLE),
        "disturb",
        "the disturbance moment turns the load the other way",
    ),
    Mutant(
        "disturbance_moment_world_as_body",
        "slcli/model/dynamics.py",
        "total_moment = matTvec(load_rot, (disturbance[3], disturbance[4], disturbance[5]))",
        "total_moment = (disturbance[3], disturbance[4], disturbance[5])",
        (PHYS, ORACLE),
        "disturb",
        "a world-frame moment applied as if in the body frame",
    ),
    Mutant(
        "disturbance_moment_ignored",
        "slcli/scenario/disturbance.py",
        "np.asarray(self.moment_Nm, float)]\n        )\n        response = second_order",
        "0.0 * np.asarray(self.moment_Nm, float)]\n        )\n        response = second_order",
        (TRAJ, ORACLE),
        "disturb or filtered",
        "the configured moment never reaches the load",
    ),
    Mutant(
        "cable_damping_always",
        "slcli/model/cable.py",
        "return spring + damping * stretch_rate_mps if stretch_rate_mps > 0.0 else spring",
        "return spring + damping * stretch_rate_mps",
        (PHYS,),
        "cable or damping",
        "eq. 11 damping while slackening too (may push)",
    ),
    Mutant(
        "while_taut_not_clipped",
        "slcli/model/cable.py",
        "return max(spring + damping * stretch_rate_mps, 0.0)",
        "return spring + damping * stretch_rate_mps",
        (PHYS,),
        "cable or damping",
        "a Kelvin-Voigt cable that pushes",
    ),
    # --- load controller -------------------------------------------------------------------
    Mutant(
        "lqi_integral_sign",
        "slcli/control/lqr.py",
        "wrench[row] -= gain[row, 12 + a] * integral[a]",
        "wrench[row] += gain[row, 12 + a] * integral[a]",
        (CTRL, SHIPPED),
        "lqi or lqr or integral",
        "LQI integral with the wrong sign",
    ),
    Mutant(
        "anti_windup_removed",
        "slcli/control/lqr.py",
        "integral[a] = min(max(integral[a] + error[a] * dt_s, -integral_limit_ms), "
        "integral_limit_ms)",
        "integral[a] = integral[a] + error[a] * dt_s",
        (CTRL, ORACLE),
        "lqr or integral",
        "the position integral's anti-windup removed",
    ),
    Mutant(
        "report_integral_sign",
        "slcli/control/lqr.py",
        "wrench[a] += integral_gain * integral[a]",
        "wrench[a] -= integral_gain * integral[a]",
        (CTRL, SHIPPED),
        "lqr or integral",
        "K_pI integral pushing away from the target",
    ),
    Mutant(
        "drag_feedforward_sign",
        "slcli/control/lqr.py",
        "mass_kg * ref_acceleration[a] + drag_Nspm[a] * ref_velocity[a]",
        "mass_kg * ref_acceleration[a] - drag_Nspm[a] * ref_velocity[a]",
        (CTRL,),
        "lqr or feedforward",
        "eq. 16 drag feed-forward with the wrong sign",
    ),
    Mutant(
        "desired_rate_ignored",
        "slcli/control/lqr.py",
        "error[9 + a] = rate - angular_velocity[a]",
        "error[9 + a] = -angular_velocity[a]",
        (CTRL, ORACLE),
        "lqr or tracking",
        "the reference body rate dropped from eq. 13",
    ),
    Mutant(
        "gain_cache_nan_accepted",
        "slcli/control/gain_cache.py",
        "cached.shape == (b.shape[1], a.shape[0]) and np.isfinite(cached).all()",
        "cached.shape == (b.shape[1], a.shape[0])",
        (ORACLE, CTRL),
        "cache",
        "a NaN gain read back from the cache is used",
    ),
    Mutant(
        "gain_cache_key_ignores_r",
        "slcli/control/gain_cache.py",
        "for matrix in (a, b, q, r):",
        "for matrix in (a, b, q):",
        (CTRL, ORACLE),
        "cache",
        "two designs that differ in R share a cache entry",
    ),
    Mutant(
        "governor_leans_away_from_the_force",
        "slcli/control/wind_rejection.py",
        "    turn = min(angle - limit_rad, max_turn_rad)",
        "    turn = min(limit_rad - angle, max_turn_rad)",
        ("tests/control/test_attitude_governor.py",),
        None,
        "the reference leans away from F_CG: the cables leave the cone sooner",
    ),
    Mutant(
        "governor_lean_uncapped",
        "slcli/control/wind_rejection.py",
        "    turn = min(angle - limit_rad, max_turn_rad)",
        "    turn = angle - limit_rad",
        ("tests/control/test_attitude_governor.py",),
        None,
        "the lean follows every gust's F_CG without a cap",
    ),
    Mutant(
        "governor_limit_not_tightened",
        "slcli/control/wind_rejection.py",
        "np.radians(self.lean_limit_deg) - self.lean_margin * spread_rad",
        "np.radians(self.lean_limit_deg)",
        ("tests/control/test_attitude_governor.py",),
        None,
        "the limit ignores the attitude error's spread (no room for gusts)",
    ),
    Mutant(
        "wind_rejection_state_kept_across_runs",
        "slcli/control/wind_rejection.py",
        "        self._state = None  # a run starts",
        "        pass  # a run starts",
        ("tests/analysis/test_sample_independence.py",),
        None,
        "a study's sample gets the previous sample's spring in its first period",
    ),
    # --- allocation --------------------------------------------------------------------------
    Mutant(
        "cone_loosened",
        "slcli/control/constraints.py",
        "            values[row] = s\n",
        "            values[row] = s - 1.0\n",
        (CTRL, ORACLE),
        "alloc or constraint or cone or bind",
        "cone row loosened by 1 N",
    ),
    Mutant(
        "min_tension_dropped",
        "slcli/control/constraints.py",
        "values[row] = min_tension - magnitude[i]",
        "values[row] = 0.0 - magnitude[i]",
        (CTRL, ORACLE),
        "alloc or constraint or tension or bind",
        "minimum tension dropped from the taut row",
    ),
    Mutant(
        "force_limit_dropped",
        "slcli/control/constraints.py",
        "values[row] = magnitude[i] - max_force",
        "values[row] = magnitude[i] - 10.0 * max_force",
        (CTRL, ORACLE),
        "alloc or constraint or force or bind",
        "force limit 10x too high",
    ),
    Mutant(
        "separation_shrunk",
        "slcli/control/constraints.py",
        "values[row] = safety_distance - dist",
        "values[row] = 0.9 * safety_distance - dist",
        (CTRL, ORACLE),
        "alloc or constraint or separation or bind or hover",
        "separation row 10 % short of d_s",
    ),
    Mutant(
        "stretch_ignored_in_prediction",
        "slcli/control/reach.py",
        "reach = cable_length_m + magnitude / stiffness_Npm",
        "reach = cable_length_m",
        (CTRL, ORACLE, TERRAIN),
        "alloc or constraint or separation or bind",
        "predicted quadrotor positions without the cable stretch",
    ),
    Mutant(
        "no_crossing_off",
        "slcli/control/constraints.py",
        "values[row] = -(e[0] * (positions[i, 0] - positions[j, 0])) - e[1] * (",
        "values[row] = -1.0 + 0.0 * (positions[i, 0] - positions[j, 0]) - 0.0 * (",
        (CTRL, ORACLE),
        "alloc or constraint or cross",
        "the no-crossing rows never bind",
    ),
    Mutant(
        "nan_rows_reported_finite",
        "slcli/control/constraints.py",
        "return worst if finite else math.nan",
        "return worst",
        (CTRL, ORACLE),
        "alloc or constraint or finite",
        "non-finite rows not reported",
    ),
    Mutant(
        "relaxed_never_flagged",
        "slcli/control/allocation.py",
        "if relaxed and self._evaluate(f_ln, candidate, offsets) > self.feasibility_tolerance:",
        "if False:",
        (CTRL, STATUS),
        "elastic or relaxed or infeasible",
        "a least-violating step reported as a normal solve",
    ),
    Mutant(
        "active_set_multiplier_sign_ignored",
        "slcli/control/dense_active_set.py",
        "if multipliers[c] < -KKT_TOLERANCE:",
        "if multipliers[c] < -1e9:",
        ("tests/control/test_dense_active_set.py",),
        None,
        "a guessed row that pulls the point inside accepted (not the QP's solution)",
    ),
    Mutant(
        "active_set_dropped_rows_unchecked",
        "slcli/control/dense_active_set.py",
        "if value > h[r] + KKT_TOLERANCE:",
        "if value > h[r] + 1e9:",
        ("tests/control/test_dense_active_set.py",),
        None,
        "a guess that drops a binding row accepted (its point breaks the row)",
    ),
    # --- terrain clearance -----------------------------------------------------------------
    Mutant(
        "clearance_ground_sign",
        "slcli/control/clearance.py",
        "values[i] = margin - (world[i, 2] - ground[i])",
        "values[i] = margin - (world[i, 2] + ground[i])",
        (TERRAIN, ORACLE),
        "clearance",
        "clearance measured from minus the terrain height",
    ),
    Mutant(
        "clearance_rotation_transposed",
        "slcli/control/clearance.py",
        "s += load_rotation[a, b] * body[b]",
        "s += load_rotation[b, a] * body[b]",
        (TERRAIN, ORACLE),
        "clearance",
        "predicted positions rotated by R^T instead of R",
    ),
    Mutant(
        "feedforward_none_is_load_desired",
        "slcli/control/geometric.py",
        "if gains.feedforward == FEEDFORWARD_NONE:",
        "if gains.feedforward == -12345:",
        (CTRL, SHIPPED),
        "feedforward or geometric",
        "quad_controller.feedforward=none behaves like load_desired",
    ),
    Mutant(
        "quad_drag_feedforward_dropped",
        "slcli/control/geometric.py",
        "add(allocated, mul(drag, v_des))",
        "add(allocated, mul(drag, (0.0, 0.0, 0.0)))",
        (CTRL,),
        "feedforward or geometric",
        "eq. 23 without A v_des",
    ),
    # --- quadrotor model (eq. 6-7, eq. 4) ---------------------------------------------------
    Mutant(
        "cable_offset_torque_sign",
        "slcli/model/quadrotor.py",
        "torque = sub(sub(moment, gyro), cross(attachment, cable_body))",
        "torque = add(sub(moment, gyro), cross(attachment, cable_body))",
        (PHYS, SHIPPED),
        "offset or cable or attachment or trim",
        "the cable's pull on an offset attachment turns the quadrotor the wrong way",
    ),
    Mutant(
        "gyroscopic_term_dropped",
        "slcli/model/quadrotor.py",
        "gyro = cross(omega, mul(inertia, omega))",
        "gyro = (0.0, 0.0, 0.0)",
        (PHYS,),
        "momentum or energy or yaw or spin",
        "eq. 7 without omega x I omega",
    ),
    Mutant(
        "rotor_speed_limit_removed",
        "slcli/model/quadrotor.py",
        "math.sqrt(min(max(w2, 0.0), speed_max * speed_max))",
        "math.sqrt(max(w2, 0.0))",
        (ORACLE, PHYS, CTRL),
        "rotor or thrust or limit or geometric",
        "commanded rotor speeds never saturate at w_max",
    ),
    # --- the run's status ------------------------------------------------------------------
    Mutant(
        "never_infeasible",
        "slcli/sim/period.py",
        "if since_s is None or t_s - since_s < limit_s:",
        "if True:",
        (STATUS, TERRAIN, CTRL),
        "infeasible",
        "a run that can never become infeasible",
    ),
    Mutant(
        "relaxed_not_failing",
        "slcli/sim/period.py",
        "if not (result.failed or result.status == SolveStatus.RELAXED):",
        "if not result.failed:",
        (STATUS, TERRAIN),
        "infeasible",
        "relaxed periods never count as failing",
    ),
    Mutant(
        "position_divergence_off",
        "slcli/sim/period.py",
        "if error <= limit_m:",
        "if error <= 1e9 * limit_m:",
        (STATUS, REL),
        "position_error or diverge",
        "the position-error divergence check switched off",
    ),
    Mutant(
        "overstretch_check_off",
        "slcli/sim/kernel.py",
        "> limits.max_cable_stretch_m:",
        "> 1e9 * limits.max_cable_stretch_m:",
        (STATUS, REL),
        "overstretch or diverge",
        "the overstretch divergence check switched off",
    ),
    Mutant(
        "load_tilt_check_off",
        "slcli/sim/kernel.py",
        "< limits.max_load_tilt_cos:",
        "< -2.0:",
        (STATUS, REL),
        "load_tilt or diverge",
        "the load-tilt divergence check switched off",
    ),
    Mutant(
        "ground_check_off",
        "slcli/sim/kernel.py",
        "if x[POS + 2] < limits.ground_height_m:",
        "if x[POS + 2] < limits.ground_height_m - 1e9:",
        (STATUS, REL, TERRAIN),
        "below or diverge",
        "the load never hits the ground",
    ),
    Mutant(
        "nonfinite_check_off",
        "slcli/sim/kernel.py",
        "    if not finite:\n        return NONFINITE, -1",
        "    if False:\n        return NONFINITE, -1",
        (STATUS, REL),
        "non_finite or diverge",
        "a NaN state is not reported as such",
    ),
    Mutant(
        "kernel_bound_to_any_overload",
        "slcli/sim/kernel.py",
        "compiled: Any = dispatcher.overloads.get(tuple(dispatcher.typeof_pyval(v) for v in args))",
        "compiled: Any = next(iter(dispatcher.overloads.values()), None)",
        ("tests/sim/test_kernel_dispatch.py",),
        None,
        "the kernel's machine code bound without checking the argument types",
    ),
    Mutant(
        "infeasible_exits_0",
        "slcli/app/run.py",
        '"infeasible": EXIT_FAILED_RUN,',
        '"infeasible": EXIT_OK,',
        (STATUS, REL, CLI),
        "infeasible or exit",
        "an infeasible run exits 0",
    ),
    Mutant(  # (the exit of a signalled run is decided by stop.requested: EXIT_CODES'
        # "interrupted" entry is never read, a status is interrupted only when the stop asked)
        "interrupted_exits_0",
        "slcli/app/run.py",
        "return EXIT_INTERRUPTED if stop.requested else EXIT_CODES[outcome.status]",
        "return EXIT_OK if stop.requested else EXIT_CODES[outcome.status]",
        (STATUS, FAULTS, CLI),
        "sig or interrupt",
        "an interrupted run exits 0",
    ),
    Mutant(
        "sigterm_unhandled",
        "slcli/app/run.py",
        "for sig in (signal.SIGINT, signal.SIGTERM):",
        "for sig in (signal.SIGINT,):",
        (STATUS, CLI),
        "sig or interrupt",
        "SIGTERM kills the run without finishing its outputs",
    ),
    Mutant(
        "resume_ignores_hash",
        "slcli/app/run.py",
        'same = summary.get("config_hash") == config_hash(cfg)',
        "same = True",
        (OUTS, REL),
        "resume",
        "resume skips a job whose physics changed",
    ),
    Mutant(
        "resume_skips_interrupted",
        "slcli/app/run.py",
        'summary.get("status") in FINISHED_STATUSES',
        "True",
        (OUTS, REL),
        "resume",
        "resume keeps an interrupted job as done",
    ),
    Mutant(
        "internal_error_exit_1",
        "slcli/app/cli.py",
        'return fail(f"internal error: {error}", EXIT_INTERNAL)',
        'return fail(f"internal error: {error}", 1)',
        (STATUS, CLI),
        "internal or escaping",
        "an internal error exits like a diverged run",
    ),
    Mutant(
        "dt_bound_doubled",
        "slcli/config/validation.py",
        "return min(2.5 / max(rates), 0.005)",
        "return min(5.0 / max(rates), 0.005)",
        (STATUS, CLI, REL),
        "bad or bound",
        "the time-step bound doubled",
    ),
    Mutant(
        "hash_ignores_dt",
        "slcli/config/hashing.py",
        '"resume", "sim.progress", "logging.figures", "logging.table", "logging.video", "analyze",',
        '"resume", "sim.progress", "logging.figures", "logging.table", "logging.video", "analyze", '
        '"sim.dt_s",',
        (OUTS, REL),
        "hash or resume",
        "a physical key left out of the config hash",
    ),
    # --- metrics -----------------------------------------------------------------------------
    Mutant(
        "violation_inverted",
        "slcli/outputs/metrics.py",
        "np.maximum(0.0, safety_distance_m - np.asarray(separation_m, dtype=float))",
        "np.maximum(0.0, np.asarray(separation_m, dtype=float) - safety_distance_m)",
        (METRICS, CLI),
        "metric or summary or sweep",
        "the separation-violation formula inverted",
    ),
    Mutant(
        "settling_one_sample_early",
        "slcli/outputs/metrics.py",
        "return float(t_s[last + 1])",
        "return float(t_s[last])",
        (METRICS,),
        "metric or summary or settling",
        "settling time one sample early",
    ),
    Mutant(
        "slack_time_all_cables",
        "slcli/outputs/metrics.py",
        "slack = np.any(log.cable_tension_N <= 0.0, axis=1)",
        "slack = np.all(log.cable_tension_N <= 0.0, axis=1)",
        (METRICS,),
        "metric or summary or slack",
        "slack time counts only all-slack samples",
    ),
    Mutant(
        "qp_failures_any",
        "slcli/outputs/metrics.py",
        '"qp_failures": int(log.qp_failed.sum()),',
        '"qp_failures": int(log.qp_failed.any()),',
        (METRICS,),
        "metric or summary",
        "QP failures counted as 0/1",
    ),
    Mutant(
        "final_error_second_last",
        "slcli/outputs/metrics.py",
        '"pos_err_final_m": float(pos_err[-1]),',
        '"pos_err_final_m": float(pos_err[-2]),',
        (METRICS, CLI),
        "metric or summary or mcap",
        "final error read one sample early",
    ),
    # --- outputs -----------------------------------------------------------------------------
    Mutant(
        "config_missing_from_mcap",
        "slcli/outputs/mcap/container.py",
        'metadata = {"config": {"yaml": config_yaml}, "run": dict(run_metadata)}',
        'metadata = {"run": dict(run_metadata)}',
        (OUTS, REL, MCAP),
        "mcap or metadata",
        "the resolved config missing from the MCAP metadata",
    ),
    Mutant(
        "part_file_left_on_failure",
        "slcli/files.py",
        "        tmp_path.unlink(missing_ok=True)\n        raise OutputError(final_path, error)",
        "        raise OutputError(final_path, error)",
        (OUTS, MCAP, "tests/outputs/test_figures.py"),
        "fail or write or part",
        "a failed write leaves its temporary file behind",
    ),
)


# ---------------------------------------------------------------------------------------------


def tree_files(root: Path) -> list[str]:
    """Tracked and untracked (not ignored) files of the package, its Hydra plugins, its config,
    its tests and the benchmarks (test_mcap_library reads the library writer of one)."""
    out = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "slcli", "hydra_plugins", "conf",
         "tests", "benchmarks", "pyproject.toml"],
        cwd=root, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    return [line for line in out.splitlines() if (root / line).is_file()]


def copy_tree(root: Path, work: Path) -> None:
    if work.exists():
        shutil.rmtree(work)
    for name in tree_files(root):
        target = work / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / name, target)
    # conf/ as the package data slcli.conf of this copy (else an editable install's finder
    # would point slcli.conf at the original checkout)
    shutil.copytree(work / "conf", work / "slcli" / "conf")


def module_name(path: Path, tree: Path) -> str:
    rel = path.relative_to(tree).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def reverse_dependents(tree: Path, edited: str) -> set[Path]:
    """The edited file and every slcli module that imports it, directly or transitively."""
    files = {module_name(p, tree): p for p in (tree / "slcli").rglob("*.py")}
    imports: dict[str, set[str]] = {}
    for name, path in files.items():
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.add(node.module)
                found.update(f"{node.module}.{a.name}" for a in node.names)
            elif isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
        imports[name] = {m for m in found if m in files}
    target = module_name(tree / edited, tree)
    reached, frontier = {target}, [target]
    while frontier:
        current = frontier.pop()
        for name, deps in imports.items():
            if current in deps and name not in reached:
                reached.add(name)
                frontier.append(name)
    return {files[name] for name in reached}


def prune_cache(cache: Path, sources: set[Path]) -> int:
    """Delete the numba cache entries of functions defined in ``sources``."""
    from numba.core.caching import _CacheLocator

    removed = 0
    for source in sources:
        folder = cache / _CacheLocator.get_suitable_cache_subpath(str(source))
        if folder.is_dir():
            for entry in folder.glob(f"{source.stem}.*"):
                entry.unlink()
                removed += 1
    return removed


def seed_cache(source_work: Path, work: Path) -> None:
    """Copy another work dir's base caches (a second worker over the same sources), moving each
    numba folder to the name this tree's path gives it (numba names folders by a hash of the
    source folder's path; the index inside checks the source file's time stamp and size, which
    the copies keep)."""
    from numba.core.caching import _CacheLocator

    source, target = source_work / "scratch" / "base", work / "scratch" / "base"
    shutil.copytree(source / "gains", target / "gains", dirs_exist_ok=True)
    for py in (work / "tree" / "slcli").rglob("*.py"):
        rel = py.relative_to(work / "tree")
        old = (
            source
            / "numba"
            / _CacheLocator.get_suitable_cache_subpath(str(source_work / "tree" / rel))
        )
        new = target / "numba" / _CacheLocator.get_suitable_cache_subpath(str(py))
        if old.is_dir() and not new.exists():
            shutil.copytree(old, new)


def environment(work: Path, scratch: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        PYTHONPATH=str(work),
        NUMBA_CACHE_DIR=str(scratch / "numba"),
        PYTHONPYCACHEPREFIX=str(scratch / "pyc"),
        SLCLI_CACHE_DIR=str(scratch / "gains"),
        MPLBACKEND="Agg",
    )
    return env


def pytest_args(work: Path, tests: list[str], k: str | None) -> list[str]:
    args = [sys.executable, "-m", "pytest", "-x", "-q", "-m", "not slow", "-p", "no:cacheprovider"]
    if k:
        args += ["-k", k]
    return args + [str(work / t) for t in tests]


def run_pytest(args: list[str], env: dict[str, str], cwd: Path, timeout: float) -> tuple[str, str]:
    """(outcome, tail of the output); outcome is passed, failed, timeout or error:<code>."""
    with subprocess.Popen(
        args, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True,
    ) as proc:  # fmt: skip
        try:
            out, _ = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
            return "timeout", out[-2000:]
    outcome = {0: "passed", 1: "failed", 5: "no tests"}.get(proc.returncode)
    return outcome or f"error:{proc.returncode}", out[-2000:]


def existing(work: Path, tests: tuple[str, ...]) -> list[str]:
    return [t for t in tests if (work / t).exists()]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "slcli-mutants")
    parser.add_argument("--only", default="", help="comma-separated mutant names")
    parser.add_argument("--timeout", type=float, default=900.0)
    parser.add_argument(
        "--report", type=Path, default=ROOT / "results" / "mutants" / "report.md"
    )  # (and report.json beside it; results/ is ignored by git)
    parser.add_argument("--root", type=Path, default=ROOT, help="checkout whose tests to use")
    parser.add_argument("--list", action="store_true")
    parser.add_argument("--skip-baseline", action="store_true")
    parser.add_argument(
        "--seed-cache", type=Path, help="start base/ from another --work's base caches"
    )
    opts = parser.parse_args()
    chosen = [m for m in MUTANTS if not opts.only or m.name in opts.only.split(",")]
    if opts.list:  # (and a check that each edit still applies to the checkout's code)
        stale = 0
        for m in chosen:
            count = (opts.root / m.file).read_text().count(m.old)
            mark = "" if count == 1 else f"  STALE: pattern found {count} times"
            stale += count != 1
            print(f"{m.name:34s} {m.file:32s} {m.why}{mark}")
        return 1 if stale else 0
    names = [m.name for m in MUTANTS]
    if len(set(names)) != len(names):
        raise SystemExit("duplicate mutant names")
    work = opts.work.resolve()
    tree, scratch_root = work / "tree", work / "scratch"
    copy_tree(opts.root.resolve(), tree)
    for m in chosen:
        count = (tree / m.file).read_text().count(m.old)
        if count != 1:
            raise SystemExit(f"{m.name}: pattern found {count} times in {m.file}")

    base = scratch_root / "base"
    if not opts.skip_baseline:  # (skipped: reuse the caches an earlier baseline left in base/)
        shutil.rmtree(base, ignore_errors=True)
    base.mkdir(parents=True, exist_ok=True)
    if opts.seed_cache:
        seed_cache(opts.seed_cache.resolve(), work)
    if not opts.skip_baseline:
        union = sorted({t for m in chosen for t in existing(tree, m.tests)})
        start = time.perf_counter()
        outcome, tail = run_pytest(
            pytest_args(tree, union, None), environment(tree, base), tree, 4 * opts.timeout
        )
        print(f"baseline ({len(union)} files): {outcome} in {time.perf_counter() - start:.0f} s")
        if outcome != "passed":
            print(tail)
            return 2

    results = []
    for m in chosen:
        path = tree / m.file
        pristine = work / "pristine"
        shutil.copy2(path, pristine)
        scratch = scratch_root / m.name
        shutil.rmtree(scratch, ignore_errors=True)
        scratch.mkdir(parents=True)
        for sub in ("numba", "gains"):
            if (base / sub).exists():
                shutil.copytree(base / sub, scratch / sub, dirs_exist_ok=True)
        pruned = prune_cache(scratch / "numba", reverse_dependents(tree, m.file))
        path.write_text(path.read_text().replace(m.old, m.new))
        tests = existing(tree, m.tests)
        start = time.perf_counter()
        try:
            if tests:
                outcome, tail = run_pytest(
                    pytest_args(tree, tests, m.k), environment(tree, scratch), tree, opts.timeout
                )
            else:
                outcome, tail = "no tests", ""
        finally:
            shutil.copy2(pristine, path)
        seconds = time.perf_counter() - start
        verdict = {"failed": "killed", "timeout": "killed", "passed": "survived"}.get(
            outcome, "survived" if outcome == "no tests" else "error"
        )
        results.append(
            dict(name=m.name, file=m.file, verdict=verdict, outcome=outcome,
                 seconds=round(seconds, 1), why=m.why)
        )  # fmt: skip
        print(f"{m.name:34s} {verdict:9s} {outcome:10s} {seconds:6.0f} s (pruned {pruned})")
        if verdict == "error":
            print(tail)
        shutil.rmtree(scratch, ignore_errors=True)

    killed = sum(r["verdict"] == "killed" for r in results)
    errors = [r["name"] for r in results if r["verdict"] == "error"]
    score = 100.0 * killed / max(len(results), 1)
    lines = [
        f"Mutation score: {killed}/{len(results)} killed ({score:.0f} %)",
        "",
        "| mutant | file | verdict | s | bug |",
        "|---|---|---|---|---|",
        *(
            f"| {r['name']} | {r['file']} | {r['verdict']} | {r['seconds']} | {r['why']} |"
            for r in results
        ),  # fmt: skip
    ]
    opts.report.parent.mkdir(parents=True, exist_ok=True)
    opts.report.write_text("\n".join(lines) + "\n")
    (opts.report.with_suffix(".json")).write_text(json.dumps(results, indent=1))
    print(lines[0])
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
