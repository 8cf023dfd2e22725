"""The System: everything one run needs, as the loop sees it (built by slcli.config.build)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from slcli.control.interfaces import Allocator, LoadController, QuadrotorController
from slcli.model.params import PlantParams
from slcli.scenario.disturbance import Disturbance
from slcli.scenario.faults import FaultPlan
from slcli.scenario.trajectory import Trajectory
from slcli.scenario.wind import NoWind, Wind
from slcli.sim.kernel import DivergenceLimits
from slcli.sim.terrain_guard import TerrainSetup


@dataclass
class SimSettings:
    dt_s: float
    allocation_period_s: float
    duration_s: float
    log_rate_hz: float  # samples at the nearest physics steps (slcli.sim.loop.log_sample_steps)
    limits: DivergenceLimits
    max_position_error_m: float
    infeasible_after_s: float
    progress: bool


@dataclass
class System:
    """Everything one run needs: plant, the three control levels, the scenario, the settings."""

    plant: PlantParams
    load_controller: LoadController
    allocator: Allocator
    quad_controller: QuadrotorController
    trajectory: Trajectory
    disturbance: Disturbance
    settings: SimSettings
    initial_position_m: np.ndarray
    initial_quaternion_wxyz: np.ndarray
    load_size_m: np.ndarray
    rotor_arm_m: float
    scenario: str
    settling_tolerance_m: float
    max_thrust_N: float  # one quadrotor's four rotors at the speed limit (eq. 4)
    terrain: TerrainSetup | None = None  # issue 7: None = no terrain (flat z = 0 for metrics)
    wind: Wind = field(default_factory=NoWind)  # issue 16: the air velocity the drag acts on
    #: issue 16: the plant the controllers were designed for (None: ``plant`` itself). A study
    #: draws ``plant`` around it; the load controller, the allocation and the quadrotor
    #: controllers keep this nominal model.
    design_plant: PlantParams | None = None
    faults: FaultPlan | None = None  # issue 17: None = no faults

    @property
    def controller_plant(self) -> PlantParams:
        """The plant the controllers know: ``design_plant``, or the true plant when none."""
        return self.plant if self.design_plant is None else self.design_plant
