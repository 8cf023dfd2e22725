"""External disturbances on the load (report §5.3, eq. 38)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Protocol

import numpy as np

from slcli.rules import NON_NEGATIVE, POSITIVE, Length


class Disturbance(Protocol):
    """Disturbance plugin interface: wrench (F world [N], M world [N m]) at times t, (N, 6)."""

    def sample(self, t_s: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class NoDisturbance:
    def sample(self, t_s: np.ndarray) -> np.ndarray:
        return np.zeros((np.asarray(t_s).size, 6))


def second_order_step(
    tau_s: np.ndarray, natural_frequency_radps: float, damping_ratio: float
) -> np.ndarray:
    """Unit-step response of w^2 / (s^2 + 2 zeta w s + w^2) at times tau >= 0 (0 before)."""
    tau = np.maximum(np.asarray(tau_s, dtype=float), 0.0)
    w, z = natural_frequency_radps, damping_ratio
    if z < 1.0:
        wd = w * math.sqrt(1.0 - z * z)
        y = 1.0 - np.exp(-z * w * tau) * (
            np.cos(wd * tau) + z / math.sqrt(1.0 - z * z) * np.sin(wd * tau)
        )
    elif z == 1.0:
        y = 1.0 - np.exp(-w * tau) * (1.0 + w * tau)
    else:
        r = math.sqrt(z * z - 1.0)
        s1, s2 = -w * (z - r), -w * (z + r)
        y = 1.0 + (s2 * np.exp(s1 * tau) - s1 * np.exp(s2 * tau)) / (s1 - s2)
    return np.where(np.asarray(tau_s) >= 0.0, y, 0.0)


@dataclass(frozen=True)
class FilteredStep:
    """A step wrench switched on at ``start_time_s`` and smoothed by H_f(s) (eq. 38).

    H_f = w^2 / (s^2 + 2 zeta w s + w^2); the report's 225 / (s^2 + 21 s + 225) is w = 15 rad/s,
    zeta = 0.7.
    """

    start_time_s: float = 35.0
    force_N: Annotated[Sequence[float], Length(3)] = (0.0, 2.0, -1.0)
    moment_Nm: Annotated[Sequence[float], Length(3)] = (0.0, 0.0, 0.0)
    natural_frequency_radps: Annotated[float, POSITIVE] = 15.0
    damping_ratio: Annotated[float, NON_NEGATIVE] = 0.7

    def sample(self, t_s: np.ndarray) -> np.ndarray:
        wrench = np.concatenate(
            [np.asarray(self.force_N, float), np.asarray(self.moment_Nm, float)]
        )
        response = second_order_step(
            np.asarray(t_s, dtype=float) - self.start_time_s,
            self.natural_frequency_radps,
            self.damping_ratio,
        )
        return np.outer(response, wrench)


@dataclass(frozen=True)
class Pulse:
    """A constant wrench from ``start_time_s`` for ``duration_s`` (a kick), zero otherwise."""

    start_time_s: Annotated[float, NON_NEGATIVE] = 1.0
    duration_s: Annotated[float, POSITIVE] = 0.5
    force_N: Annotated[Sequence[float], Length(3)] = (0.0, 0.6, 0.0)
    moment_Nm: Annotated[Sequence[float], Length(3)] = (0.0, 0.0, 0.0)

    def sample(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        on = (t >= self.start_time_s) & (t < self.start_time_s + self.duration_s)
        wrench = np.concatenate(
            [np.asarray(self.force_N, float), np.asarray(self.moment_Nm, float)]
        )
        return np.outer(on.astype(float), wrench)
