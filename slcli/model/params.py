"""Plant parameters as one numba-friendly named tuple (Tables 1-3 of the report)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


def rotor_set_max_thrust_N(lift_constant: float, rotor_speed_max_radps: float) -> float:
    """Eq. 4: the thrust k_f sum(omega_i^2) of a quadrotor's four rotors at the speed limit."""
    return 4.0 * lift_constant * rotor_speed_max_radps**2


class PlantParams(NamedTuple):
    """Physical constants of the quadrotors, the load and the cables, SI units.

    The quadrotors share their airframe (Table 1); each has its own cable length, load attachment
    point rho_i (load body frame) and cable offset R_q,i (quadrotor body frame), Table 3 / eq. 37.
    """

    gravity_mps2: float
    load_mass_kg: float
    load_inertia_kgm2: np.ndarray  # (3,) principal moments, eq. 9
    load_drag_Nspm: np.ndarray  # (3,) A_l, eq. 8
    quad_mass_kg: float
    quad_inertia_kgm2: np.ndarray  # (3,) I_q, eq. 2
    quad_drag_Nspm: np.ndarray  # (3,) A, eq. 1
    mixer: np.ndarray  # (4, 4): (tau_phi, tau_theta, tau_psi, T) = mixer @ omega^2, eq. 4
    mixer_inverse: np.ndarray  # (4, 4): omega^2 = mixer_inverse @ (tau, T), i.e. M_C^T
    motor_time_constant_s: float  # eq. 5
    rotor_speed_max_radps: float
    load_attachment_m: np.ndarray  # (n, 3) rho_i
    quad_attachment_m: np.ndarray  # (n, 3) R_q,i
    cable_length_m: np.ndarray  # (n,) rest length l
    cable_stiffness_Npm: float  # K_s, eq. 10
    cable_damping_Nspm: float  # C_d, eq. 11
    cable_model: int  # see slcli.model.cable

    @property
    def n_quadrotors(self) -> int:
        return int(self.load_attachment_m.shape[0])
