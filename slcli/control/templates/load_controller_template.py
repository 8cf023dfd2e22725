"""Template of a load controller plugin (slcli.control.interfaces.LoadController, report §3.1).

Copy this file and load_controller_template.yaml, rename the class, and change :meth:`wrench`.
As shipped it is a PD wrench controller with gravity and acceleration feed-forward and no memory
(no linear gain, no integral state declared):

    F = m_l (g e_z + a_des) + k_p e_p + k_v e_v                       (world frame)
    M = k_att log(R^T R_des) + k_rate (R^T R_des omega_des - omega)    (load body frame)

``a_des`` is the mean desired acceleration over the reference preview (``preview_steps`` samples
one allocation period apart; 1: the present sample only).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, ClassVar

import numpy as np

from slcli.control.interfaces import Capability, LoadState, ReferencePreview
from slcli.model.frames import rotation_log
from slcli.model.params import PlantParams
from slcli.rules import NON_NEGATIVE, Range


@dataclass
class TemplateLoadController:
    """PD load controller with feed-forward: a starting point for a new design."""

    #: What the design offers beyond the interface (none: slcli reports ``lqr_gain: null`` and
    #: the analysis starts its trim search from the state after reset).
    capabilities: ClassVar[frozenset[Capability]] = frozenset()

    position_gain_Npm: Annotated[float, NON_NEGATIVE] = 0.5  # k_p
    velocity_gain_Nspm: Annotated[float, NON_NEGATIVE] = 0.66  # k_v
    attitude_gain_Nmprad: Annotated[float, NON_NEGATIVE] = 0.8  # k_att
    rate_gain_Nmsprad: Annotated[float, NON_NEGATIVE] = 0.13  # k_rate
    preview_steps: Annotated[int, Range(1)] = 1
    _mass_kg: float = field(init=False, default=0.0)
    _gravity_mps2: float = field(init=False, default=0.0)

    def reset(self, plant: PlantParams) -> None:
        """Design for ``plant`` (the nominal model); called before every run and analysis."""
        self._mass_kg = plant.load_mass_kg
        self._gravity_mps2 = plant.gravity_mps2

    def wrench(self, state: LoadState, preview: ReferencePreview, dt_s: float) -> np.ndarray:
        """(F world [N], M body [N m]) for the present state and reference preview."""
        ref = preview.at(0)
        relative = state.rotation.T @ ref.rotation  # R^T R_des
        force = (
            self._mass_kg * (self._gravity_mps2 * np.array([0.0, 0.0, 1.0]))
            + self._mass_kg * preview.acceleration_mps2.mean(axis=0)
            + self.position_gain_Npm * (ref.position_m - state.position_m)
            + self.velocity_gain_Nspm * (ref.velocity_mps - state.velocity_mps)
        )
        moment = self.attitude_gain_Nmprad * rotation_log(relative) + self.rate_gain_Nmsprad * (
            relative @ ref.body_rate_radps - state.angular_velocity_radps
        )
        return np.concatenate([force, moment])

    def get_state(self) -> np.ndarray:
        """The controller's memory as a flat vector (none here)."""
        return np.zeros(0)

    def set_state(self, value: np.ndarray) -> None:
        """Restore :meth:`get_state`'s vector (nothing to restore here)."""
