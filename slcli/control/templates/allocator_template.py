"""Template of an allocator plugin (slcli.control.interfaces.Allocator, report §3.2).

Copy this file and allocator_template.yaml, rename the class, and change :meth:`allocate`. As
shipped it is the least-norm split of eq. 20 with each cable's share scaled by ``weights``
(a weighted pseudo-inverse: F = W G^T (G W G^T)^-1 w); equal weights give eq. 20 exactly. It
keeps no separation and declares no constraint rows, so ``slcli analyze`` says it cannot
linearise it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, ClassVar

import numpy as np

from slcli.control.allocation import AllocationGeometry, AllocationResult, ExtraRows
from slcli.control.interfaces import Capability
from slcli.rules import POSITIVE


@dataclass
class TemplateAllocator:
    """Weighted least-norm allocation: a starting point for a new allocator."""

    capabilities: ClassVar[frozenset[Capability]] = frozenset()

    #: relative share of each cable (one per quadrotor; empty: all equal)
    weights: Annotated[Sequence[float], POSITIVE] = ()
    model_offsets: bool = True  # the hover trim balances the cable offsets
    _geometry: AllocationGeometry | None = field(init=False, default=None)
    _split: np.ndarray = field(init=False, default_factory=lambda: np.zeros((0, 6)))

    @property
    def safety_distance_m(self) -> float:
        return 0.0  # no separation is kept

    @property
    def geometry(self) -> AllocationGeometry:
        if self._geometry is None:
            raise RuntimeError("TemplateAllocator: reset() before use")
        return self._geometry

    def reset(self, geometry: AllocationGeometry) -> None:
        """The team changed (a run starts, or a fault removed cables): precompute the split."""
        self._geometry = geometry
        weights = np.ones(geometry.n) if len(self.weights) == 0 else np.asarray(self.weights)
        if weights.size != geometry.n:
            raise ValueError(f"weights: {weights.size} entries for {geometry.n} cables")
        w = np.repeat(weights.astype(float), 3)
        g = geometry.g
        self._split = (w[:, None] * g.T) @ np.linalg.inv((g * w) @ g.T)

    def warm_start(self, forces_body_N: np.ndarray) -> None:
        """Nothing to continue from: the split has no state."""

    def allocate(
        self,
        wrench_body: np.ndarray,
        quad_offsets_body: np.ndarray,
        extra: ExtraRows | None = None,
    ) -> AllocationResult:
        """Cable forces (n, 3) [N], load body frame, for the body-frame wrench (F, M)."""
        start = time.perf_counter()
        forces = (self._split @ wrench_body).reshape(-1, 3)
        return AllocationResult(forces, solve_time_us=(time.perf_counter() - start) * 1e6)
