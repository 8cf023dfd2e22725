"""Template of a quadrotor controller plugin (slcli.control.interfaces.QuadrotorController,
report §3.3).

The quadrotor control law (eq. 23-34) runs inside the compiled kernel at every physics step; a
plugin chooses its gains. Copy this file and quad_controller_template.yaml, rename the class,
and change :meth:`gains`. As shipped it sets the attitude loop by a natural frequency and a
damping ratio for a quadrotor of inertia ``inertia_kgm2`` about its roll axis:
K_R = J w^2, K_Omega = 2 zeta J w (eq. 31 about hover: J e_R'' = -K_R e_R - K_Omega e_R').
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np

from slcli.control.geometric import FEEDFORWARD_LOAD, GeometricGains
from slcli.rules import NON_NEGATIVE, POSITIVE


@dataclass(frozen=True)
class TemplateQuadrotorController:
    """The geometric controller with its attitude gains from a frequency and a damping."""

    natural_frequency_radps: Annotated[float, POSITIVE] = 15.0
    damping_ratio: Annotated[float, POSITIVE] = 0.7
    inertia_kgm2: Annotated[float, POSITIVE] = 4.856e-3  # J_xx of Table 2
    integral_gain: Annotated[float, NON_NEGATIVE] = 0.5  # K_RI
    integral_limit_rads: Annotated[float, NON_NEGATIVE] = 1.0  # bound on each entry of e_RI
    trim_integral: bool = True  # the hover trim balances the cable offset's moment with e_RI

    def gains(self) -> GeometricGains:
        """The record the kernel reads: K_R, K_Omega, K_RI, the e_RI bound, x_arb,des, eq. 23."""
        w, j = self.natural_frequency_radps, self.inertia_kgm2
        return GeometricGains(
            j * w * w,
            2.0 * self.damping_ratio * j * w,
            float(self.integral_gain),
            float(self.integral_limit_rads),
            np.array([1.0, 0.0, 0.0]),
            FEEDFORWARD_LOAD,
        )
