"""Reference trajectories for the load (report §4, eq. 35).

A pose trajectory is six independent channels (x, y, z [m]; roll, pitch, yaw [rad]), each the
start value plus a superposition of smooth *moves* built from the minimum-jerk polynomial of
eq. 35: a position move goes from the current value to a target in a given time; a velocity
move changes the channel's rate from its current value to a target (position integrates it).
Moves are evaluated in closed form with their first and second derivatives.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Annotated, Any, Protocol

import numpy as np

from slcli.model.rotation import euler_rates_to_body_rates, euler_to_matrix
from slcli.rules import POSITIVE, Length, OneOf

AXES = ("x", "y", "z", "roll", "pitch", "yaw")
MOVE_KINDS = ("position", "velocity")


def min_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 35 normalised to s0 = 0, sf = 1, t_f = 1: (integral, value, 1st, 2nd derivative).

    ``tau`` is clipped to [0, 1]; the integral continues linearly past tau = 1.
    """
    u = np.clip(tau, 0.0, 1.0)
    u2 = u * u  # Horner forms: products only (u**k is a slow power call per element)
    value = u2 * u * (10.0 + u * (-15.0 + 6.0 * u))
    d1 = u2 * (30.0 + u * (-60.0 + 30.0 * u))
    d2 = u * (60.0 + u * (-180.0 + 120.0 * u))
    integral = u2 * u2 * (2.5 + u * (-3.0 + u)) + np.maximum(tau - 1.0, 0.0)
    return integral, value, d1, d2


@dataclass
class Reference:
    """Desired load motion at sample times ``t_s`` (world frame; Euler ZYX of eq. 3)."""

    t_s: np.ndarray
    position_m: np.ndarray  # (N, 3)
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    euler_rad: np.ndarray  # (N, 3)
    euler_rate_radps: np.ndarray

    @cached_property
    def body_rate_radps(self) -> np.ndarray:
        """Desired body angular velocity (N, 3) from the Euler rates."""
        return euler_rates_to_body_rates(self.euler_rad, self.euler_rate_radps)

    @cached_property
    def rotation(self) -> np.ndarray:
        """Desired attitude matrices D_e,des (N, 3, 3), eq. 3."""
        e = self.euler_rad
        return euler_to_matrix(e[:, 0], e[:, 1], e[:, 2])

    def at(self, k: int) -> ReferencePoint:
        """Sample k, with its attitude matrix and body rate."""
        return ReferencePoint(
            float(self.t_s[k]),
            self.position_m[k],
            self.velocity_mps[k],
            self.acceleration_mps2[k],
            self.rotation[k],
            self.body_rate_radps[k],
        )


@dataclass(frozen=True)
class ReferencePoint:
    """The desired load motion at one time (what the load controller reads)."""

    t_s: float
    position_m: np.ndarray
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    rotation: np.ndarray  # (3, 3) desired attitude
    body_rate_radps: np.ndarray


class Trajectory(Protocol):
    """Trajectory plugin interface: the desired load motion at given times."""

    @property
    def height_agl_m(self) -> float | None:
        """The load's target height above the terrain [m] if the reference follows the terrain
        (the run then starts on it, and its AGL error is measured against it), else None."""
        ...

    def sample(self, t_s: np.ndarray) -> Reference: ...


@dataclass
class Move:
    """One eq. 35 transition of all six channels, starting at ``start_time_s``.

    ``kind: position``: each channel goes to ``target`` (x, y, z [m], roll, pitch, yaw [deg]).
    ``kind: velocity``: each channel's rate goes to ``target`` (m/s, deg/s).
    A ``null`` entry leaves that channel alone.
    """

    kind: Annotated[str, OneOf(*MOVE_KINDS)] = "position"
    start_time_s: float = 0.0
    duration_s: Annotated[float, POSITIVE] = 20.0
    target: Annotated[Sequence[float | None], Length(6)] = (None, None, None, None, None, None)


def _to_si(values: Sequence[float | None]) -> np.ndarray:
    """Targets in config units (m, deg) to SI (m, rad); None -> nan."""
    out = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
    out[3:] = np.radians(out[3:])
    return out


@dataclass
class PoseTrajectory:
    """Start pose plus a list of moves (report §4; §5.1 and §5.3 references)."""

    start: Annotated[Sequence[float], Length(6)] = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    moves: Sequence[Move | dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._start = _to_si(self.start)
        moves = [m if isinstance(m, Move) else Move(**m) for m in self.moves]
        validate_moves(moves)
        self._moves = sorted(moves, key=lambda m: m.start_time_s)
        # Each move's per-channel change: target minus the value (or rate) the earlier moves give.
        self._deltas: list[np.ndarray] = []
        for move in self._moves:
            target = _to_si(move.target)
            before = self._evaluate(np.array([move.start_time_s]))
            current = before[0][0] if move.kind == "position" else before[1][0]
            self._deltas.append(np.where(np.isnan(target), 0.0, target - current))

    def _evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(value, rate, acceleration), each (N, 6): the start plus the superposition of the
        moves, i.e. the time profiles of the moves (N x M) times their deltas (M x 6). While
        the deltas are being set up, only the moves that have one so far count."""
        moves = self._moves[: len(self._deltas)]
        profiles = np.empty((3, t.size, len(moves)))
        for m, move in enumerate(moves):
            duration = move.duration_s
            integral, s, ds, dds = min_jerk((t - move.start_time_s) / duration)
            if move.kind == "position":
                profiles[:, :, m] = s, ds / duration, dds / duration**2
            else:
                profiles[:, :, m] = integral * duration, s, ds / duration
        deltas = np.array(self._deltas, dtype=float).reshape(-1, 6)
        value = profiles[0] @ deltas
        value += self._start
        return value, profiles[1] @ deltas, profiles[2] @ deltas

    @property
    def height_agl_m(self) -> None:
        """An absolute reference: no target height above the terrain."""
        return None

    def sample(self, t_s: np.ndarray) -> Reference:
        t = np.asarray(t_s, dtype=float)
        value, rate, accel = self._evaluate(t)
        return Reference(t, value[:, :3], rate[:, :3], accel[:, :3], value[:, 3:], rate[:, 3:])


def validate_moves(moves: Sequence[Move]) -> None:
    for k, move in enumerate(moves):
        if move.kind not in MOVE_KINDS:
            raise ValueError(
                f"scenario.trajectory.moves[{k}].kind={move.kind!r}: allowed position, velocity"
            )
        if not (move.duration_s > 0 and math.isfinite(move.duration_s)):
            raise ValueError(
                f"scenario.trajectory.moves[{k}].duration_s={move.duration_s}: must be > 0"
            )
        if len(move.target) != 6:
            raise ValueError(
                f"scenario.trajectory.moves[{k}].target has {len(move.target)} entries: "
                f"need 6 ({', '.join(AXES)})"
            )
