"""Force allocation: split the load wrench F_CG between the cables (report §3.2, eq. 17-22).

Everything here works in the load body frame, where the geometry matrix G (eq. 18-19) is
constant. The cable forces are F = F_LN + N c (eq. 21) with F_LN the least-norm split (eq. 20)
and N an orthonormal basis of null(G), so ||F||^2 = ||F_LN||^2 + ||c||^2 and eq. 22 becomes
"min ||c||^2 subject to h(F_LN + N c) <= 0". The constraints of §3.2 are:

* separation: predicted quadrotor positions at least d_s apart (every pair);
* no crossing: each pair keeps the order of its attachment points (excludes the tangled family of
  local minima in which quadrotor 1, attached at +y, flies at -y);
* taut cables: |F_i| >= T_min;
* force limit: |F_i| <= F_max;
* cone: F_i within alpha_max of the load z axis (a polygon inscribed in the cone: exactly linear).
* optional extra block (``AllocationGeometry.extra_rows``, :class:`ExtraRows`), absent unless a
  run has terrain: quadrotor clearance above the terrain
  (:class:`slcli.control.clearance.ClearanceRows`).

The predicted position of quadrotor i relative to the load c.g. is
P_i = rho_i + (l_i + |F_i| / K_s) F_i / |F_i| - o_i, with o_i its cable offset R_q,i rotated into
the load frame (:func:`slcli.control.reach.predicted_position`); the rows and their Jacobians
are :func:`slcli.control.constraints.constraint_rows`. The non-convex rows are
linearised and solved as a sequence of QPs with PIQP, with a trust region and a warm start from
the previous period.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from enum import IntEnum
from itertools import combinations
from typing import Annotated, ClassVar, Literal, Protocol

import numpy as np
import piqp
import scipy.linalg

from slcli.control.capabilities import Capability
from slcli.control.constraints import (
    ConstraintLimits,
    cone_polygon,
    constraint_count,
    constraint_rows,
)
from slcli.control.dense_active_set import equality_qp_point
from slcli.control.reach import predicted_position
from slcli.rules import NON_NEGATIVE, POSITIVE, Range


class SolveStatus(IntEnum):
    SOLVED = 0
    MAX_ITERATIONS = 1  # QPs solved, SQP not converged within the period's iterations (accepted)
    INFEASIBLE = 2  # fallback to the last feasible allocation
    NUMERICAL_ERROR = 3  # fallback to the last feasible allocation
    RELAXED = 4  # linearised constraints could not all be met: least-violating step used


@dataclass
class AllocationResult:
    forces_body_N: np.ndarray  # (n, 3), load body frame
    status: SolveStatus = SolveStatus.SOLVED
    iterations: int = 0
    solve_time_us: float = 0.0
    extra_active: int = 0  # binding rows of the optional extra block (terrain clearance)

    @property
    def failed(self) -> bool:
        return self.status in (SolveStatus.INFEASIBLE, SolveStatus.NUMERICAL_ERROR)


def geometry_matrix(load_attachment_m: np.ndarray) -> np.ndarray:
    """Eq. 18-19: G = [G_1 ... G_n] with G_i = [I; hat(rho_i)] (6 x 3n)."""
    n = load_attachment_m.shape[0]
    g = np.zeros((6, 3 * n))
    for i, (x, y, z) in enumerate(load_attachment_m):
        g[0:3, 3 * i : 3 * i + 3] = np.eye(3)
        g[3:6, 3 * i : 3 * i + 3] = [[0, -z, y], [z, 0, -x], [-y, x, 0]]
    return g


@dataclass
class AllocationGeometry:
    """What the allocation needs to know of the team, fixed for a run (load body frame)."""

    load_attachment_m: np.ndarray  # (n, 3)
    cable_length_m: np.ndarray  # (n,)
    cable_stiffness_Npm: float
    extra_rows: int = 0  # size of an optional extra row block (ExtraRows), 0: none
    min_tension_N: float | None = None  # this team's taut bound T_min; None: the allocator's

    def __post_init__(self) -> None:
        self.n = self.load_attachment_m.shape[0]
        self.g = geometry_matrix(self.load_attachment_m)
        if np.linalg.matrix_rank(self.g) < 6:
            raise ValueError(
                "plant.team.load_attachment_m: attachment points are collinear, "
                "the cables cannot produce every moment (G has rank < 6)"
            )
        self.g_pinv = self.g.T @ np.linalg.inv(self.g @ self.g.T)  # eq. 20
        self.null_basis = scipy.linalg.null_space(self.g)  # G_Null of eq. 21, orthonormal
        self.pairs = np.array(list(combinations(range(self.n), 2)), dtype=np.int64)
        diff = self.load_attachment_m[self.pairs[:, 0]] - self.load_attachment_m[self.pairs[:, 1]]
        diff[:, 2] = 0.0
        length = np.linalg.norm(diff, axis=1)
        self.order_directions = np.where(
            length[:, None] > 1e-9, diff / np.maximum(length, 1e-12)[:, None], 0.0
        )

    def least_norm(self, wrench_body: np.ndarray) -> np.ndarray:
        """Eq. 20 as a flat (3n,) vector."""
        return self.g_pinv @ wrench_body

    def predicted_positions(
        self, forces_body: np.ndarray, quad_offsets_body: np.ndarray
    ) -> np.ndarray:
        """P_i of the module docstring for forces (n, 3): quadrotor c.g. relative to the load."""
        return np.array(
            [
                predicted_position(
                    tuple(rho), tuple(force), tuple(offset), length, self.cable_stiffness_Npm
                )[0]
                for rho, force, offset, length in zip(
                    self.load_attachment_m,
                    forces_body,
                    quad_offsets_body,
                    self.cable_length_m,
                    strict=True,
                )
            ]
        )


class ExtraRows(Protocol):
    """An optional block of ``geometry.extra_rows`` more rows h(F) <= 0, appended after the
    rows of :func:`constraint_rows` (terrain clearance:
    :class:`slcli.control.clearance.ClearanceRows`)."""

    def evaluate(
        self,
        forces: np.ndarray,
        offsets: np.ndarray,
        geometry: AllocationGeometry,
        values: np.ndarray,
        jacobian: np.ndarray,
    ) -> None:
        """Write the block's h(F) into ``values`` and dh/dF into ``jacobian`` (its rows only)."""
        ...

    def active(self, values: np.ndarray) -> int:
        """How many of the block's rows bind at ``values``."""
        ...


