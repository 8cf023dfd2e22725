"""The stage-ordered sparse QP both MPCs solve every period (:mod:`slcli.control.mpc`,
:mod:`slcli.control.mpc_forces`).

Each period first tries the last period's active set, shifted by one step (the plan moved on
by one step), then as it was (the state did not follow the plan): the QP with those rows held
as equalities and the others dropped is an equality-constrained LQ problem, solved
exactly by one backward Riccati pass and one forward pass (:func:`active_set_solve`, compiled).
If that point keeps every dropped row and every held row has a non-negative multiplier, it
satisfies the QP's KKT conditions, and the QP being convex, it is the QP's solution. Otherwise
PIQP solves the QP, set up once over the horizon and then only updated, so the symbolic
factorisation and the scaling carry over between periods; its active set is the next guess.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import piqp
import scipy.sparse
from numba import njit

from slcli.control.linear_solve import solve_in_place

#: the active-set point's dropped rows and held multipliers must hold to PIQP's default eps_abs
KKT_TOLERANCE = 1e-8


def index_map(
    rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]
) -> tuple[scipy.sparse.csc_matrix, np.ndarray]:
    """A CSC matrix with the given entries (all ones) and, for each CSC entry, the index of its
    (row, col) pair, so that ``csc.data[:] = values[order]`` refreshes it in place."""
    numbered = scipy.sparse.coo_matrix(
        (np.arange(1, rows.size + 1, dtype=float), (rows, cols)), shape
    ).tocsc()
    order = numbered.data.astype(np.int64) - 1
    numbered.data[:] = 1.0
    return numbered, order


# Small dense products as loops: numba's `@` binds BLAS per call site and layout, which costs
# seconds of compile on a first run for matrices of a few dozen entries.


@njit(cache=True)
def _product(left: np.ndarray, right: np.ndarray, transpose_left: bool) -> np.ndarray:
    """left @ right, or left^T @ right (2-D)."""
    inner = left.shape[0] if transpose_left else left.shape[1]
    rows = left.shape[1] if transpose_left else left.shape[0]
    out = np.zeros((rows, right.shape[1]))
    for i in range(rows):
        for j in range(inner):
            factor = left[j, i] if transpose_left else left[i, j]
            if factor != 0.0:
                for col in range(right.shape[1]):
                    out[i, col] += factor * right[j, col]
    return out


@njit(cache=True)
def _apply(matrix: np.ndarray, vector: np.ndarray, transpose: bool) -> np.ndarray:
    """matrix @ vector, or matrix^T @ vector."""
    size = matrix.shape[1] if transpose else matrix.shape[0]
    out = np.zeros(size)
    for i in range(matrix.shape[0]):
        for j in range(matrix.shape[1]):
            if transpose:
                out[j] += matrix[i, j] * vector[i]
            else:
                out[i] += matrix[i, j] * vector[j]
    return out


@njit(cache=True)
def active_set_solve(
    a: np.ndarray,
    state_hessians: np.ndarray,
    state_linear: np.ndarray,
    input_hessians: np.ndarray,
    input_linear: np.ndarray,
    input_matrices: np.ndarray,
    offsets: np.ndarray,
    x0: np.ndarray,
    rows: np.ndarray,
    row_bounds: np.ndarray,
    active: np.ndarray,
    states: np.ndarray,
    inputs: np.ndarray,
) -> bool:
    """The :class:`HorizonQp` problem with the rows ``rows[k] v_k <= row_bounds[k]`` marked
    ``active`` held as equalities and the others dropped, by a Riccati recursion with the
    stage's equality rows in its KKT system; states (N+1, nx) and inputs (N, nv) written in
    place. True iff the point keeps every dropped row and the held rows' multipliers are
    non-negative (both to ``KKT_TOLERANCE``): then it is the QP's solution."""
    n, nx, nv = input_matrices.shape[0], a.shape[0], input_matrices.shape[2]
    n_rows = rows.shape[1]
    gains = np.zeros((n, nv + n_rows, nx))  # (K; L): v_k = K x_k + k, multipliers L x_k + l
    feeds = np.zeros((n, nv + n_rows))
    held = np.zeros((n, n_rows), dtype=np.int64)
    counts = np.zeros(n, dtype=np.int64)
    value_hessian = state_hessians[n - 1].copy()  # V_N(x) = 1/2 x^T P x + p^T x
    value_linear = state_linear[n - 1].copy()
    gain, feed = np.zeros((nv, nx)), np.zeros(nv)
    for k in range(n - 1, -1, -1):
        b = input_matrices[k]
        to_go = _apply(value_hessian, offsets[k], False)  # P d + p
        for i in range(nx):
            to_go[i] += value_linear[i]
        weighted_b = _product(value_hessian, b, False)  # P B
        quu = _product(b, weighted_b, True)  # H + B^T P B
        qux = _product(weighted_b, a, True)  # B^T P a
        qu = _apply(b, to_go, True)  # g + B^T (P d + p)
        for i in range(nv):
            qu[i] += input_linear[k, i]
            for j in range(nv):
                quu[i, j] += input_hessians[k, i, j]
        m = 0
        for r in range(n_rows):
            if active[k, r]:
                held[k, m] = r
                m += 1
        counts[k] = m
        kkt = np.zeros((nv + m, nv + m))
        rhs = np.zeros((nv + m, nx + 1))
        for i in range(nv):
            for j in range(nv):
                kkt[i, j] = quu[i, j]
            for j in range(nx):
                rhs[i, j] = -qux[i, j]
            rhs[i, nx] = -qu[i]
        for i in range(m):
            for j in range(nv):
                kkt[nv + i, j] = rows[k, held[k, i], j]
                kkt[j, nv + i] = rows[k, held[k, i], j]
            rhs[nv + i, nx] = row_bounds[k, held[k, i]]
        if not solve_in_place(kkt, rhs):  # the held rows are dependent: PIQP decides
            return False
        for i in range(nv + m):
            for j in range(nx):
                gains[k, i, j] = rhs[i, j]
            feeds[k, i] = rhs[i, nx]
        if k == 0:
            break
        # V_k of v = K x + k: the stage cost, the input's and V_{k+1}'s
        for i in range(nv):
            for j in range(nx):
                gain[i, j] = rhs[i, j]
            feed[i] = rhs[i, nx]
        cross = _product(gain, quu, True)  # K^T Quu
        linear_parts = (
            _apply(a, to_go, True), _apply(cross, feed, False), _apply(gain, qu, True),
            _apply(qux, feed, True),
        )  # fmt: skip
        gain_qux = _product(gain, qux, True)  # K^T Qux
        hessian_parts = (
            _product(a, _product(value_hessian, a, False), True),
            _product(cross, gain, False),
        )
        for i in range(nx):
            value_linear[i] = state_linear[k - 1, i]
            for part in linear_parts:
                value_linear[i] += part[i]
        for i in range(nx):
            for j in range(i, nx):
                total = 2.0 * (state_hessians[k - 1, i, j] + gain_qux[i, j] + gain_qux[j, i])
                for part in hessian_parts:
                    total += part[i, j] + part[j, i]
                value_hessian[i, j] = value_hessian[j, i] = 0.5 * total
    x = x0.copy()
    for j in range(nx):
        states[0, j] = x[j]
    solution = np.zeros(nv + n_rows)
    for k in range(n):
        m = counts[k]
        for i in range(nv + m):
            total = feeds[k, i]
            for j in range(nx):
                total += gains[k, i, j] * x[j]
            solution[i] = total
            if i >= nv and total < -KKT_TOLERANCE:  # a held row's multiplier
                return False
        for r in range(n_rows):
            if not active[k, r]:
                value = 0.0
                for j in range(nv):
                    value += rows[k, r, j] * solution[j]
                if value > row_bounds[k, r] + KKT_TOLERANCE:
                    return False
        moved = _apply(a, x, False)
        for i in range(nx):
            total = moved[i] + offsets[k, i]
            for j in range(nv):
                total += input_matrices[k, i, j] * solution[j]
            x[i] = total
            states[k + 1, i] = total
        for j in range(nv):
            inputs[k, j] = solution[j]
    return True


