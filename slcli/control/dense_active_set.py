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

#: the point's dropped rows and held multipliers must hold to PIQP's default eps_abs
KKT_TOLERANCE = 1e-8
#: a pivot of the held rows' Schur complement below this (relative to its diagonal): the held
#: rows are linearly dependent and the guess is rejected (PIQP decides)
PIVOT_TOLERANCE = 1e-10


@njit(cache=True)
def _held_rows(
    g: np.ndarray, held: np.ndarray, at_lower: np.ndarray, at_upper: np.ndarray
) -> np.ndarray:
    """The held constraints as rows a x = b of one matrix (G's rows, then the bounds as
    +e_i for an upper and -e_i for a lower bound, so that every multiplier is >= 0)."""
    n = g.shape[1]
    count = int(held.sum() + at_lower.sum() + at_upper.sum())
    rows = np.zeros((count, n))
    k = 0
    for r in range(g.shape[0]):
        if held[r]:
            for i in range(n):
                rows[k, i] = g[r, i]
            k += 1
    for i in range(n):
        if at_upper[i]:
            rows[k, i] = 1.0
            k += 1
        if at_lower[i]:
            rows[k, i] = -1.0
            k += 1
    return rows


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
    -(b + A P^-1 q), by Cholesky. Writes the point into ``x``; True when it is the QP's
    solution (the dropped rows and bounds hold, every multiplier l >= 0)."""
    n = q.size
    a = _held_rows(g, held, at_lower, at_upper)
    k = a.shape[0]
    b = np.empty(k)
    j = 0
    for r in range(g.shape[0]):
        if held[r]:
            b[j] = h[r]
            j += 1
    for i in range(n):
        if at_upper[i]:
            b[j] = upper[i]
            j += 1
        if at_lower[i]:
            b[j] = -lower[i]
            j += 1
    free = -(inverse_hessian @ q)
    multipliers = np.zeros(k)
    if k:
        projected = inverse_hessian @ a.T  # P^-1 A^T
        schur = a @ projected
        rhs = a @ free - b  # A P^-1 (-q) - b = A P^-1 A^T l
        chol = np.zeros((k, k))
        for c in range(k):
            total = schur[c, c]
            for m in range(c):
                total -= chol[c, m] * chol[c, m]
            if total <= PIVOT_TOLERANCE * max(schur[c, c], 1.0):
                return False
            chol[c, c] = np.sqrt(total)
            for r in range(c + 1, k):
                total = schur[r, c]
                for m in range(c):
                    total -= chol[r, m] * chol[c, m]
                chol[r, c] = total / chol[c, c]
        forward = np.zeros(k)
        for r in range(k):
            total = rhs[r]
            for m in range(r):
                total -= chol[r, m] * forward[m]
            forward[r] = total / chol[r, r]
        for r in range(k - 1, -1, -1):
            total = forward[r]
            for m in range(r + 1, k):
                total -= chol[m, r] * multipliers[m]
            multipliers[r] = total / chol[r, r]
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
