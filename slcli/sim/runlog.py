"""The time history of one run, as plain numpy arrays: what the loop records and the I/O edges read.

Every per-sample array has the log times ``t_s`` (N samples, at ``logging.rate_hz``) as its first
axis; per-quadrotor arrays have the quadrotor index as their second axis. World frame is
East-North-Up style with z up (report eq. 1: gravity along -z). Quaternions are scalar-first
``(w, x, y, z)`` and rotate body-frame vectors into the world frame (the eq. 3 matrix D_e^q).
Allocation events are recorded once per allocation period (T_opt).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from slcli.scenario.faults import FaultEvent
    from slcli.sim.terrain_guard import TerrainSetup

FloatArray = NDArray[np.float64]


@dataclass
class RunLog:
    """Sampled history of a run plus the static geometry needed to draw it."""

    # --- log samples (N) ---
    t_s: FloatArray
    load_position_m: FloatArray  # (N, 3) world
    load_velocity_mps: FloatArray  # (N, 3) world
    load_quaternion_wxyz: FloatArray  # (N, 4) body -> world
    load_angular_velocity_radps: FloatArray  # (N, 3) body
    load_acceleration_mps2: FloatArray  # (N, 3) world
    load_euler_rad: FloatArray  # (N, 3) ZYX (roll, pitch, yaw), eq. 3
    desired_position_m: FloatArray  # (N, 3)
    desired_velocity_mps: FloatArray  # (N, 3)
    desired_acceleration_mps2: FloatArray  # (N, 3)
    desired_euler_rad: FloatArray  # (N, 3)
    position_error_m: FloatArray  # (N, 3) desired - actual, world
    attitude_error_rad: FloatArray  # (N,) rotation angle between desired and actual attitude
    quad_position_m: FloatArray  # (N, n, 3)
    quad_velocity_mps: FloatArray  # (N, n, 3)
    quad_quaternion_wxyz: FloatArray  # (N, n, 4)
    quad_angular_velocity_radps: FloatArray  # (N, n, 3) body
    rotor_speed_radps: FloatArray  # (N, n, 4)
    thrust_N: FloatArray  # (N, n) actual total rotor thrust
    cable_tension_N: FloatArray  # (N, n) magnitude of the cable force (0 when slack)
    cable_stretch_m: FloatArray  # (N, n) chord length minus rest length (negative when slack)
    cable_force_on_load_N: FloatArray  # (N, n, 3) world
    wrench_command: FloatArray  # (N, 6) load controller output (F world [N], M body [N m])
    allocated_force_N: FloatArray  # (N, n, 3) allocation output, world frame
    separation_m: FloatArray  # (N, n_pairs) distance of each quadrotor pair, order of `pairs`
    # --- allocation events (M, one per allocation period) ---
    alloc_t_s: FloatArray
    qp_status: NDArray[np.int64]  # 0 solved; see slcli.control.allocation.SolveStatus
    qp_iterations: NDArray[np.int64]
    qp_solve_time_us: FloatArray
    qp_failed: NDArray[np.bool_]
    # --- static geometry ---
    load_size_m: FloatArray  # (3,) length, width, height of the load box
    load_attachment_m: FloatArray  # (n, 3) rho_i, load body frame
    quad_attachment_m: FloatArray  # (n, 3) R_q,i, quadrotor body frame
    cable_length_m: FloatArray  # (n,)
    rotor_arm_m: float
    safety_distance_m: float
    scenario: str = ""
    # wall time of the load controller + allocation (or force planner) of each period after the
    # first [us]: the control stack's cost per period, allocation QP included
    control_time_us: FloatArray = field(default_factory=lambda: np.zeros(0))
    # the MPC's own share of it [us] (Capability.HORIZON_SOLVE), per period; None: no MPC
    mpc_solve_time_us: FloatArray | None = None
    extra: dict[str, FloatArray] = field(default_factory=dict)  # plugin-specific series (N, ...)
    # --- terrain; the track along the run is slcli.outputs.terrain_track.run_track ---
    terrain: TerrainSetup | None = None  # the run's terrain and margins (None: flat ground z = 0)
    height_agl_m: float | None = None  # the terrain-following reference's target AGL, if any
    clearance_binding: NDArray[np.int64] | None = None  # (M,) clearance rows binding per period
    # --- wind: the air velocity at the load, world frame (N, 3); None: still air ---
    wind_velocity_mps: FloatArray | None = None

    # --- faults ---
    faults: tuple[FaultEvent, ...] = ()  # in the order of the plan
    reconfigured_time_s: float | None = None  # last allocation rebuild for a smaller team

    @property
    def fault_time_s(self) -> float | None:
        """Time of the first fault (None in a fault-free run)."""
        return min((e.time_s for e in self.faults), default=None)

    def cable_gone(self) -> NDArray[np.bool_]:
        """(N, n): cable i released or broken at sample k."""
        gone = np.zeros((self.t_s.size, self.n_quadrotors), dtype=bool)
        for event in self.faults:
            if event.cable_gone:
                gone[:, event.quad] |= self.t_s >= event.time_s - 1e-9
        return gone

    def lost(self) -> NDArray[np.bool_]:
        """(n,): vehicles that leave the team during the run (their cable is removed)."""
        out = np.zeros(self.n_quadrotors, dtype=bool)
        for event in self.faults:
            out[event.quad] |= event.removes_cable
        return out

    @property
    def n_quadrotors(self) -> int:
        return int(self.load_attachment_m.shape[0])

    @property
    def pairs(self) -> list[tuple[int, int]]:
        return quadrotor_pairs(self.n_quadrotors)


def quadrotor_pairs(n: int) -> list[tuple[int, int]]:
    """All unordered quadrotor pairs (i < j), the order used for separation columns."""
    return list(combinations(range(n), 2))
