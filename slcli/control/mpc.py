"""Linear MPC of the load wrench on the eq. 12 model with position-error integral (report §3).

The report (§3) examined MPC for the top level and set it aside; this is that alternative, on
the LQR's simplified model (eq. 12-15) augmented with the integral of the position error (the
"more accurate way" §3.1 leaves for future work). Every period it solves

    min  sum_{k=1}^{N-1} |X_k - X_ref,k|_Q^2 + |X_N - X_ref,N|_P^2
         + sum_{k=0}^{N-1} |u_k - u_ff,k|_R^2
    s.t. X_0 = X(t),  X_{k+1} = A_d X_k + B_d u_k + E_d w_k,  the wrench bounds on u_k,

with X = (position, attitude, velocity, body rates, integral of the position error) (15), u the
wrench of eq. 15 (F world, M body), (A_d, B_d, E_d) the zero-order hold of the model over the
horizon step (E_d carries gravity and the desired position that drives the integral), u_ff the
LQR's feed-forward m_l (g e_z + a_des) + A_l v_des on the reference preview and P the discrete
Riccati solution of the same weights (``terminal_cost: lqr``; ``stage`` uses Q). With no bound
active the first move is the discrete LQR law u_0 = u_ff,0 + K e_0 (``gain``).

Attitude is linearised about the measured attitude R_0: step k's reference attitude is
log(R_0^T R_des,k) and its body rate R_0^T R_des,k omega_des,k, so step 0 carries exactly the
LQR's error vector (:func:`slcli.control.lqr.tracking_error`). The decision variable of step k is
the wrench in the load frame, v_k = (R_k^T F_k, M_k), with R_k the measured attitude at k = 0 and
the preview's desired attitude later: the allocation's limits are load-frame limits.

Wrench bounds, derived from the allocation's cable limits (:func:`least_norm_wrench_rows`):
``polytope``: the load-frame wrenches whose least-norm split F_LN = G^+ v (eq. 20) keeps every
cable in the cone polygon with T_min <= F_z,i <= F_max cos(alpha). Inside the polygon (inscribed
in the cone of half-angle alpha) |F_i| cos(alpha) <= F_z,i, so the rows imply
T_min <= |F_i| <= F_max: an exact H-polytope in the wrench and an inner approximation of what
eq. 22 can realise (separation is the null-space term's job, left to the allocation). ``box``:
the largest-volume box inside that polytope around the hover wrench (:func:`inner_box`), simple
bounds on v_k, which an interior-point method handles at almost no cost. ``none``: unbounded.

Formulation: sparse and stage-ordered ([X_0 v_0 X_1 ... X_N], :class:`HorizonQp`); with box
or no bounds the force and the moment problems are independent (eq. 12 is block-diagonal and so
are the weights) and are solved as two QPs of 9 and 6 states. At N = 40 the condensed problem
has a dense 240 x 240 Hessian and, for the polytope, a dense 1200 x 240 row block; the sparse
KKT system is banded and factorised stage by stage (PIQP's multistage KKT solver);
``benchmarks/mpc_solve.py`` times both formulations on the same periods. Each period the QP is
first solved on the last period's active set by one Riccati pass, kept only where it meets the
QP's KKT conditions (:mod:`slcli.control.horizon_qp`); otherwise PIQP, set up once and then only
updated (vectors and the values of the attitude-dependent blocks): the symbolic factorisation
and the scaling carry over between periods.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, ClassVar

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.sparse

from slcli.control.allocation import SolveStatus, geometry_matrix
from slcli.control.capabilities import Capability
from slcli.control.constraints import cone_polygon
from slcli.control.horizon_qp import HorizonQp, StageData
from slcli.control.interfaces import ReferencePreview
from slcli.control.lqr import (
    DESIGN_MODELS,
    LoadState,
    augment_with_position_integral,
    simplified_model,
    tracking_error,
)
from slcli.model.params import PlantParams
from slcli.rules import NON_NEGATIVE, POSITIVE, Length, OneOf, Range
from slcli.scenario.trajectory import ReferencePoint

STATES, WRENCH = 15, 6  # X = (p, attitude, v, rates, int e_p); u = (F, M)
TRANSLATION_STATES = np.array([0, 1, 2, 6, 7, 8, 12, 13, 14])  # p, v, int e_p: driven by F
ROTATION_STATES = np.array([3, 4, 5, 9, 10, 11])  # attitude, rates: driven by M
FORCE_INPUTS, MOMENT_INPUTS = np.arange(3), np.arange(3, 6)
TERMINAL_COSTS = ("lqr", "stage")
WRENCH_BOUNDS = ("box", "polytope", "none")


# ---------------------------------------------------------------------------------------------
# the model and the bounds
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DiscreteLoadModel:
    """Zero-order hold of eq. 12 + position integral: X+ = a X + b u + e w, w = (g, p_des)."""

    a: np.ndarray  # (15, 15)
    b: np.ndarray  # (15, 6)
    e: np.ndarray  # (15, 4)


def discrete_load_model(plant: PlantParams, design_model: str, dt_s: float) -> DiscreteLoadModel:
    """Eq. 12 (``design_model`` as the LQR's) with z_dot = p_des - p, held over ``dt_s``."""
    a, b = augment_with_position_integral(*simplified_model(plant, design_model))
    exogenous = np.zeros((STATES, 4))
    exogenous[8, 0] = -1.0  # gravity on the vertical acceleration
    exogenous[12:15, 1:4] = np.eye(3)  # the integral's desired position
    continuous = np.zeros((STATES + WRENCH + 4,) * 2)
    continuous[:STATES, :STATES] = a
    continuous[:STATES, STATES : STATES + WRENCH] = b
    continuous[:STATES, STATES + WRENCH :] = exogenous
    held = scipy.linalg.expm(continuous * dt_s)
    clean = np.where(np.abs(held) > 1e-15, held, 0.0)  # exact zeros keep the KKT system sparse
    return DiscreteLoadModel(
        clean[:STATES, :STATES],
        clean[:STATES, STATES : STATES + WRENCH],
        clean[:STATES, STATES + WRENCH :],
    )


def least_norm_wrench_rows(
    load_attachment_m: np.ndarray,
    min_tension_N: float,
    max_force_N: float,
    cone_half_angle_deg: float,
    cone_faces: int,
) -> tuple[np.ndarray, np.ndarray]:
    """(H, h): load-frame wrenches v with H v <= h are split by eq. 20 into cable forces in
    the cone polygon with T_min <= F_z,i <= F_max cos(alpha) (hence T_min <= |F_i| <= F_max)."""
    g = geometry_matrix(load_attachment_m)
    split = g.T @ np.linalg.inv(g @ g.T)  # eq. 20
    vertical = np.array([[0.0, 0.0, 1.0]])
    per_cable = np.vstack([cone_polygon(cone_half_angle_deg, cone_faces), -vertical, vertical])
    top = max_force_N * math.cos(math.radians(cone_half_angle_deg))
    bounds = np.concatenate([np.zeros(cone_faces), [-min_tension_N, top]])
    n = load_attachment_m.shape[0]
    rows = np.vstack([per_cable @ split[3 * i : 3 * i + 3] for i in range(n)])
    return rows, np.tile(bounds, n)


def inner_box(
    rows: np.ndarray, bounds: np.ndarray, centre: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The largest-volume box centre +- extent inside {v : rows v <= bounds}.

    With slack = bounds - rows centre, the box lies in the polytope iff |rows| extent <= slack:
    linear in the extents; the log-volume sum log(extent) is concave and does not depend on the
    units of the axes (N against N m). Centred on the hover wrench, so that the controller keeps
    authority in both directions of every axis there.
    """
    slack = bounds - rows @ centre
    if (slack <= 0.0).any():
        raise ValueError("the hover wrench is not strictly inside the wrench polytope")
    reach = np.abs(rows)
    start = float(slack.min()) / max(float(reach.sum(axis=1).max()), 1e-12)
    result = scipy.optimize.minimize(
        lambda extent: -float(np.sum(np.log(extent))),
        np.full(centre.size, 0.5 * start),
        jac=lambda extent: -1.0 / extent,
        method="SLSQP",
        bounds=[(1e-9 * start, None)] * centre.size,
        constraints=[{"type": "ineq", "fun": lambda extent: slack - reach @ extent,
                      "jac": lambda extent: -reach}],
        options={"maxiter": 500, "ftol": 1e-12},
    )  # fmt: skip
    extent = np.asarray(result.x)
    extent *= min(1.0, float(np.min(slack / (reach @ extent))))  # exact containment
    return centre - extent, centre + extent


# ---------------------------------------------------------------------------------------------
# the shared load MPC
# ---------------------------------------------------------------------------------------------


@dataclass
class ModelPreview:
    """The reference preview in the MPC's coordinates, steps k = 0..N (module docstring)."""

    initial_state: np.ndarray  # X_0 (15)
    reference_states: np.ndarray  # X_ref,k (N + 1, 15), integral reference 0
    feedforward: np.ndarray  # u_ff,k (N, 6): F world, M body
    offsets: np.ndarray  # E_d w_k (N, 15): gravity and the integral's desired position
    load_rotations: np.ndarray  # R_k (N, 3, 3): measured at k = 0, desired later
    tracking_error: np.ndarray  # the LQR's error vector at k = 0 (12)


def preview_rows(
    preview: Sequence[ReferencePoint], steps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration (steps, 3), attitude (steps, 3, 3) and body rate
    (steps, 3) of the preview's first ``steps`` samples, the last one held if it is shorter;
    read from the run's table rows when the preview is a :class:`ReferencePreview`."""
    held = np.minimum(np.arange(steps), len(preview) - 1)
    if isinstance(preview, ReferencePreview):
        rows, table = preview.start + held, preview.reference
        return (
            table.position_m[rows], table.velocity_mps[rows], table.acceleration_mps2[rows],
            table.rotation[rows], table.body_rate_radps[rows],
        )  # fmt: skip
    samples = [preview[int(k)] for k in held]
    return (
        np.array([ref.position_m for ref in samples]),
        np.array([ref.velocity_mps for ref in samples]),
        np.array([ref.acceleration_mps2 for ref in samples]),
        np.array([ref.rotation for ref in samples]),
        np.array([ref.body_rate_radps for ref in samples]),
    )


def rotation_logs(rotations: np.ndarray) -> np.ndarray:
    """:func:`slcli.model.frames.rotation_log` of a stack (K, 3, 3) -> (K, 3)."""
    trace = rotations[:, 0, 0] + rotations[:, 1, 1] + rotations[:, 2, 2]
    angle = np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))
    sine = np.sin(angle)
    factor = np.full(angle.shape, 0.5)
    turned = sine >= 1e-9
    factor[turned] = angle[turned] / (2.0 * sine[turned])
    skew = np.stack(
        [
            rotations[:, 2, 1] - rotations[:, 1, 2],
            rotations[:, 0, 2] - rotations[:, 2, 0],
            rotations[:, 1, 0] - rotations[:, 0, 1],
        ],
        axis=1,
    )
    return factor[:, None] * skew


def frame_matrix(rotation: np.ndarray) -> np.ndarray:
    """W(R) (6 x 6, or a stack (K, 6, 6) for rotations (K, 3, 3)): (F world, M body) =
    W(R) (F load frame, M body)."""
    w = np.zeros((*rotation.shape[:-2], WRENCH, WRENCH))
    w[..., :3, :3] = rotation
    w[..., 3:, 3:] = np.eye(3)
    return w


@dataclass
class LoadMpcBase:
    """Settings and machinery shared by the wrench MPC and the cable-force MPC."""

    horizon_steps: Annotated[int, Range(1)] = 40  # N: 2 s at T_opt = 0.05 s
    step_s: Annotated[float, POSITIVE] = 0.05  # the horizon step (T_opt of Table 3)
    # Table 4, as the LQR
    state_weights: Annotated[Sequence[float], Length(12), NON_NEGATIVE] = (
        100, 100, 100, 400, 400, 400, 4, 4, 4, 4, 4, 4,
    )  # fmt: skip
    input_weights: Annotated[Sequence[float], Length(6), POSITIVE] = (400, 400, 400, 625, 625, 625)
    integral_weights: Annotated[Sequence[float], Length(3), POSITIVE] = (10.0, 10.0, 10.0)
    design_model: Annotated[str, OneOf(*DESIGN_MODELS)] = "physical"
    terminal_cost: Annotated[str, OneOf(*TERMINAL_COSTS)] = "lqr"
    integral_limit_ms: Annotated[float, NON_NEGATIVE] = 40.0  # anti-windup |int e_p| [m s]
    max_qp_iterations: Annotated[int, Range(1)] = 100
    gain: np.ndarray = field(init=False, repr=False, default_factory=lambda: np.zeros((6, 15)))

    def __post_init__(self) -> None:
        self._integral = np.zeros(3)
        self._plan: np.ndarray | None = None
        self.status = SolveStatus.SOLVED
        self.iterations = 0
        self.solve_time_us = 0.0

    def _reset_model(self, plant: PlantParams) -> None:
        """Discretise the model, weights, the Riccati terminal cost and ``gain``."""
        self._mass = plant.load_mass_kg
        self._drag = np.asarray(plant.load_drag_Nspm, dtype=float)
        self._gravity = plant.gravity_mps2
        self.model = m = discrete_load_model(plant, self.design_model, self.step_s)
        self._q = np.diag(np.concatenate([self.state_weights, self.integral_weights]).astype(float))
        self._r = np.diag(np.asarray(self.input_weights, dtype=float))
        riccati = scipy.linalg.solve_discrete_are(m.a, m.b, self._q, self._r)
        # u = u_ff + K e with e = X_ref - X: the unconstrained first move (lqr terminal cost)
        self.gain = np.linalg.solve(self._r + m.b.T @ riccati @ m.b, m.b.T @ riccati @ m.a)
        terminal = riccati if self.terminal_cost == "lqr" else self._q
        self._state_hessians = [2.0 * self._q] * (self.horizon_steps - 1) + [2.0 * terminal]
        self._integral = np.zeros(3)
        self._plan = None

    def model_preview(self, state: LoadState, preview: Sequence[ReferencePoint]) -> ModelPreview:
        """Reference samples at t, t + step_s, ... (the last one held if the preview is
        short) -> :class:`ModelPreview`, attitude about the measured R_0 (module docstring)."""
        if not preview:
            raise ValueError("the MPC needs a reference preview of at least one sample")
        n = self.horizon_steps
        position, velocity_ref, acceleration, desired, body_rate = preview_rows(preview, n + 1)
        error0 = tracking_error(
            state.position_m, state.velocity_mps, state.rotation, state.angular_velocity_radps,
            position[0], velocity_ref[0], desired[0], body_rate[0],
        )  # fmt: skip
        relative = state.rotation.T @ desired  # R_0^T R_des,k
        reference = np.zeros((n + 1, STATES))
        reference[:, 0:3] = position
        reference[:, 3:6] = rotation_logs(relative)
        reference[:, 6:9] = velocity_ref
        reference[:, 9:12] = np.einsum("kab,kb->ka", relative, body_rate)
        velocity = reference[:n, 6:9]
        acceleration = acceleration[:n]
        feedforward = np.zeros((n, WRENCH))
        feedforward[:, :3] = self._mass * acceleration + self._drag * velocity
        feedforward[:, 2] += self._mass * self._gravity
        rotations = desired[:n].copy()
        rotations[0] = state.rotation
        exogenous = np.column_stack([np.full(n, self._gravity), reference[:n, 0:3]])
        x0 = np.concatenate(
            [state.position_m, np.zeros(3), state.velocity_mps, state.angular_velocity_radps,
             self._integral]
        )  # fmt: skip
        return ModelPreview(
            x0, reference, feedforward, exogenous @ self.model.e.T, rotations, error0
        )

    def _wrench_cost(
        self, preview: ModelPreview, maps: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Hessians and linear terms of |maps_k v_k - u_ff,k|_R^2 (1/2 v^T H v + g^T v form)."""
        weighted = np.swapaxes(maps, 1, 2) @ self._r  # W_k^T R
        hessians = 2.0 * weighted @ maps
        linear = -2.0 * np.einsum("kij,kj->ki", weighted, preview.feedforward)
        return hessians, linear

    def _state_linear(self, preview: ModelPreview) -> np.ndarray:
        return -np.einsum(
            "kij,kj->ki", np.array(self._state_hessians), preview.reference_states[1:]
        )

    def _advance_integral(self, preview: ModelPreview, dt_s: float) -> None:
        """int e_p += e_p dt_s, clipped to +-integral_limit_ms (the LQR's anti-windup)."""
        limit = self.integral_limit_ms
        self._integral = np.clip(self._integral + preview.tracking_error[0:3] * dt_s, -limit, limit)

    @property
    def preview_steps(self) -> int:
        """N + 1 reference samples: the horizon's states X_ref,0..N."""
        return self.horizon_steps + 1

    def get_state(self) -> np.ndarray:
        """The position-error integral int e_p [m s] (3,), a copy: the controller's memory.
        The last plan is not part of it: it only warm-starts the next period (and is the
        fallback move after a failed QP)."""
        return self._integral.copy()

    def set_state(self, value: np.ndarray) -> None:
        self._integral = np.array(value, dtype=float)


@dataclass
class MpcLoadController(LoadMpcBase):
    """Linear MPC of the load wrench (module docstring); a load-controller plugin.

    ``wrench(state, preview, dt_s)`` returns (F world [3], M body [3]) for the load state and
    the reference preview (samples at t, t + step_s, ...); ``dt_s``, the time since the last
    call, advances the position-error integral. The cable limits are the allocation's.

    Capabilities: ``gain`` is the unconstrained law u_0 = u_ff,0 + K (e_0, -int e_p), which the
    first move equals exactly wherever no wrench bound is active (Riccati terminal cost); the
    state is the position-error integral, as the LQI's; ``solve_time_us`` is the wall time of
    the last :meth:`wrench` (preview conversion and QP).
    """

    capabilities: ClassVar[frozenset[Capability]] = frozenset(
        {Capability.LINEAR_GAIN, Capability.INTEGRAL_STATE, Capability.HORIZON_SOLVE}
    )

    wrench_bounds: Annotated[str, OneOf(*WRENCH_BOUNDS)] = "polytope"
    min_tension_N: Annotated[float, NON_NEGATIVE] = 0.2
    max_force_N: Annotated[float, POSITIVE] = 6.0
    cone_half_angle_deg: Annotated[float, Range(0.0, 90.0, low_open=True, high_open=True)] = 45.0
    cone_faces: Annotated[int, Range(3)] = 8

    def __post_init__(self) -> None:
        super().__post_init__()
        floor = self.min_tension_N / math.cos(math.radians(self.cone_half_angle_deg))
        if self.max_force_N <= floor:
            raise ValueError(
                f"load_controller.max_force_N={self.max_force_N:g}: must exceed "
                f"min_tension_N / cos(cone_half_angle_deg) = {floor:g}"
            )

    def reset(self, plant: PlantParams) -> None:
        """Discretise the model, derive the bounds, build the QP; forget the state."""
        self._reset_model(plant)
        n = self.horizon_steps
        self.rows, self.row_bounds = least_norm_wrench_rows(
            plant.load_attachment_m, self.min_tension_N, self.max_force_N,
            self.cone_half_angle_deg, self.cone_faces,
        )  # fmt: skip
        hover = np.array([0.0, 0.0, plant.load_mass_kg * plant.gravity_mps2, 0.0, 0.0, 0.0])
        if (self.rows @ hover >= self.row_bounds).any():
            raise ValueError(
                f"load_controller.max_force_N={self.max_force_N:g}: the cables cannot hold the "
                "load at hover within the cone and tension limits"
            )
        self.lower, self.upper = np.full(WRENCH, -np.inf), np.full(WRENCH, np.inf)
        if self.wrench_bounds == "box":
            self.lower, self.upper = inner_box(self.rows, self.row_bounds, hover)
        mask = np.abs(self.model.b) > 0  # B_d W(R_k): the load-frame force acts on all axes
        mask[np.ix_(TRANSLATION_STATES, FORCE_INPUTS)] = True
        every_state, every_input = np.arange(STATES), np.arange(WRENCH)
        parts: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] = [
            (every_state, every_input, np.ones((self.rows.shape[0], WRENCH), dtype=bool))
        ]
        if self.wrench_bounds != "polytope" and self._separable():
            parts = [(TRANSLATION_STATES, FORCE_INPUTS, None),
                     (ROTATION_STATES, MOMENT_INPUTS, None)]  # fmt: skip
        self._parts = [
            (states, inputs, HorizonQp(
                self.model.a[np.ix_(states, states)],
                [hessian[np.ix_(states, states)] for hessian in self._state_hessians],
                mask[np.ix_(states, inputs)], row_mask, self.max_qp_iterations,
            ))
            for states, inputs, row_mask in parts
        ]  # fmt: skip
        self._bounds = (np.tile(self.lower, (n, 1)), np.tile(self.upper, (n, 1)))

    def _separable(self) -> bool:
        """Whether force and moment problems are independent: no coupling of the translational
        and rotational states in the model, the weights or the terminal cost (eq. 12's model
        is block-diagonal; only a polytope's rows couple F and M)."""
        t, r = (
            np.ix_(TRANSLATION_STATES, ROTATION_STATES),
            np.ix_(ROTATION_STATES, TRANSLATION_STATES),
        )
        blocks = [self.model.a, *self._state_hessians[-1:], self._q]
        return (
            all(
                np.abs(m[t]).max() <= 1e-12 * np.abs(m).max()
                and np.abs(m[r]).max() <= 1e-12 * (np.abs(m).max())
                for m in blocks
            )
            and not self.model.b[np.ix_(ROTATION_STATES, FORCE_INPUTS)].any()
        )

    def restart_solver(self) -> None:
        """Forget PIQP's set-up problems: the next period starts cold (same result, slower)."""
        for _, _, qp in self._parts:
            qp.reset()

    def solve(self, preview: ModelPreview) -> np.ndarray | None:
        """The wrench sequence u_0..u_{N-1} (N, 6; F world, M body), None if the QP failed."""
        n = self.horizon_steps
        maps = frame_matrix(preview.load_rotations)
        hessians, linear = self._wrench_cost(preview, maps)
        rows = bounds = None
        if self.wrench_bounds == "polytope":
            rows, bounds = np.tile(self.rows, (n, 1, 1)), np.tile(self.row_bounds, (n, 1))
        matrices, state_linear = self.model.b @ maps, self._state_linear(preview)
        plan = np.zeros((n, WRENCH))
        self.iterations = 0
        for states, inputs, qp in self._parts:
            solution, iterations = qp.solve(StageData(
                preview.initial_state[states], preview.offsets[:, states],
                state_linear[:, states], hessians[:, inputs][:, :, inputs], linear[:, inputs],
                matrices[:, states][:, :, inputs], self._bounds[0][:, inputs],
                self._bounds[1][:, inputs], rows, bounds,
            ))  # fmt: skip
            self.iterations += iterations
            if solution is None:
                return None
            plan[:, inputs] = solution[1]
        self._plan = plan
        return np.einsum("kij,kj->ki", maps, plan)

    def wrench(
        self, state: LoadState, preview: Sequence[ReferencePoint], dt_s: float
    ) -> np.ndarray:
        """(F world, M body) of the first move; the integral then advances by e_p dt_s. A failed
        QP (``status`` NUMERICAL_ERROR) falls back to the last plan's next move, or before any
        plan to the unconstrained law u_ff + K e."""
        start = time.perf_counter()
        model_preview = self.model_preview(state, preview)
        previous = self._plan
        inputs = self.solve(model_preview)
        if inputs is not None:
            self.status = SolveStatus.SOLVED
            wrench = inputs[0]
        else:
            self.status = SolveStatus.NUMERICAL_ERROR
            if previous is not None and previous.shape[0] > 1:
                wrench = frame_matrix(state.rotation) @ previous[1]
            else:
                error = np.concatenate([model_preview.tracking_error, -self._integral])
                wrench = model_preview.feedforward[0] + self.gain @ error
        self._advance_integral(model_preview, dt_s)
        self.solve_time_us = (time.perf_counter() - start) * 1e6
        return wrench
