"""Terrain-following reference: carry the load at a constant height above the ground.

The horizontal channels (x, y) and the attitude come from a
:class:`~slcli.scenario.trajectory.PoseTrajectory` (eq. 35 minimum-jerk moves: position moves =
waypoints, velocity moves = a heading and speed profile); the height follows the terrain h under
the desired horizontal position:

    z_des = h(x, y) + h_AGL
    z_des' = grad h . v_xy
    z_des'' = v_xy^T H v_xy + grad h . a_xy

so the LQR feed-forward (m_l a_des + A_l v_des) and the quadrotors' eq. 23 feed-forward stay
consistent with the commanded height.

**Look-ahead smoothing** (``lookahead.enabled``, for steep or rough terrain): the ground profile
g(t) = h(x_des(t), y_des(t)) along the path is replaced by

    S(t) = integral K(u) M(t - u) du,   M(t) = max { g(tau) : t - s <= tau <= t + T_la }

with ``T_la = lookahead.lookahead_s`` (looking ahead along the path: speed x T_la metres) and K the
biweight kernel of half-width ``s = lookahead.smoothing_s <= T_la``. Because K >= 0 has unit mass
and both windows reach at least s, S(t) >= g(t): the smoothed reference never goes below
terrain + h_AGL, it climbs before a hill and descends only after it. S, S' and S'' are computed on
a time grid (``grid_dt_s``) by discrete convolution with K, K', K'' and joined by a C2 quintic
Hermite interpolant, so velocity and acceleration are the exact derivatives of the height.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import BPoly

from slcli.scenario.terrain.surfaces import FlatTerrain, Terrain, height_derivatives
from slcli.scenario.trajectory import Move, PoseTrajectory, Reference, validate_moves

FloatArray = NDArray[np.float64]
KEY = "scenario.trajectory"


@dataclass
class Lookahead:
    """Look-ahead smoothing of the ground profile (see the module docstring)."""

    enabled: bool = False
    lookahead_s: float = 3.0
    smoothing_s: float = 1.5
    grid_dt_s: float = 0.01


@dataclass
class TerrainFollowingTrajectory:
    """Load reference at constant height above the terrain (``Trajectory`` plugin).

    ``start`` = (x [m], y [m], roll, pitch, yaw [deg]). Horizontal motion: the optional
    heading-and-speed shortcut (a velocity move to ``speed_mps`` along ``heading_deg`` starting at
    ``speed_start_s`` over ``speed_ramp_s``, eq. 35) plus any ``moves`` in the PoseTrajectory
    format whose z entry is null (the terrain sets z). ``terrain`` None means flat ground at z = 0.
    ``frame: lonlat`` reads the x, y of ``start`` and of the position moves' targets as WGS84
    longitude, latitude [deg] (waypoints from a map), converted to the terrain's local metres by
    its ``lonlat_to_local`` (the DEM terrains of :mod:`slcli.scenario.terrain.dem`); velocities
    stay in m/s east and north.
    """

    terrain: Terrain | None = None
    height_agl_m: float = 3.0
    start: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    speed_mps: float = 0.0
    heading_deg: float = 0.0
    speed_start_s: float = 1.0
    speed_ramp_s: float = 6.0
    moves: Sequence[Move | dict[str, Any]] = field(default_factory=list)
    lookahead: Lookahead | dict[str, Any] = field(default_factory=Lookahead)
    frame: Literal["local", "lonlat"] = "local"

    def __post_init__(self) -> None:
        self._terrain: Terrain = FlatTerrain(0.0) if self.terrain is None else self.terrain
        if not (isinstance(self.height_agl_m, int | float) and math.isfinite(self.height_agl_m)):
            raise ValueError(f"{KEY}.height_agl_m={self.height_agl_m}: must be a finite number")
        if len(self.start) != 5:
            raise ValueError(
                f"{KEY}.start={list(self.start)}: needs 5 entries "
                "(x, y [m], roll, pitch, yaw [deg])"
            )
        moves = [m if isinstance(m, Move) else Move(**m) for m in self.moves]
        validate_moves(moves)
        start = [float(v) for v in self.start]
        if self.frame == "lonlat":
            start, moves = self._lonlat_to_local(start, moves)
        elif self.frame != "local":
            raise ValueError(f"{KEY}.frame={self.frame!r}: allowed: local, lonlat")
        for k, move in enumerate(moves):
            if move.target[2] is not None:
                raise ValueError(
                    f"{KEY}.moves[{k}].target[2]={move.target[2]}: must be null "
                    f"(the terrain and height_agl_m set z)"
                )
        for key in ("speed_mps", "heading_deg", "speed_start_s"):
            value = getattr(self, key)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise ValueError(f"{KEY}.{key}={value}: must be a finite number")
        if self.speed_mps != 0.0:
            if not (self.speed_ramp_s > 0 and math.isfinite(self.speed_ramp_s)):
                raise ValueError(f"{KEY}.speed_ramp_s={self.speed_ramp_s}: must be > 0")
            heading = math.radians(self.heading_deg)
            velocity = [self.speed_mps * math.cos(heading), self.speed_mps * math.sin(heading)]
            moves.append(
                Move("velocity", self.speed_start_s, self.speed_ramp_s, [*velocity, None, 0, 0, 0])
            )
        x0, y0, roll, pitch, yaw = start
        self._horizontal = PoseTrajectory(start=(x0, y0, 0.0, roll, pitch, yaw), moves=moves)
        la = self.lookahead
        self._lookahead = la if isinstance(la, Lookahead) else Lookahead(**la)
        if self._lookahead.enabled:
            la = self._lookahead
            for key in ("lookahead_s", "smoothing_s", "grid_dt_s"):
                value = getattr(la, key)
                if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                    raise ValueError(f"{KEY}.lookahead.{key}={value}: must be > 0")
            if la.smoothing_s > la.lookahead_s:
                raise ValueError(
                    f"{KEY}.lookahead.smoothing_s={la.smoothing_s}: must be <= "
                    f"lookahead.lookahead_s={la.lookahead_s}"
                )
            if la.smoothing_s < 2 * la.grid_dt_s:
                raise ValueError(
                    f"{KEY}.lookahead.smoothing_s={la.smoothing_s}: must be >= 2 x "
                    f"lookahead.grid_dt_s={la.grid_dt_s}"
                )

    def _lonlat_to_local(
        self, start: list[float], moves: list[Move]
    ) -> tuple[list[float], list[Move]]:
        """``start`` and the position moves' (x, y) from lon, lat [deg] to local metres."""
        convert = getattr(self._terrain, "lonlat_to_local", None)
        if convert is None:
            raise ValueError(
                f"{KEY}.frame=lonlat: needs a terrain with a geographic reference "
                f"(terrain=geotiff or terrain=jacksboro), not {type(self._terrain).__name__}"
            )
        local: list[Move] = []
        for k, move in enumerate(moves):
            lon, lat = move.target[0], move.target[1]
            if move.kind != "position" or (lon is None and lat is None):
                local.append(move)
                continue
            if lon is None or lat is None:
                raise ValueError(
                    f"{KEY}.moves[{k}].target={list(move.target)}: with frame=lonlat give both "
                    "longitude and latitude or neither"
                )
            x, y = convert(lon, lat)
            target = [float(x), float(y), *move.target[2:]]
            local.append(Move(move.kind, move.start_time_s, move.duration_s, target))
        x0, y0 = convert(start[0], start[1])
        return [float(x0), float(y0), *start[2:]], local

    @property
    def surface(self) -> Terrain:
        return self._terrain

    def horizontal_track(self, t_s: np.ndarray) -> FloatArray:
        """(N, 2): the desired horizontal position [m] (no terrain needed: for the DEM window)."""
        return self._horizontal.sample(np.asarray(t_s, dtype=float)).position_m[:, :2]

    def ground_profile(self, t_s: np.ndarray) -> FloatArray:
        """g(t): the terrain under the desired horizontal position."""
        ref = self._horizontal.sample(np.asarray(t_s, dtype=float))
        return self._terrain.height(ref.position_m[:, 0], ref.position_m[:, 1])

    def _smoothed_ground(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """S, S', S'' of the look-ahead envelope at times t (module docstring)."""
        la = self._lookahead
        dt = float(la.grid_dt_s)
        ks = max(1, round(la.smoothing_s / dt))  # kernel half-width and backward window
        kf = max(ks, round(la.lookahead_s / dt))  # forward window
        pad = ks + kf + 2
        k0 = math.floor(float(t.min()) / dt) - pad
        k1 = math.ceil(float(t.max()) / dt) + pad
        grid_k = np.arange(k0 - pad, k1 + pad + 1)
        g = self.ground_profile(grid_k * dt)
        windows = np.lib.stride_tricks.sliding_window_view(g, ks + kf + 1)
        m = windows.max(axis=1)  # m[i] = max g[i .. i + ks + kf] -> envelope at grid index i + ks
        m_k = grid_k[ks : ks + m.size]
        # Biweight kernel K(u) = 15/(16 s) (1 - r^2)^2, r = u / s, and its derivatives, as
        # discrete weights normalised by their moments (exact for constants, lines, parabolas).
        u = np.arange(-ks, ks + 1) * dt
        s = ks * dt
        r = u / s
        w0 = (1 - r**2) ** 2
        w1 = -r * (1 - r**2)  # proportional to K'
        w2 = 3 * r**2 - np.mean(3 * r**2)  # proportional to K'', discrete sum made zero
        w0 = w0 / w0.sum()
        w1 = w1 / np.sum(-u * w1)  # sum_j w1_j f(t - u_j) = f'(t) for f linear
        w2 = w2 / np.sum(0.5 * u**2 * w2)  # = f''(t) for f quadratic
        s0 = np.convolve(m, w0, mode="valid")
        s1 = np.convolve(m, w1, mode="valid")
        s2 = np.convolve(m, w2, mode="valid")
        s_k = m_k[ks : ks + s0.size]
        # np.convolve flips the kernel: output j = sum_i m[j + 2 ks - i] w[i] = sum over u of
        # m(t_c - u) w(u) with t_c the centre index, matching S(t) = int K(u) M(t - u) du.
        curve = BPoly.from_derivatives(s_k * dt, np.stack([s0, s1, s2], axis=1))
        return curve(t), curve.derivative(1)(t), curve.derivative(2)(t)

    def sample(self, t_s: np.ndarray) -> Reference:
        t = np.asarray(t_s, dtype=float)
        ref = self._horizontal.sample(t)
        x, y = ref.position_m[:, 0], ref.position_m[:, 1]
        v, a = ref.velocity_mps[:, :2], ref.acceleration_mps2[:, :2]
        if self._lookahead.enabled and t.size:
            ground, rate, accel = self._smoothed_ground(t)
        else:
            ground, grad, hess = height_derivatives(self._terrain, x, y)
            rate = np.sum(grad * v, axis=1)
            accel = np.einsum("ni,nij,nj->n", v, hess, v) + np.sum(grad * a, axis=1)
        ref.position_m[:, 2] = ground + float(self.height_agl_m)
        ref.velocity_mps[:, 2] = rate
        ref.acceleration_mps2[:, 2] = accel
        return ref