@dataclass
class LeastNormAllocator:
    """Eq. 20 only: no constraints (quadrotors may collide; a baseline)."""

    model_offsets: bool = True  # (the split ignores them; the hover trim reads the switch)
    capabilities: ClassVar[frozenset[Capability]] = frozenset()

    @property
    def safety_distance_m(self) -> float:
        """No separation is kept."""
        return 0.0

    @property
    def geometry(self) -> AllocationGeometry:
        return self._geometry

    def reset(self, geometry: AllocationGeometry) -> None:
        self._geometry = geometry

    def warm_start(self, forces_body_N: np.ndarray) -> None:
        """Nothing to continue from: eq. 20 has no state."""

    def allocate(
        self,
        wrench_body: np.ndarray,
        quad_offsets_body: np.ndarray,
        extra: ExtraRows | None = None,
    ) -> AllocationResult:
        start = time.perf_counter()
        forces = self._geometry.least_norm(wrench_body).reshape(-1, 3)
        return AllocationResult(forces, solve_time_us=(time.perf_counter() - start) * 1e6)


@dataclass
class ConstrainedAllocatorBase:
    """Shared settings and state of the eq. 22 allocators."""

    safety_distance_m: Annotated[float, NON_NEGATIVE] = 1.45
    #: the separation rows keep d_s + this margin [m] between the predicted positions, so that
    #: the quadrotors' lag behind them (a wind's transients) stays clear of d_s, which the run's
    #: metrics still measure against
    separation_margin_m: Annotated[float, NON_NEGATIVE] = 0.0
    min_tension_N: Annotated[float, NON_NEGATIVE] = 0.2
    max_force_N: Annotated[float, POSITIVE] = 6.0
    cone_half_angle_deg: Annotated[float, Range(0.0, 90.0, low_open=True, high_open=True)] = 45.0
    cone_faces: Annotated[int, Range(3)] = 8
    initial_splay_deg: Annotated[float, Range(0.0, 90.0, high_open=True)] = 15.0
    initial_starts: Annotated[int, Range(1)] = 4  # first solve: splayed guess + perturbed copies
    seed: Annotated[int, NON_NEGATIVE] = 0
    feasibility_tolerance: Annotated[float, POSITIVE] = 1e-4
    model_offsets: bool = True
    capabilities: ClassVar[frozenset[Capability]] = frozenset({Capability.CONSTRAINT_ROWS})
    _c: np.ndarray = field(init=False, repr=False, default_factory=lambda: np.zeros(0))

    @property
    def geometry(self) -> AllocationGeometry:
        return self._geometry

    def _limits(self) -> ConstraintLimits:
        return ConstraintLimits(
            self.safety_distance_m + self.separation_margin_m,
            self.min_tension_N,
            self.max_force_N,
            cone_polygon(self.cone_half_angle_deg, self.cone_faces),
        )

    def _setup_common(self, geometry: AllocationGeometry) -> None:
        self._geometry = geometry
        self._limits_cache = self._limits()
        if geometry.min_tension_N is not None:  # a team rebuilt after a fault
            self._limits_cache = replace(self._limits_cache, min_tension_N=geometry.min_tension_N)
        base = constraint_count(geometry.n, self.cone_faces)
        rows = base + geometry.extra_rows
        self._c = np.zeros(geometry.null_basis.shape[1])
        self._values = np.zeros(rows)
        self._jacobian = np.zeros((rows, 3 * geometry.n))
        # dh/dc, in PIQP's (column-major) layout, so that handing it over copies nothing
        self._nullspace_jacobian = np.zeros((rows, self._c.size), order="F")
        self._base_rows = (
            self._values[:base],
            self._jacobian[:base],
            self._nullspace_jacobian[:base],
        )
        self._extra_rows = (
            self._values[base:],
            self._jacobian[base:],
            self._nullspace_jacobian[base:],
        )
        self._started = False
        self._extra: ExtraRows | None = None
        self._no_offsets = np.zeros((geometry.n, 3))

    def warm_start(self, forces_body_N: np.ndarray) -> None:
        """Null-space coordinates of the given forces, c = N^T F (F_LN = G^+ G F lies in the
        row space of G, orthogonal to null(G)); the next solve starts there."""
        self._c = self._geometry.null_basis.T @ np.ravel(forces_body_N)
        self._started = True

    def _evaluate(self, f_ln: np.ndarray, c: np.ndarray, offsets: np.ndarray) -> float:
        """The rows h at F = F_LN + N c with dh/dF and dh/dc (into ``_values``, ``_jacobian``,
        ``_nullspace_jacobian``); returns max h, NaN if anything is not finite."""
        geo, lim = self._geometry, self._limits_cache
        worst = constraint_rows(
            f_ln,
            c,
            geo.null_basis,
            geo.load_attachment_m,
            offsets,
            geo.cable_length_m,
            geo.cable_stiffness_Npm,
            geo.pairs,
            geo.order_directions,
            lim.safety_distance_m,
            lim.min_tension_N,
            lim.max_force_N,
            lim.cone_normals,
            *self._base_rows,
        )
        if geo.extra_rows and math.isfinite(worst):
            values, _, nullspace_jacobian = self._extra_rows
            self._evaluate_extra(self.forces_from(f_ln, c), offsets)
            extra_worst = float(values.max())
            if not math.isfinite(extra_worst + float(nullspace_jacobian.sum())):
                return math.nan
            worst = max(worst, extra_worst)
        return worst

    def _evaluate_extra(self, forces: np.ndarray, offsets: np.ndarray) -> None:
        """The optional extra block (inactive rows when this allocation has no ``extra``)."""
        values, jacobian, nullspace_jacobian = self._extra_rows
        if self._extra is None:
            values[:] = -1.0
            jacobian[:, :] = 0.0
        else:
            self._extra.evaluate(forces, offsets, self._geometry, values, jacobian)
        np.matmul(jacobian, self._geometry.null_basis, out=nullspace_jacobian)

    def reset(self, geometry: AllocationGeometry) -> None:
        """Set up for a team (:meth:`_setup_common` plus the allocator's own solver state)."""
        raise NotImplementedError

    def _solve(self, f_ln: np.ndarray, offsets: np.ndarray) -> tuple[SolveStatus, np.ndarray, int]:
        """(status, null-space coordinates c, iterations) for the least-norm split ``f_ln``."""
        raise NotImplementedError

    def allocate(
        self,
        wrench_body: np.ndarray,
        quad_offsets_body: np.ndarray,
        extra: ExtraRows | None = None,
    ) -> AllocationResult:
        """Eq. 21-22 for a load wrench in the body frame; on failure the last feasible null-space
        term is kept (the least-norm split before any feasible solve)."""
        start = time.perf_counter()
        self._extra = extra
        if not self.model_offsets:
            quad_offsets_body = self._no_offsets
        f_ln = self._geometry.least_norm(wrench_body)
        if not math.isfinite(float(f_ln.sum())):  # a sum is finite only if every entry is
            forces = np.full((self._geometry.n, 3), np.nan)
            return AllocationResult(forces, SolveStatus.NUMERICAL_ERROR, 0, 0.0)
        status, candidate, iterations = self._solve(f_ln, quad_offsets_body)
        if status != SolveStatus.INFEASIBLE:
            self._c = candidate
            self._started = True
        elif not self._started:
            self._c = np.zeros_like(self._c)
        flat = self.forces_from(f_ln, self._c)
        active = self._extra_active(flat, quad_offsets_body)
        elapsed = (time.perf_counter() - start) * 1e6
        return AllocationResult(flat.reshape(-1, 3), status, iterations, elapsed, active)

    def _extra_active(self, forces: np.ndarray, offsets: np.ndarray) -> int:
        """Binding rows of the extra block at ``forces`` (0 without one)."""
        if self._extra is None or not self._geometry.extra_rows:
            return 0
        self._evaluate_extra(forces, offsets)
        return self._extra.active(self._extra_rows[0])

    def initial_guesses(self, f_ln: np.ndarray) -> list[np.ndarray]:
        """Starts of the first solve: the outward-splayed guess, then seeded perturbations of it
        (a symmetric team can sit on a saddle of eq. 22; a perturbed start rolls off it)."""
        base = self.splayed_start(f_ln)
        rng = np.random.default_rng(self.seed)
        scale = 0.1 * max(float(np.linalg.norm(f_ln)) / max(self._geometry.n, 1), 1e-3)
        return [base] + [
            base + scale * rng.standard_normal(base.size) for _ in range(self.initial_starts - 1)
        ]

    def splayed_start(self, f_ln: np.ndarray) -> np.ndarray:
        """Null-space coordinates of an outward-splayed guess: each cable leans away from the
        load centre by ``initial_splay_deg`` (selects the uncrossed family of local minima)."""
        geo = self._geometry
        forces = f_ln.reshape(-1, 3)
        outward = geo.load_attachment_m.copy()
        outward[:, 2] = 0.0
        outward /= np.maximum(np.linalg.norm(outward, axis=1, keepdims=True), 1e-9)
        direction = np.array([0.0, 0.0, 1.0]) + math.tan(math.radians(self.initial_splay_deg)) * (
            outward
        )
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        guess = np.linalg.norm(forces, axis=1, keepdims=True) * direction
        return geo.null_basis.T @ (guess.ravel() - f_ln)

    @property
    def solution(self) -> np.ndarray:
        """The null-space coordinates c of the last allocation (the next solve's warm start)."""
        return self._c.copy()

    def forces_from(self, f_ln: np.ndarray, c: np.ndarray) -> np.ndarray:
        return f_ln + self._geometry.null_basis @ c

    def constraint_values(
        self, f_ln: np.ndarray, c: np.ndarray, offsets: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the exact rows h(F_LN + N c) and of dh/dc (after :meth:`reset`)."""
        self._evaluate(f_ln, c, offsets)
        return self._values.copy(), np.array(self._nullspace_jacobian)

    def max_violation(self, forces: np.ndarray, offsets: np.ndarray) -> float:
        """Largest h(F) of the exact (non-linearised) constraints at flat forces F."""
        return self._evaluate(forces, np.zeros_like(self._c), offsets)


class DenseQp:
    """A PIQP dense solver for QPs of one fixed size: set up once, then updated and re-solved.

    min 1/2 x^T P x + q^T x  s.t.  G x <= h,  lower <= x <= upper.
    After a failed solve the solver is rebuilt on the next call (a failure can leave PIQP's
    internal state unusable). With ``guess_active_set`` (P positive definite) each solve first
    tries the last PIQP solution's binding rows (:mod:`slcli.control.dense_active_set`) and calls
    PIQP only when they do not give the solution.
    """

    def __init__(
        self,
        hessian: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        max_iter: int,
        guess_active_set: bool = False,
    ):
        self._hessian = np.asfortranarray(hessian)
        self._lower, self._upper, self._max_iter = lower, upper, max_iter
        self._solver: piqp.DenseSolver | None = None
        self._inverse_hessian = np.linalg.inv(hessian) if guess_active_set else None
        self._active: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._point = np.zeros(lower.size)

    def solve(self, q: np.ndarray, g: np.ndarray, h: np.ndarray) -> tuple[np.ndarray | None, int]:
        """(solution or None, interior-point iterations: 0 when the active-set guess solved it)."""
        if self._active is not None and self._inverse_hessian is not None:
            held, at_lower, at_upper = self._active
            if equality_qp_point(
                self._inverse_hessian, q, g, h, self._lower, self._upper, held, at_lower,
                at_upper, self._point,
            ):  # fmt: skip
                return self._point.copy(), 0
        g_fortran = np.asfortranarray(g)
        if self._solver is None:
            self._solver = piqp.DenseSolver()
            self._solver.settings.verbose = False
            self._solver.settings.max_iter = self._max_iter
            # the rows change little from one update to the next: keep the setup's Ruiz scaling
            # (one QP of the nominal run: 39 -> 32 us, 10 -> 9 iterations, same step to 1e-7 N)
            self._solver.settings.preconditioner_reuse_on_update = True
            self._solver.setup(
                self._hessian, q, None, None, g_fortran, None, h, self._lower, self._upper
            )
        else:
            self._solver.update(c=q, G=g_fortran, h_u=h)
        status = self._solver.solve()
        result = self._solver.result  # (each attribute read of the solver builds a new wrapper)
        if status != piqp.PIQP_SOLVED:
            self._solver, self._active = None, None
            return None, int(result.info.iter)
        x = np.array(result.x)
        if self._inverse_hessian is not None:
            # binding: a multiplier larger than the distance to the bound (complementarity
            # drives one of the two to zero; an interior point leaves both near the tolerance)
            self._active = (
                np.array(result.z_u) > h - g @ x,
                np.array(result.z_bl) > x - self._lower,
                np.array(result.z_bu) > self._upper - x,
            )
        return x, int(result.info.iter)


@dataclass
class NullspaceQpAllocator(ConstrainedAllocatorBase):
    """Eq. 21-22 as sequential QPs solved by PIQP (the production allocator).

    When the linearised constraints cannot all be met inside the trust region, an elastic QP
    (each row may be violated by a slack s >= 0 at cost ``elastic_penalty`` * s) gives the
    least-violating step instead of no step (the Sl1QP idea); such periods are RELAXED.
    """

    trust_region_N: Annotated[float, POSITIVE] = 1.0
    iterations_per_period: Annotated[int, Range(1)] = 10
    initial_iterations: Annotated[int, Range(1)] = 100
    step_tolerance_N: Annotated[float, POSITIVE] = 1e-7
    max_qp_iterations: Annotated[int, Range(1)] = 100
    elastic: bool = True
    elastic_penalty: Annotated[float, POSITIVE] = 100.0
    # A small step that lands feasible ends the period's iterations (the next period continues
    # from it): saves the QP that would only confirm convergence.
    accept_feasible_step: bool = True
    accept_step_N: Annotated[float, NON_NEGATIVE] = 0.01
    #: move suppression: each period minimises |c|^2 + w |c - c_prev|^2, c_prev the last
    #: period's null-space term, so the internal forces (hence the quadrotors' positions) move
    #: towards their optimum with a time constant of about w allocation periods instead of
    #: jumping between local optima; 0: |c|^2 alone (eq. 22)
    move_weight: Annotated[float, NON_NEGATIVE] = 0.0
    #: active_set: each QP first on the last PIQP solution's binding rows, compiled, and PIQP
    #: only when they do not solve it (the same QP solution to PIQP's tolerance); piqp: PIQP
    #: every time (the reference)
    solver: Literal["active_set", "piqp"] = "active_set"

    def reset(self, geometry: AllocationGeometry) -> None:
        self._setup_common(geometry)
        self._c_previous = self._c.copy()
        nc, rows = self._c.size, self._values.size
        bound = np.full(nc, self.trust_region_N)
        self._strict = DenseQp(
            2.0 * np.eye(nc), -bound, bound, self.max_qp_iterations, self.solver == "active_set"
        )
        elastic_hessian = np.diag(np.concatenate([np.full(nc, 2.0), np.full(rows, 1e-9)]))
        self._elastic = DenseQp(
            elastic_hessian,
            np.concatenate([-bound, np.zeros(rows)]),
            np.concatenate([bound, np.full(rows, np.inf)]),
            self.max_qp_iterations,
        )
        self._elastic_slack = -np.eye(rows)
        self._elastic_cost = np.full(rows, self.elastic_penalty)

    def _qp_step(
        self, f_ln: np.ndarray, c: np.ndarray, offsets: np.ndarray
    ) -> tuple[np.ndarray | None, int, bool]:
        """One linearised QP from iterate c.

        Returns (the step in c, None if no QP could be solved; QP iterations; whether the
        elastic QP had to be used).
        """
        if not math.isfinite(self._evaluate(f_ln, c, offsets)):
            return None, 0, False
        g_qp, h_u = self._nullspace_jacobian, -self._values
        gradient = 2.0 * c
        if self.move_weight:  # of |c|^2 + w |c - c_prev|^2, scaled to the QP's Hessian 2 I
            gradient = gradient + 2.0 * self.move_weight * (c - self._c_previous)
            gradient /= 1.0 + self.move_weight
        step, iterations = self._strict.solve(gradient, g_qp, h_u)
        if step is not None or not self.elastic:
            return step, iterations, False
        q = np.concatenate([gradient, self._elastic_cost])
        relaxed, more = self._elastic.solve(q, np.hstack([g_qp, self._elastic_slack]), h_u)
        return None if relaxed is None else relaxed[: c.size], iterations + more, True

    def _sqp(
        self, f_ln: np.ndarray, candidate: np.ndarray, offsets: np.ndarray, budget: int
    ) -> tuple[SolveStatus, int]:
        """Up to ``budget`` linearised QPs from ``candidate`` (advanced in place)."""
        total_iterations, relaxed = 0, False
        status = SolveStatus.MAX_ITERATIONS
        for _ in range(budget):
            step, iterations, used_elastic = self._qp_step(f_ln, candidate, offsets)
            total_iterations += iterations
            if step is None:
                return SolveStatus.INFEASIBLE, total_iterations
            relaxed |= used_elastic
            candidate += step
            step_size = max(map(abs, step.tolist()))  # (plain floats: a tenth of np.max's cost)
            if step_size < self.step_tolerance_N or (
                self.accept_feasible_step
                and not used_elastic
                and step_size < self.trust_region_N
                and step_size < self.accept_step_N
                and self._evaluate(f_ln, candidate, offsets) <= self.feasibility_tolerance
            ):
                status = SolveStatus.SOLVED
                break
        if relaxed and self._evaluate(f_ln, candidate, offsets) > self.feasibility_tolerance:
            status = SolveStatus.RELAXED
        return status, total_iterations

    def _first_solve(
        self, f_ln: np.ndarray, offsets: np.ndarray
    ) -> tuple[SolveStatus, np.ndarray, int]:
        """Solve from every initial guess; keep the feasible result of least cost."""
        best: tuple[float, np.ndarray] | None = None
        total_iterations = 0
        for candidate in self.initial_guesses(f_ln):
            status, iterations = self._sqp(f_ln, candidate, offsets, self.initial_iterations)
            total_iterations += iterations
            feasible = status != SolveStatus.INFEASIBLE and (
                self._evaluate(f_ln, candidate, offsets) <= self.feasibility_tolerance
            )
            cost = float(candidate @ candidate)
            if feasible and (best is None or cost < best[0] - 1e-9):
                best = (cost, candidate)
        if best is None:
            return SolveStatus.INFEASIBLE, self._c, total_iterations
        return SolveStatus.SOLVED, best[1], total_iterations

    def _solve(self, f_ln: np.ndarray, offsets: np.ndarray) -> tuple[SolveStatus, np.ndarray, int]:
        if self._started:
            candidate = self._c.copy()
            if self.move_weight:  # the period's start, which move suppression pulls towards
                self._c_previous = candidate.copy()
            status, iterations = self._sqp(f_ln, candidate, offsets, self.iterations_per_period)
            return status, candidate, iterations
        return self._first_solve(f_ln, offsets)


@dataclass
class SlsqpAllocator(ConstrainedAllocatorBase):
    """Reference allocator: eq. 22 with exact non-linear constraints, scipy SLSQP (slow)."""

    max_iterations: Annotated[int, Range(1)] = 200
    tolerance: Annotated[float, POSITIVE] = 1e-10

    def reset(self, geometry: AllocationGeometry) -> None:
        self._setup_common(geometry)

    def _solve(self, f_ln: np.ndarray, offsets: np.ndarray) -> tuple[SolveStatus, np.ndarray, int]:
        starts = [self._c] if self._started else self.initial_guesses(f_ln)

        def constraint_values(c: np.ndarray) -> np.ndarray:
            self._evaluate(f_ln, c, offsets)
            return -self._values.copy()

        def constraint_jacobian(c: np.ndarray) -> np.ndarray:
            self._evaluate(f_ln, c, offsets)
            return -self._nullspace_jacobian.copy()

        import scipy.optimize  # lazy: start-up time (only this allocator needs it)

        best: np.ndarray | None = None
        iterations = 0
        for x0 in starts:
            result = scipy.optimize.minimize(
                lambda c: float(c @ c),
                x0,
                jac=lambda c: 2.0 * c,
                method="SLSQP",
                constraints=[
                    {"type": "ineq", "fun": constraint_values, "jac": constraint_jacobian}
                ],
                options={"maxiter": self.max_iterations, "ftol": self.tolerance},
            )
            iterations += int(result.nit)
            feasible = self._evaluate(f_ln, result.x, offsets) <= max(
                self.feasibility_tolerance, 1e-6
            )
            if feasible and (best is None or result.x @ result.x < best @ best - 1e-9):
                best = np.asarray(result.x)
        if best is None:
            return SolveStatus.INFEASIBLE, self._c, iterations
        return SolveStatus.SOLVED, best, iterations
