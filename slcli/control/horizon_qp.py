"""The stage-ordered sparse QP both MPCs solve every period (:mod:`slcli.control.mpc`,
:mod:`slcli.control.mpc_forces`): PIQP set up once over the horizon, then only updated, so the
symbolic factorisation and the scaling carry over between periods."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import piqp
import scipy.sparse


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


class HorizonQp:
    """A stage-ordered sparse QP over N steps, z = [x_0 v_0 x_1 v_1 ... v_{N-1} x_N]:

        min  sum_{k=1}^{N} (1/2 x_k^T S_k x_k + s_k^T x_k)
             + sum_{k=0}^{N-1} (1/2 v_k^T H_k v_k + g_k^T v_k)
        s.t. x_0 = x(t),  x_{k+1} = a x_k + B_k v_k + d_k,  C_k v_k <= c_k,  lo_k <= v_k <= up_k

    S_k and a are fixed; H_k, B_k (entries in ``input_mask``) and C_k (entries in ``row_mask``)
    may change every call, with a fixed sparsity. PIQP is set up once and then only updated.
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

    def reset(self) -> None:
        """Forget the set-up solver: the next solve starts cold (new setup, new scaling)."""
        self._solver = None

    def solve(
        self,
        x0: np.ndarray,
        offsets: np.ndarray,
        state_linear: np.ndarray,
        input_hessians: np.ndarray,
        input_linear: np.ndarray,
        input_matrices: np.ndarray,
        input_lower: np.ndarray,
        input_upper: np.ndarray,
        rows: np.ndarray | None = None,
        row_bounds: np.ndarray | None = None,
    ) -> tuple[tuple[np.ndarray, np.ndarray] | None, int]:
        """((states (N+1, nx), inputs (N, nv)) or None, interior-point iterations).

        ``offsets`` d_k (N, nx), ``state_linear`` s_k of x_1..x_N (N, nx), ``input_hessians``
        H_k (N, nv, nv), ``input_linear`` g_k (N, nv), ``input_matrices`` B_k (N, nx, nv),
        input bounds (N, nv), ``rows`` C_k (N, rows, nv) and ``row_bounds`` c_k (N, rows).
        """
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
        return (z[self._x_index].reshape(n + 1, nx), z[self._v_index].reshape(n, nv)), iterations