class StageData(NamedTuple):
    """One period's QP data over the horizon: ``x0`` (nx,), ``offsets`` d_k (N, nx),
    ``state_linear`` s_k of x_1..x_N (N, nx), ``input_hessians`` H_k (N, nv, nv),
    ``input_linear`` g_k (N, nv), ``input_matrices`` B_k (N, nx, nv), input bounds (N, nv),
    and, for a QP with rows, ``rows`` C_k (N, rows, nv) and ``row_bounds`` c_k (N, rows)."""

    x0: np.ndarray
    offsets: np.ndarray
    state_linear: np.ndarray
    input_hessians: np.ndarray
    input_linear: np.ndarray
    input_matrices: np.ndarray
    input_lower: np.ndarray
    input_upper: np.ndarray
    rows: np.ndarray | None = None
    row_bounds: np.ndarray | None = None


class HorizonQp:
    """A stage-ordered sparse QP over N steps, z = [x_0 v_0 x_1 v_1 ... v_{N-1} x_N]:

        min  sum_{k=1}^{N} (1/2 x_k^T S_k x_k + s_k^T x_k)
             + sum_{k=0}^{N-1} (1/2 v_k^T H_k v_k + g_k^T v_k)
        s.t. x_0 = x(t),  x_{k+1} = a x_k + B_k v_k + d_k,  C_k v_k <= c_k,  lo_k <= v_k <= up_k

    S_k and a are fixed; H_k, B_k (entries in ``input_mask``) and C_k (entries in ``row_mask``)
    may change every call, with a fixed sparsity. Each call first tries the last call's active
    set shifted by one step and as it was (module docstring), then PIQP, set up once and then
    only updated.
    Every call is checked for shape and finiteness before PIQP sees it (a ``solve`` after a bad
    ``setup`` can take the interpreter down); after a failed solve the solver is rebuilt on the
    next call (a failure can leave PIQP's internal state unusable).
    """

    def __init__(
        self,
        a: np.ndarray,
        state_hessians: Sequence[np.ndarray],
        input_mask: np.ndarray,
        row_mask: np.ndarray | None,
        max_iter: int,
    ):
        self.steps = len(state_hessians)
        self.nx, self.nv = a.shape[0], input_mask.shape[1]
        self.rows = 0 if row_mask is None else row_mask.shape[0]
        n, nx, nv = self.steps, self.nx, self.nv
        self.size = n * (nx + nv) + nx
        x_at = [k * (nx + nv) for k in range(n + 1)]
        v_at = [k * (nx + nv) + nx for k in range(n)]
        dense_r, dense_c = np.nonzero(np.ones((nv, nv)))
        p_r, p_c, p_fixed = [], [], []
        for k, hessian in enumerate(state_hessians, start=1):
            r, c = np.nonzero(hessian)
            p_r += [r + x_at[k]]
            p_c += [c + x_at[k]]
            p_fixed += [hessian[r, c]]
        p_r += [dense_r + v_at[k] for k in range(n)]
        p_c += [dense_c + v_at[k] for k in range(n)]
        self._p_fixed = np.concatenate(p_fixed)
        self.p, self._p_order = index_map(
            np.concatenate(p_r), np.concatenate(p_c), (self.size,) * 2
        )
        a_r, a_c = np.nonzero(a)
        eye = np.arange(nx)
        e_r, e_c, e_fixed = [eye], [eye], [np.ones(nx)]
        for k in range(n):
            e_r += [a_r + nx * (k + 1), eye + nx * (k + 1)]
            e_c += [a_c + x_at[k], eye + x_at[k + 1]]
            e_fixed += [-a[a_r, a_c], np.ones(nx)]
        self._input_mask = input_mask
        m_r, m_c = np.nonzero(input_mask)
        e_r += [m_r + nx * (k + 1) for k in range(n)]
        e_c += [m_c + v_at[k] for k in range(n)]
        self._a_fixed = np.concatenate(e_fixed)
        self.a, self._a_order = index_map(
            np.concatenate(e_r), np.concatenate(e_c), (nx * (n + 1), self.size)
        )
        self.g: scipy.sparse.csc_matrix | None = None
        self._row_mask = row_mask
        if row_mask is not None:
            g_r, g_c = np.nonzero(row_mask)
            self.g, self._g_order = index_map(
                np.concatenate([g_r + k * self.rows for k in range(n)]),
                np.concatenate([g_c + v_at[k] for k in range(n)]),
                (n * self.rows, self.size),
            )
        self._x_index = (np.array(x_at)[:, None] + np.arange(nx)).ravel()  # x_0..x_N in z
        self._v_index = (np.array(v_at)[:, None] + np.arange(nv)).ravel()  # v_0..v_{N-1} in z
        self._max_iter = max_iter
        self._solver: piqp.SparseSolver | None = None
        self._a_model = np.ascontiguousarray(a, dtype=float)
        self._state_hessians = np.array(state_hessians, dtype=float)
        # the rows C_k, then the input bounds as rows: -v <= -lo, v <= up
        every = self.rows + 2 * nv
        self._all_rows = np.zeros((n, every, nv))
        self._all_rows[:, self.rows : self.rows + nv] = -np.eye(nv)
        self._all_rows[:, self.rows + nv :] = np.eye(nv)
        self._all_bounds = np.zeros((n, every))
        self._active = np.zeros((n, every), dtype=bool)

    def reset(self) -> None:
        """Forget the set-up solver and the active set: the next solve starts cold (no active
        row guessed, new setup, new scaling)."""
        self._solver = None
        self._active[:] = False

    def solve(self, stages: StageData) -> tuple[tuple[np.ndarray, np.ndarray] | None, int]:
        """((states (N+1, nx), inputs (N, nv)) or None, PIQP's interior-point iterations: 0
        when an active-set guess solved the QP)."""
        (x0, offsets, state_linear, input_hessians, input_linear, input_matrices, input_lower,
         input_upper, rows, row_bounds) = stages  # fmt: skip
        n, nx, nv = self.steps, self.nx, self.nv
        shapes = [
            (x0, (nx,)), (offsets, (n, nx)), (state_linear, (n, nx)),
            (input_hessians, (n, nv, nv)), (input_linear, (n, nv)), (input_matrices, (n, nx, nv)),
            (input_lower, (n, nv)), (input_upper, (n, nv)),
        ]  # fmt: skip
        if self.g is not None:
            if rows is None or row_bounds is None:
                return None, 0
            shapes += [(rows, (n, self.rows, nv)), (row_bounds, (n, self.rows))]
        if any(np.shape(value) != shape for value, shape in shapes):
            return None, 0
        bounds = (input_lower, input_upper)  # may be infinite, never NaN
        if any(np.isnan(value).any() for value in bounds) or not all(
            np.isfinite(value).all()
            for value, _ in shapes
            if value is not bounds[0] and (value is not bounds[1])
        ):
            return None, 0
        r = self.rows
        if rows is not None and row_bounds is not None:
            self._all_rows[:, :r] = rows
            self._all_bounds[:, :r] = row_bounds
        self._all_bounds[:, r : r + nv] = -input_lower
        self._all_bounds[:, r + nv :] = input_upper
        states, inputs = np.empty((n + 1, nx)), np.empty((n, nv))
        arrays = [
            np.ascontiguousarray(value, dtype=float)
            for value in (state_linear, input_hessians, input_linear, input_matrices, offsets, x0)
        ]
        shifted = np.vstack([self._active[1:], self._active[-1:]])
        for guess in (shifted, self._active):
            if guess is self._active and np.array_equal(guess, shifted):
                break
            if active_set_solve(
                self._a_model, self._state_hessians, arrays[0], arrays[1], arrays[2], arrays[3],
                arrays[4], arrays[5], self._all_rows, self._all_bounds, guess, states, inputs,
            ):  # fmt: skip
                self._active = guess
                return (states, inputs), 0
        return self._solve_piqp(stages)

    def _solve_piqp(self, stages: StageData) -> tuple[tuple[np.ndarray, np.ndarray] | None, int]:
        """The QP by PIQP (as :meth:`solve`); its active rows are the next guess."""
        (x0, offsets, state_linear, input_hessians, input_linear, input_matrices, input_lower,
         input_upper, rows, row_bounds) = stages  # fmt: skip
        n, nx, nv = self.steps, self.nx, self.nv
        c = np.zeros(self.size)
        lower, upper = np.full(self.size, -np.inf), np.full(self.size, np.inf)
        c[self._x_index[nx:]] = state_linear.ravel()
        c[self._v_index] = input_linear.ravel()
        lower[self._v_index], upper[self._v_index] = input_lower.ravel(), input_upper.ravel()
        b = np.concatenate([x0, offsets.ravel()])
        self.p.data[:] = np.concatenate([self._p_fixed, input_hessians.ravel()])[self._p_order]
        self.a.data[:] = np.concatenate(
            [self._a_fixed, -input_matrices[:, self._input_mask].ravel()]
        )[self._a_order]
        h_u = None
        if self.g is not None and rows is not None and row_bounds is not None:
            assert self._row_mask is not None
            self.g.data[:] = rows[:, self._row_mask].ravel()[self._g_order]
            h_u = row_bounds.ravel()
        if self._solver is None:
            self._solver = piqp.SparseSolver()
            self._solver.settings.verbose = False
            self._solver.settings.max_iter = self._max_iter
            self._solver.settings.preconditioner_reuse_on_update = True
            # the block-tridiagonal KKT of a horizon: PIQP's stage-wise factorisation
            self._solver.settings.kkt_solver = piqp.sparse_multistage
            self._solver.setup(self.p, c, self.a, b, self.g, None, h_u, lower, upper)
        else:
            self._solver.update(
                P=self.p, c=c, A=self.a, b=b, G=self.g, h_u=h_u, x_l=lower, x_u=upper
            )
        status = self._solver.solve()
        result = self._solver.result
        iterations = int(result.info.iter)
        if status != piqp.PIQP_SOLVED:
            self._solver = None
            return None, iterations
        z = np.array(result.x)
        inputs = z[self._v_index].reshape(n, nv)
        # active: a multiplier larger than the row's distance to its bound (complementarity
        # drives one of the two to zero; an interior point leaves both at the tolerance)
        distance = self._all_bounds - np.einsum("kij,kj->ki", self._all_rows, inputs)
        multipliers = [
            np.array(result.z_u).reshape(n, self.rows),
            np.array(result.z_bl)[self._v_index].reshape(n, nv),
            np.array(result.z_bu)[self._v_index].reshape(n, nv),
        ]
        self._active = np.concatenate(multipliers, axis=1) > distance
        return (z[self._x_index].reshape(n + 1, nx), inputs), iterations
