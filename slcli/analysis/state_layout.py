"""The closed-loop state that ``slcli analyze`` linearises: the full vector and its minimal
coordinates.

State z (minimal coordinates, relative to the trim): every body's position, velocity, rotation
(3 numbers: the body-frame rotation vector of R*^T R, so q = q* (x) exp(delta / 2)) and body rate,
each rotor speed (eq. 5), the load controller's position-error integral (eq. 16) and each
quadrotor's attitude-error integral e_RI (eq. 34): 12 + 16 n + 3 + 3 n numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slcli.model.rotation import quaternion_exp, quaternion_log, quaternion_product
from slcli.model.state import LOAD_SIZE, OMEGA, POS, QUAD_SIZE, QUAT, ROTORS, quad_base


@dataclass(frozen=True)
class StateLayout:
    """The closed-loop state: full vector [plant x | LQR integral | e_RI (n x 3)] and its
    minimal coordinates (3 per rotation)."""

    n_quadrotors: int
    n_integral: int  # the load controller's state (its get_state vector)
    #: names of the load controller's state entries; None: the eq. 16 integral (int e_p x, y, z)
    controller_names: tuple[str, ...] | None = None

    @property
    def plant_size(self) -> int:
        return LOAD_SIZE + QUAD_SIZE * self.n_quadrotors

    @property
    def full_size(self) -> int:
        return self.plant_size + self.n_integral + 3 * self.n_quadrotors

    @property
    def size(self) -> int:
        return self.full_size - 1 - self.n_quadrotors  # one fewer number per quaternion

    def bodies(self) -> list[tuple[str, int]]:
        return [("load", 0)] + [(f"quad{i}", quad_base(i)) for i in range(self.n_quadrotors)]

    def segments(self) -> list[tuple[int, int, bool]]:
        """(full start, full length, is a quaternion) in order; minimal sizes 3 per quaternion."""
        out: list[tuple[int, int, bool]] = []
        for body, base in self.bodies():
            out += [(base + POS, 6, False), (base + QUAT, 4, True), (base + OMEGA, 3, False)]
            if body != "load":
                out.append((base + ROTORS, 4, False))
        out.append((self.plant_size, self.n_integral + 3 * self.n_quadrotors, False))
        return out

    def names(self) -> list[str]:
        names: list[str] = []
        for body, _ in self.bodies():
            names += [
                f"{body}.{q}_{a}_{u}" for q, u in (("pos", "m"), ("vel", "mps")) for a in "xyz"
            ]
            names += [f"{body}.rot_{a}_rad" for a in "xyz"]
            names += [f"{body}.rate_{a}_radps" for a in "xyz"]
            if body != "load":
                names += [f"{body}.rotor{k}_radps" for k in range(4)]
        if self.controller_names is None:
            names += [f"lqr.int_pos_{a}_ms" for a in "xyz"[: self.n_integral]]
        else:
            names += list(self.controller_names)
        for i in range(self.n_quadrotors):
            names += [f"quad{i}.e_RI_{a}_rads" for a in "xyz"]
        return names

    def retract(self, base: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """The full state at minimal coordinates ``delta`` from ``base``."""
        full, k = base.copy(), 0
        for start, length, is_quat in self.segments():
            if is_quat:
                full[start : start + 4] = quaternion_product(
                    base[start : start + 4], quaternion_exp(delta[k : k + 3])
                )
                k += 3
            else:
                full[start : start + length] += delta[k : k + length]
                k += length
        return full

    def local(self, base: np.ndarray, full: np.ndarray) -> np.ndarray:
        """Minimal coordinates of ``full`` relative to ``base`` (inverse of :meth:`retract`)."""
        out, k = np.empty(self.size), 0
        for start, length, is_quat in self.segments():
            if is_quat:
                conj = base[start : start + 4] * np.array([1.0, -1.0, -1.0, -1.0])
                out[k : k + 3] = quaternion_log(quaternion_product(conj, full[start : start + 4]))
                k += 3
            else:
                out[k : k + length] = full[start : start + length] - base[start : start + length]
                k += length
        return out

    def shift(self, full: np.ndarray, offset_m: np.ndarray) -> np.ndarray:
        """Every body moved by ``offset_m`` (the plant is translation invariant)."""
        out = full.copy()
        for _, base in self.bodies():
            out[base + POS : base + POS + 3] += offset_m
        return out

    def step_sizes(self, base: np.ndarray, relative_step: float) -> np.ndarray:
        """Finite-difference steps: ``relative_step`` x max(1, |value|) (1 for rotations)."""
        steps, k = np.empty(self.size), 0
        for start, length, is_quat in self.segments():
            if is_quat:
                steps[k : k + 3] = relative_step
                k += 3
            else:
                values = np.abs(base[start : start + length])
                steps[k : k + length] = relative_step * np.maximum(values, 1.0)
                k += length
        return steps
