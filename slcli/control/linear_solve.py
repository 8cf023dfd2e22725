"""A small dense linear solve in compiled code, for the active-set QPs of the allocation
(:mod:`slcli.control.dense_active_set`) and the MPCs (:mod:`slcli.control.horizon_qp`)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def solve_in_place(matrix: np.ndarray, rhs: np.ndarray) -> bool:
    """matrix^-1 rhs into ``rhs`` (both overwritten) by Gaussian elimination with partial
    pivoting; False if a pivot is negligible (dependent rows). A few lines instead of
    np.linalg.solve, whose compiled LAPACK binding also costs seconds of compile."""
    size, width = matrix.shape[0], rhs.shape[1]
    scale = np.abs(matrix).max()
    for col in range(size):
        pivot = col + np.argmax(np.abs(matrix[col:, col]))
        if abs(matrix[pivot, col]) <= 1e-12 * scale:
            return False
        for j in range(size):
            matrix[col, j], matrix[pivot, j] = matrix[pivot, j], matrix[col, j]
        for j in range(width):
            rhs[col, j], rhs[pivot, j] = rhs[pivot, j], rhs[col, j]
        for row in range(col + 1, size):
            factor = matrix[row, col] / matrix[col, col]
            if factor != 0.0:
                for j in range(col, size):
                    matrix[row, j] -= factor * matrix[col, j]
                for j in range(width):
                    rhs[row, j] -= factor * rhs[col, j]
    for row in range(size - 1, -1, -1):
        for j in range(width):
            total = rhs[row, j]
            for i in range(row + 1, size):
                total -= matrix[row, i] * rhs[i, j]
            rhs[row, j] = total / matrix[row, row]
    return True
