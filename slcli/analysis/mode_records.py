"""The records of ``slcli analyze``: one closed-loop mode and the kick that validates it, shared by
the analysis (:mod:`slcli.analysis.modes`) and its figures (:mod:`slcli.analysis.modes_plots`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class Mode:
    discrete: complex  # eigenvalue mu of the period map
    continuous: complex  # ln(mu) / T_opt [1/s]
    frequency_hz: float  # |Im lambda| / 2 pi
    natural_frequency_hz: float  # |lambda| / 2 pi
    damping_ratio: float  # -Re lambda / |lambda|
    time_constant_s: float  # 1 / -Re lambda (inf if not decaying)
    dominant_states: list[tuple[str, float]]  # (name, participation), largest first
    right: np.ndarray  # right eigenvector (minimal coordinates)
    left: np.ndarray  # left eigenvector, scaled so that left^H right = 1

    def as_dict(self) -> dict[str, Any]:
        return {
            "frequency_hz": self.frequency_hz,
            "damping_ratio": self.damping_ratio,
            "eigenvalue": [self.continuous.real, self.continuous.imag],
            "discrete_eigenvalue": [self.discrete.real, self.discrete.imag],
            "natural_frequency_hz": self.natural_frequency_hz,
            "time_constant_s": self.time_constant_s,
            "dominant_states": [{"state": s, "participation": p} for s, p in self.dominant_states],
        }


@dataclass
class KickValidation:
    """The nonlinear loop (real warm-started allocation) after a kick along a mode."""

    state: str  # the signal fitted: the pose coordinate the kick moves most
    kick_size: float  # its initial deviation (m or rad)
    duration_s: float
    linear_frequency_hz: float
    nonlinear_frequency_hz: float
    linear_decay_per_s: float  # -Re lambda
    nonlinear_decay_per_s: float
    frequency_error: float  # relative
    decay_error: float  # relative
    relaxed_periods: int
    t_s: np.ndarray
    signal: np.ndarray  # nonlinear response of ``state``
    prediction: np.ndarray  # the linear model's response to the same kick
    tolerance: float  # the relative error above which the linear model is not confirmed

    @property
    def mismatch(self) -> str:
        """The errors above :attr:`tolerance`, e.g. "decay 34.0 % > 10 %" ("": the kick
        confirms the linear model)."""
        errors = (("frequency", self.frequency_error), ("decay", self.decay_error))
        return ", ".join(
            f"{name} {100 * error:.1f} % > {100 * self.tolerance:g} %"
            for name, error in errors
            if not error <= self.tolerance  # a NaN fit is a mismatch too
        )

    def as_dict(self) -> dict[str, Any]:
        keys = (
            "state", "kick_size", "duration_s", "linear_frequency_hz", "nonlinear_frequency_hz",
            "linear_decay_per_s", "nonlinear_decay_per_s", "frequency_error", "decay_error",
            "relaxed_periods", "tolerance", "mismatch",
        )  # fmt: skip
        return {k: getattr(self, k) for k in keys}
