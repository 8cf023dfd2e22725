"""Static attitude feasibility (report §5.4): does any allocation exist for the load held at rest
at a given (roll, pitch)?

At rest the cables must carry the load's weight and no moment: F_CG = (R_L^T m_l g e_z, 0) in the
load frame (eq. 15, 19). Whether eq. 22's constraints admit *any* null-space term c for that
wrench is a phase-1 problem on the exact (non-linearised) rows h of the run's allocator:

    min s  subject to  h(F_LN + N c) <= s,

solved with SLSQP from several starts (the outward-splayed guess, seeded perturbations of it and
random draws). The attitude is feasible when some start reaches s <= tolerance. This separates
what is geometry (no allocation exists) from what is dynamics or solver (an allocation exists
but the maneuver still fails: the ``+sweep=attitude_limits`` map).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.optimize

from slcli.control.allocation import AllocationGeometry, ConstrainedAllocatorBase
from slcli.files import write_text_atomic
from slcli.model.params import PlantParams
from slcli.model.rotation import euler_to_matrix
from slcli.outputs.figures.common import new_figure, save_figure

#: Rows h(y) <= 0 and dh/dy at a vector y (null-space terms c, and any further unknowns).
RowsFunction = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class FeasibilityPoint:
    roll_deg: float
    pitch_deg: float
    worst_row: float  # least max h over the starts (<= tolerance: feasible) [N or m]
    feasible: bool


def hover_wrench_body(plant: PlantParams, roll_deg: float, pitch_deg: float) -> np.ndarray:
    """F_CG in the load frame for the load at rest at (roll, pitch): its weight, no moment."""
    rotation = euler_to_matrix(math.radians(roll_deg), math.radians(pitch_deg), 0.0)
    weight = np.array([0.0, 0.0, plant.load_mass_kg * plant.gravity_mps2])
    return np.concatenate([rotation.T @ weight, np.zeros(3)])


def least_violation(
    allocator: ConstrainedAllocatorBase,
    wrench_body: np.ndarray,
    offsets_body: np.ndarray,
    starts: int,
    seed: int = 0,
) -> float:
    """The least max h(F) that SLSQP's phase-1 problem reaches from ``starts`` starts."""
    geometry = allocator.geometry
    f_ln = geometry.least_norm(wrench_body)
    rng = np.random.default_rng(seed)
    guesses = allocator.initial_guesses(f_ln)
    scale = max(float(np.linalg.norm(f_ln)), 1e-3)
    while len(guesses) < starts:
        guesses.append(scale * rng.standard_normal(geometry.null_basis.shape[1]))

    def rows(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return allocator.constraint_values(f_ln, c, offsets_body)

    return phase_one(rows, guesses[:starts])[0]


def phase_one(rows: RowsFunction, guesses: list[np.ndarray]) -> tuple[float, np.ndarray]:
    """min s subject to h(y) <= s by SLSQP from each guess y0 in turn, until one reaches
    max h <= 0. Returns (the least max h reached, the y that reaches it)."""

    def constraint(z: np.ndarray) -> np.ndarray:
        return z[-1] - rows(z[:-1])[0]

    def constraint_jacobian(z: np.ndarray) -> np.ndarray:
        jacobian = rows(z[:-1])[1]
        return np.hstack([-jacobian, np.ones((jacobian.shape[0], 1))])

    objective_gradient = np.zeros(guesses[0].size + 1)
    objective_gradient[-1] = 1.0
    best, best_y = math.inf, guesses[0]
    for guess in guesses:
        z0 = np.append(guess, float(rows(guess)[0].max()) + 1.0)
        result = scipy.optimize.minimize(
            lambda z: float(z[-1]),
            z0,
            jac=lambda z: objective_gradient,
            method="SLSQP",
            constraints=[{"type": "ineq", "fun": constraint, "jac": constraint_jacobian}],
            options={"maxiter": 200, "ftol": 1e-10},
        )
        worst = float(rows(result.x[:-1])[0].max())
        if worst < best:
            best, best_y = worst, result.x[:-1]
        if best <= 0.0:
            break
    return best, best_y


def static_map(
    plant: PlantParams,
    allocator: ConstrainedAllocatorBase,
    roll_deg: np.ndarray,
    pitch_deg: np.ndarray,
    starts: int = 12,
) -> list[FeasibilityPoint]:
    """Feasibility of every (roll, pitch) of the grid, yaw 0 (at rest the weight's direction in
    the load frame, hence the problem, does not depend on yaw). Cables attached at the c.g. of
    each quadrotor (the report's team, Table 3)."""
    allocator.reset(AllocationGeometry(plant.load_attachment_m, plant.cable_length_m,
                                       plant.cable_stiffness_Npm))  # fmt: skip
    offsets = np.zeros_like(plant.load_attachment_m)
    tolerance = allocator.feasibility_tolerance
    points = []
    for roll in roll_deg:
        for pitch in pitch_deg:
            wrench = hover_wrench_body(plant, float(roll), float(pitch))
            worst = least_violation(allocator, wrench, offsets, starts)
            points.append(FeasibilityPoint(float(roll), float(pitch), worst, worst <= tolerance))
    return points


def largest_feasible(points: list[FeasibilityPoint], direction: tuple[float, float]) -> float:
    """The largest t with every grid point t * direction (roll, pitch) feasible from t = 0 on."""
    on_ray = sorted(
        (p for p in points if _on_ray(p, direction)),
        key=lambda p: abs(p.roll_deg) + abs(p.pitch_deg),
    )
    largest = 0.0
    for point in on_ray:
        if not point.feasible:
            break
        largest = max(abs(point.roll_deg), abs(point.pitch_deg))
    return largest


def _on_ray(point: FeasibilityPoint, direction: tuple[float, float]) -> bool:
    dr, dp = direction
    t = abs(point.roll_deg) + abs(point.pitch_deg)
    scale = t / (abs(dr) + abs(dp))
    return bool(np.isclose(point.roll_deg, scale * dr) and np.isclose(point.pitch_deg, scale * dp))


def write_static_csv(points: list[FeasibilityPoint], path: Path) -> Path:
    """One row per grid point: roll_deg, pitch_deg, worst_row, feasible."""
    lines = ["roll_deg,pitch_deg,worst_row,feasible"]
    lines += [f"{p.roll_deg:g},{p.pitch_deg:g},{p.worst_row:.6g},{p.feasible}" for p in points]
    write_text_atomic(path, "\n".join(lines) + "\n")
    return path


def plot_feasibility(
    points: list[FeasibilityPoint], out_path: Path, dynamic: pd.DataFrame | None = None
) -> Path:
    """Static map (feasible / not, least violation annotated) and, beside it, the maneuver
    sweep's map (status and max attitude error of ``+sweep=attitude_limits``)."""
    fig = new_figure(5.0, 12.0 if dynamic is not None else 6.5)
    axes = fig.subplots(1, 2 if dynamic is not None else 1, squeeze=False)[0]
    rolls = sorted({p.roll_deg for p in points})
    pitches = sorted({p.pitch_deg for p in points})
    grid = np.full((len(pitches), len(rolls)), np.nan)
    for p in points:
        grid[pitches.index(p.pitch_deg), rolls.index(p.roll_deg)] = 1.0 if p.feasible else 0.0
    ax = axes[0]
    ax.imshow(grid, origin="lower", aspect="auto", cmap="RdYlGn", vmin=0.0, vmax=1.0,
              extent=_extent(rolls, pitches))  # fmt: skip
    ax.set_title("static: a feasible allocation exists at rest\n(green yes, red no)")
    ax.set_xlabel("roll [deg]")
    ax.set_ylabel("pitch [deg]")
    if dynamic is not None:
        ax = axes[1]
        roll_key, pitch_key = "params.final_roll_deg", "params.final_pitch_deg"
        d_rolls = sorted(dynamic[roll_key].unique())
        d_pitches = sorted(dynamic[pitch_key].unique())
        status = np.full((len(d_pitches), len(d_rolls)), np.nan)
        for _, row in dynamic.iterrows():
            r, c = d_pitches.index(row[pitch_key]), d_rolls.index(row[roll_key])
            status[r, c] = 1.0 if row["status"] == "ok" else 0.0
            text = f"{row['att_err_max_deg']:.0f}°" if row["status"] == "ok" else row["status"]
            ax.text(row[roll_key], row[pitch_key], text, ha="center", va="center", fontsize=7)
        ax.imshow(status, origin="lower", aspect="auto", cmap="RdYlGn", vmin=0.0, vmax=1.0,
                  extent=_extent(d_rolls, d_pitches))  # fmt: skip
        ax.set_title("maneuver (+sweep=attitude_limits): status ok green,\n"
                     "labels: max attitude error or status")  # fmt: skip
        ax.set_xlabel("final roll [deg]")
        ax.set_ylabel("final pitch [deg]")
        ok = dynamic["status"] == "ok"
        for mask, marker, label in ((ok, "o", "maneuver ok"), (~ok, "x", "maneuver failed")):
            axes[0].scatter(dynamic.loc[mask, roll_key], dynamic.loc[mask, pitch_key],
                            marker=marker, color="k", s=30, label=label)  # fmt: skip
        axes[0].legend(loc="lower right", fontsize="small")
    return save_figure(fig, out_path, 110)


def _extent(xs: list[float], ys: list[float]) -> tuple[float, float, float, float]:
    """imshow extent that centres each cell on its grid value (uniform grids)."""
    dx = (xs[1] - xs[0]) if len(xs) > 1 else 1.0
    dy = (ys[1] - ys[0]) if len(ys) > 1 else 1.0
    return (xs[0] - dx / 2, xs[-1] + dx / 2, ys[0] - dy / 2, ys[-1] + dy / 2)
