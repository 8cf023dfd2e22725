"""The allocation's QP (eq. 22 linearised) solved on a guessed active set, compiled.

From one period to the next the allocation's rows that bind rarely change: the separation rows
bind in every period of §5.1. With the guessed binding rows held as equalities and the others
dropped, min 1/2 x^T P x + q^T x is an equality-constrained QP with a closed-form solution
(:func:`equality_qp_point`). If that point keeps every dropped row and bound and every held row
has a non-negative multiplier, it satisfies the QP's KKT conditions and, the QP being strictly
convex, is its solution: PIQP would return the same point to its tolerance. Otherwise the
caller solves the QP with PIQP, whose binding rows are the next guess.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from slcli.control.linear_solve import solve_in_place

#: the point's dropped rows and held multipliers must hold to PIQP's default eps_abs
KKT_TOLERANCE = 1e-8


@njit(cache=True)
def equality_qp_point(
    inverse_hessian: np.ndarray,
    q: np.ndarray,
    g: np.ndarray,
    h: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    held: np.ndarray,
    at_lower: np.ndarray,
    at_upper: np.ndarray,
    x: np.ndarray,
) -> bool:
    """min 1/2 x^T P x + q^T x s.t. G x <= h, lower <= x <= upper, with the rows ``held`` and
    the bounds ``at_lower`` / ``at_upper`` as equalities: x = -P^-1 (q + A^T l), A P^-1 A^T l =
    -(b + A P^-1 q). Writes the point into ``x``; True when it is the QP's
    solution (the dropped rows and bounds hold, every multiplier l >= 0)."""
    n = q.size
    # the held constraints as rows A x = b: G's rows, then the bounds as +e_i for an upper and
    # -e_i for a lower bound, so that every multiplier is >= 0
    k = int(held.sum() + at_lower.sum() + at_upper.sum())
    a, b = np.zeros((k, n)), np.zeros(k)
    j = 0
    for r in range(g.shape[0]):
        if held[r]:
            for i in range(n):
                a[j, i] = g[r, i]
            b[j] = h[r]
            j += 1
    for i in range(n):
        if at_upper[i]:
            a[j, i], b[j] = 1.0, upper[i]
            j += 1
        if at_lower[i]:
            a[j, i], b[j] = -1.0, -lower[i]
            j += 1
    free = -(inverse_hessian @ q)
    multipliers = np.zeros(k)
    if k:
        projected = inverse_hessian @ a.T  # P^-1 A^T
        schur = a @ projected  # A P^-1 A^T l = A P^-1 (-q) - b
        rhs = (a @ free - b).reshape(k, 1)
        if not solve_in_place(schur, rhs):  # the held rows are dependent: PIQP decides
            return False
        multipliers = rhs.ravel()  # (k, 1) C-ordered: a contiguous (k,) for the product below
        free = free - projected @ multipliers
    x[:] = free
    for c in range(k):
        if multipliers[c] < -KKT_TOLERANCE:
            return False
    for r in range(g.shape[0]):
        if held[r]:
            continue
        value = 0.0
        for i in range(n):  # (G is column-major, PIQP's layout: its rows are strided)
            value += g[r, i] * x[i]
        if value > h[r] + KKT_TOLERANCE:
            return False
    for i in range(n):
        if not at_upper[i] and x[i] > upper[i] + KKT_TOLERANCE:
            return False
        if not at_lower[i] and x[i] < lower[i] - KKT_TOLERANCE:
            return False
    return True
