"""Faults as data for the compiled step (docs/how-to/faults.md).

The plant equations (eq. 1-11) read these arrays every step; their no-fault values
(:func:`no_faults`) leave every result bit-identical (a product with 1.0 is exact):

* ``cable_attached[i]`` scales cable i's force on both bodies (0: released or broken, eq. 10-11);
* ``rotor_efficiency[i, j]`` scales rotor j's lift constant k in the thrust and roll/pitch rows
  of eq. 4 (the yaw-drag row keeps b);
* ``rotors_off[i]``: quadrotor i's rotors are commanded to zero, so its thrust decays with the
  motor lag of eq. 5;
* ``hold[i]``: quadrotor i, cut loose from the load, flies to ``hold_position_m[i]`` under a PD
  force loop of gains ``hold_gains`` = (K_p [N/m], K_d [N s/m]) instead of its allocated force;
* ``landed[i]``: a released quadrotor with its rotors off that reached ``landing_height_m[i]``
  rests there (its state derivative is zero).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class FaultFlags(NamedTuple):
    cable_attached: np.ndarray  # (n,) 1.0 or 0.0
    rotor_efficiency: np.ndarray  # (n, 4) lift-constant factor of each rotor
    rotors_off: np.ndarray  # (n,) int64 0/1
    hold: np.ndarray  # (n,) int64 0/1
    hold_position_m: np.ndarray  # (n, 3) world
    hold_gains: np.ndarray  # (2,) K_p [N/m], K_d [N s/m]
    landing_height_m: np.ndarray  # (n,) ground height under a falling quadrotor (world z)
    landed: np.ndarray  # (n,) int64 0/1


def no_faults(n_quadrotors: int, hold_gains: tuple[float, float] = (0.0, 0.0)) -> FaultFlags:
    """Flags of a healthy team of ``n_quadrotors``."""
    n = n_quadrotors
    return FaultFlags(
        np.ones(n),
        np.ones((n, 4)),
        np.zeros(n, dtype=np.int64),
        np.zeros(n, dtype=np.int64),
        np.zeros((n, 3)),
        np.asarray(hold_gains, dtype=float),
        np.zeros(n),
        np.zeros(n, dtype=np.int64),
    )
