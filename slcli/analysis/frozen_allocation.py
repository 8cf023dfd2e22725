"""The allocation (eq. 17-22) with its active set frozen, as ``slcli analyze`` linearises it.

The rows binding at the trim are held as equalities and the allocation is the exact solution map
of "min |c|^2 s.t. h_A(F_LN(w) + N c) = 0", solved by Newton's method to machine precision.
Finite differences through the warm-started interior-point solver instead would carry its
tolerance (~1e-8) into derivatives taken with 1e-6 steps; the frozen map has no such noise and is
what the solver converges to while the active set does not change.
"""

from __future__ import annotations

import numpy as np

from slcli.control.allocation import AllocationGeometry, AllocationResult, ExtraRows
from slcli.control.interfaces import ConstrainedAllocator


class FrozenActiveSetAllocator:
    """Eq. 22 with the rows ``active`` held as equalities and the others dropped: the solution
    map of the QP sequence while its active set does not change (an :class:`Allocator`)."""

    def __init__(self, allocator: ConstrainedAllocator, active: np.ndarray, start: np.ndarray):
        self._allocator = allocator
        self.active = np.asarray(active, dtype=np.int64)
        self._start = start.copy()
        self.multipliers = np.zeros(self.active.size)

    def reset(self, geometry: AllocationGeometry) -> None:  # the geometry is the allocator's
        pass

    def solve(self, f_ln: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """c with h_A(F_LN + N c) = 0 and 2 c + J_A^T lambda = 0 (KKT), by Newton's method."""
        c = self._start.copy()
        m = self.active.size
        if m == 0:
            return np.zeros_like(c)
        for _ in range(60):
            values, jacobian = self._allocator.constraint_values(f_ln, c, offsets)
            h, j = values[self.active], jacobian[self.active]
            kkt = np.block([[2.0 * np.eye(c.size), j.T], [j, np.zeros((m, m))]])
            rhs = np.concatenate([np.zeros(c.size), j @ c - h])
            solution = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
            step = solution[: c.size] - c
            c, self.multipliers = solution[: c.size], solution[c.size :]
            if float(np.max(np.abs(step))) < 1e-14 * max(1.0, float(np.max(np.abs(c)))):
                break
        return c

    def allocate(
        self,
        wrench_body: np.ndarray,
        quad_offsets_body: np.ndarray,
        extra: ExtraRows | None = None,
    ) -> AllocationResult:
        f_ln = self._allocator.geometry.least_norm(wrench_body)
        c = self.solve(f_ln, quad_offsets_body)
        return AllocationResult(self._allocator.forces_from(f_ln, c).reshape(-1, 3))
