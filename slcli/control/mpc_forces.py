"""MPC whose decision variables are the cable forces themselves (report §3: "directly the desired
forces that each quadrotor should provide such that it will fulfill certain constraints").

It predicts the load with the wrench MPC's model (:mod:`slcli.control.mpc`), driven by the cable
forces through eq. 17-19: the wrench of step k is W(R_k) G F_k, F_k (3n) the cable forces in the
load frame, G the geometry matrix and W(R_k) the rotation of the force into the world. It
minimises the wrench MPC's cost plus eq. 22's least-norm cost per step, ``nullspace_weight``
|N^T F_k|^2 (N an orthonormal basis of null(G): the part of F_k that moves no wrench), subject to
the allocation's rows h(F_k) <= 0 at every step (:func:`slcli.control.constraints.constraint_rows`:
separation of the predicted quadrotor positions, no crossing, taut cables, force limit, cone
polygon). The non-convex rows are linearised at the previous solution shifted by one step, with
a trust region, exactly as the allocation's SQP does per period: up to ``iterations_per_period``
QPs per period (more on the first), fewer once a step is below ``step_tolerance_N``. One QP
(a real-time iteration) leaves the first step's linearisation error, which on the separation
rows builds up from period to period; ``exact_first_step`` removes it by one eq. 22 solve of
the first move's wrench (:meth:`MpcForceController._first_move`).

Infeasibility: each step k has one elastic slack s_k >= 0 shared by its linearised rows,
h + J (F_k - F_bar_k) <= s_k, priced ``elastic_penalty`` per unit, so the QP is always feasible
and the least-violating forces are used; a period whose first step needed slack is RELAXED
(the allocation's status), a failed QP falls back to the previous plan (NUMERICAL_ERROR):
never a crash.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, ClassVar

import numpy as np

from slcli.control.allocation import (
    AllocationGeometry,
    AllocationResult,
    ExtraRows,
    NullspaceQpAllocator,
    SolveStatus,
)
from slcli.control.capabilities import Capability
from slcli.control.constraints import (
    ConstraintLimits,
    cone_polygon,
    constraint_count,
    constraint_rows,
)
from slcli.control.horizon_qp import HorizonQp, StageData
from slcli.control.lqr import LoadState
from slcli.control.mpc import STATES, LoadMpcBase, ModelPreview, frame_matrix
from slcli.model.params import PlantParams
from slcli.rules import POSITIVE, Range
from slcli.scenario.trajectory import ReferencePoint

SLACK_HESSIAN = 1e-6  # keeps the slack's Hessian block definite; its price is linear


def structural_row_mask(geometry: AllocationGeometry, faces: int) -> np.ndarray:
    """Which cable forces each row of :func:`constraint_rows` can depend on (rows x 3n), plus
    the slack column: a fixed sparsity for the QP (the values move with the linearisation)."""
    n = geometry.n
    mask = np.zeros((constraint_count(n, faces), 3 * n + 1), dtype=bool)
    row = 0
    for _ in range(2):  # separation, then no crossing: the pair's two cables
        for i, j in geometry.pairs:
            mask[row, 3 * i : 3 * i + 3] = mask[row, 3 * j : 3 * j + 3] = True
            row += 1
    for block in (1, 1, faces):  # taut, force limit, cone: the cable's own force
        for i in range(n):
            mask[row : row + block, 3 * i : 3 * i + 3] = True
            row += block
    mask[:, -1] = True
    return mask


@dataclass
class MpcForceController(LoadMpcBase):
    """Cable-force MPC (module docstring): a load controller and an allocation in one plugin,
    configured as ``allocation=mpc_forces`` (an allocator that declares
    :data:`~slcli.control.capabilities.Capability.FORCE_PLAN`: the loop asks it for the forces
    with the load state and the reference preview, and the load controller is not used).

    ``plan(state, preview, dt_s, quad_offsets_body)`` returns the first step's cable forces
    (n, 3, load frame) with the allocation's status and leaves their wrench in
    ``wrench_command``; ``constraints`` holds the allocation's limits (the same keys as
    ``allocation=nullspace_qp``), makes the first linearisation point (its own multi-start
    solve of eq. 22 for the feed-forward wrench) and splits a wrench given from outside
    (:meth:`allocate`). :meth:`reset_model` takes the design plant, :meth:`reset` the team.
    """

    capabilities: ClassVar[frozenset[Capability]] = frozenset(
        {Capability.FORCE_PLAN, Capability.HORIZON_SOLVE}
    )

    constraints: NullspaceQpAllocator = field(default_factory=NullspaceQpAllocator)
    nullspace_weight: Annotated[float, POSITIVE] = 1.0  # eq. 22's |c|^2 per step
    elastic_penalty: Annotated[float, POSITIVE] = 1000.0  # per unit of a step's violation
    trust_region_N: Annotated[float, POSITIVE] = 1.0
    iterations_per_period: Annotated[int, Range(1)] = 1
    initial_iterations: Annotated[int, Range(1)] = 10
    step_tolerance_N: Annotated[float, POSITIVE] = 1e-6
    exact_first_step: bool = True  # the first move's split by eq. 22 on the exact rows

    def __post_init__(self) -> None:
        super().__post_init__()
        self._qp: HorizonQp | None = None
        self._geometry: AllocationGeometry | None = None
        self.wrench_command = np.zeros(6)

    @property
    def model_offsets(self) -> bool:
        return self.constraints.model_offsets

    @property
    def safety_distance_m(self) -> float:
        return self.constraints.safety_distance_m

    @property
    def geometry(self) -> AllocationGeometry:
        assert self._geometry is not None, "reset(geometry) first"
        return self._geometry

    def reset_model(self, plant: PlantParams) -> None:
        """The load model of the design plant (eq. 12), its weights and Riccati terminal cost;
        forget the state."""
        self._reset_model(plant)
        self._qp = None

    def reset(self, geometry: AllocationGeometry) -> None:
        """The team (eq. 18-19) and its limits; forget the plan."""
        self._geometry = geo = geometry
        self.constraints.reset(geo)
        lim = self.constraints
        self.limits = ConstraintLimits(
            lim.safety_distance_m, lim.min_tension_N, lim.max_force_N,
            cone_polygon(lim.cone_half_angle_deg, lim.cone_faces),
        )  # fmt: skip
        n_forces = 3 * geo.n
        self._row_mask = structural_row_mask(geo, lim.cone_faces)
        self._nullspace_cost = 2.0 * self.nullspace_weight * geo.null_basis @ geo.null_basis.T
        self._no_offsets = np.zeros((geo.n, 3))
        rows = self._row_mask.shape[0]
        self._values = np.zeros(rows)
        self._jacobian = np.zeros((rows, n_forces))
        self._no_null = np.zeros((n_forces, 0))
        self._no_c = np.zeros(0)
        self._no_null_jacobian = np.zeros((rows, 0))
        self._plan = None
        self._qp = None

    def _horizon_qp(self) -> HorizonQp:
        """The QP's sparsity for the present model and team (built on first use)."""
        if self._qp is None:
            input_mask = np.zeros((STATES, 3 * self.geometry.n + 1), dtype=bool)
            input_mask[np.abs(self.model.b).sum(axis=1) > 0, :-1] = True
            self._qp = HorizonQp(
                self.model.a, self._state_hessians, input_mask, self._row_mask,
                self.max_qp_iterations,
            )  # fmt: skip
        return self._qp

    def warm_start(self, forces_body_N: np.ndarray) -> None:
        """The next plan starts from these forces (its first linearisation)."""
        self.constraints.warm_start(forces_body_N)
        self._plan = None

    def allocate(
        self,
        wrench_body: np.ndarray,
        quad_offsets_body: np.ndarray,
        extra: ExtraRows | None = None,
    ) -> AllocationResult:
        """A wrench given from outside, split by eq. 22 with the same limits."""
        return self.constraints.allocate(wrench_body, quad_offsets_body, extra)

    def restart_solver(self) -> None:
        """Forget PIQP's set-up problem: the next QP starts cold (same result, slower)."""
        self._horizon_qp().reset()

    def rows_at(self, forces: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Copies of h(F) and dh/dF (rows x 3n) of eq. 22's constraints at flat forces F."""
        geo, lim = self.geometry, self.limits
        constraint_rows(
            forces, self._no_c, self._no_null, geo.load_attachment_m, offsets,
            geo.cable_length_m, geo.cable_stiffness_Npm, geo.pairs, geo.order_directions,
            lim.safety_distance_m, lim.min_tension_N, lim.max_force_N, lim.cone_normals,
            self._values, self._jacobian, self._no_null_jacobian,
        )  # fmt: skip
        return self._values.copy(), self._jacobian.copy()

    def _first_linearisation(self, preview: ModelPreview, offsets: np.ndarray) -> np.ndarray:
        """Every step at the allocation's eq. 22 solution for the first feed-forward wrench."""
        wrench_body = np.linalg.solve(
            frame_matrix(preview.load_rotations[0]), preview.feedforward[0]
        )
        forces = self.constraints.allocate(wrench_body, offsets).forces_body_N.ravel()
        return np.tile(forces, (self.horizon_steps, 1))

    def solve(
        self, preview: ModelPreview, offsets: np.ndarray, linearisation: np.ndarray, iterations: int
    ) -> tuple[np.ndarray, np.ndarray, int] | None:
        """SQP of the module docstring from ``linearisation`` (N, 3n): (forces (N, 3n), slacks
        (N,), QP iterations), or None if a QP failed."""
        n_forces = 3 * self.geometry.n
        maps = frame_matrix(preview.load_rotations) @ self.geometry.g
        wrench_hessians, wrench_linear = self._wrench_cost(preview, maps)
        steps = self.horizon_steps
        hessians = np.zeros((steps, n_forces + 1, n_forces + 1))
        hessians[:, :n_forces, :n_forces] = wrench_hessians + self._nullspace_cost
        hessians[:, -1, -1] = SLACK_HESSIAN
        linear = np.zeros((steps, n_forces + 1))
        linear[:, :n_forces] = wrench_linear
        linear[:, -1] = self.elastic_penalty
        inputs = np.zeros((steps, STATES, n_forces + 1))
        inputs[:, :, :n_forces] = self.model.b @ maps
        state_linear = self._state_linear(preview)
        rows = np.zeros((steps, self._row_mask.shape[0], n_forces + 1))
        rows[:, :, -1] = -1.0
        bounds = np.zeros((steps, self._row_mask.shape[0]))
        lower, upper = np.zeros((steps, n_forces + 1)), np.full((steps, n_forces + 1), np.inf)
        total = 0
        current = linearisation.copy()
        slacks = np.zeros(steps)
        for _ in range(iterations):
            for k in range(steps):
                values, jacobian = self.rows_at(current[k], offsets)
                rows[k, :, :n_forces] = jacobian
                bounds[k] = jacobian @ current[k] - values
            lower[:, :n_forces] = current - self.trust_region_N
            upper[:, :n_forces] = current + self.trust_region_N
            solution, used = self._horizon_qp().solve(StageData(
                preview.initial_state, preview.offsets, state_linear, hessians, linear, inputs,
                lower, upper, rows, bounds,
            ))  # fmt: skip
            total += used
            if solution is None:
                return None
            step = float(np.abs(solution[1][:, :n_forces] - current).max())
            current = solution[1][:, :n_forces]
            slacks = solution[1][:, -1]
            if step < self.step_tolerance_N:
                break
        return current, slacks, total

    def _first_move(
        self, planned: np.ndarray, offsets: np.ndarray
    ) -> tuple[np.ndarray, SolveStatus]:
        """The first step's forces (flat) and status. With ``exact_first_step`` eq. 22 splits
        the planned wrench G F_0 again on the exact rows, warm-started at F_0: for a given
        wrench, F_0's null-space part enters only step 0's cost |N^T F_0|^2 and step 0's rows,
        so this is the horizon problem's own first step solved to convergence instead of on
        one linearisation."""
        tolerance = self.constraints.feasibility_tolerance
        if not self.exact_first_step:
            exact = float(self.rows_at(planned, offsets)[0].max())
            return planned, SolveStatus.MAX_ITERATIONS if exact > tolerance else SolveStatus.SOLVED
        self.constraints.warm_start(planned)
        result = self.constraints.allocate(self.geometry.g @ planned, offsets)
        return result.forces_body_N.ravel(), result.status

    def plan(
        self,
        state: LoadState,
        preview: Sequence[ReferencePoint],
        dt_s: float,
        quad_offsets_body: np.ndarray | None = None,
    ) -> AllocationResult:
        """First-step cable forces (n, 3, load frame) for the load state and the reference
        preview; ``quad_offsets_body``: the quadrotors' cable offsets o_i (load frame; zeros
        when absent or ``constraints.model_offsets`` is false). Advances the integral."""
        start = time.perf_counter()
        n = self.geometry.n
        offsets = (
            self._no_offsets
            if quad_offsets_body is None or not self.constraints.model_offsets
            else np.asarray(quad_offsets_body, dtype=float)
        )
        model_preview = self.model_preview(state, preview)
        first = self._plan is None
        if first:
            linearisation = self._first_linearisation(model_preview, offsets)
        else:
            assert self._plan is not None
            shifted = np.vstack([self._plan[1:], self._plan[-1:]])
            linearisation = shifted[:, : 3 * n]
        solved = self.solve(
            model_preview, offsets, linearisation,
            self.initial_iterations if first else self.iterations_per_period,
        )  # fmt: skip
        if solved is None:
            status, iterations = SolveStatus.NUMERICAL_ERROR, 0
            forces = linearisation[0]
        else:
            plan, slacks, iterations = solved
            self._plan = np.column_stack([plan, slacks])
            forces, status = self._first_move(plan[0], offsets)
            if slacks[0] > self.constraints.feasibility_tolerance:
                status = SolveStatus.RELAXED
        self.status, self.iterations = status, iterations
        self.wrench_command = frame_matrix(state.rotation) @ self.geometry.g @ forces
        self._advance_integral(model_preview, dt_s)
        self.solve_time_us = (time.perf_counter() - start) * 1e6
        return AllocationResult(forces.reshape(n, 3), status, iterations, self.solve_time_us)
