"""The plugin interfaces of the control stack (report §3): one per family, with units.

Every allocation period T_opt the loop (:mod:`slcli.sim.period`) reads the load state, asks the
**load controller** for the wrench F_CG (eq. 12-16), lets the **allocator** split it between the
cables (eq. 17-22), and holds the cable forces while the compiled kernel runs the physics steps
with the **quadrotor controller** (eq. 23-34). The **scenario pieces** (trajectory, disturbance,
wind; :mod:`slcli.scenario`) are sampled once per run before the loop.

A plugin is any class that a config node names by ``_target_`` (see docs/adding-a-plugin.md and
the templates in :mod:`slcli.control.templates`); it implements the Protocol of its family here.
What a design can do beyond that is declared, never assumed: ``capabilities`` lists the
:class:`Capability` members a plugin provides (the analysis and the summary read them through
:func:`declares`), each with the Protocol that says what it promises.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from slcli.control.capabilities import Capability

if TYPE_CHECKING:  # annotations only: the plugin modules import this one
    from slcli.control.allocation import AllocationGeometry, AllocationResult, ExtraRows
    from slcli.control.geometric import GeometricGains
    from slcli.model.params import PlantParams
    from slcli.scenario.trajectory import Reference, ReferencePoint


@dataclass
class LoadState:
    """The load's state as the load controller sees it (eq. 1-3)."""

    position_m: np.ndarray  # (3,) c.g., world frame
    velocity_mps: np.ndarray  # (3,) world frame
    quaternion_wxyz: np.ndarray  # (4,) body -> world
    angular_velocity_radps: np.ndarray  # (3,) body frame
    rotation: np.ndarray  # (3, 3) body -> world, the matrix of ``quaternion_wxyz``


@dataclass(frozen=True)
class ReferencePreview:
    """The reference over the controller's horizon: ``len(preview)`` samples one allocation
    period apart, sample 0 at the present period's start (sample j at t + j T_opt).

    ``preview.at(j)`` is one :class:`~slcli.scenario.trajectory.ReferencePoint` (position m,
    velocity m/s, acceleration m/s^2 in the world frame, attitude matrix, body rate rad/s); the
    array properties hold the horizon's rows, (N, 3) each. Past the scenario's end the preview
    continues the trajectory's own samples (it holds its final state).
    """

    reference: Reference  # the run's table, one row per allocation period
    start: int
    length: int

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, j: int) -> ReferencePoint:
        return self.at(j)

    def at(self, j: int) -> ReferencePoint:
        if not 0 <= j < self.length:
            raise IndexError(f"preview sample {j} outside 0..{self.length - 1}")
        return self.reference.at(self.start + j)

    @property
    def t_s(self) -> np.ndarray:
        return self.reference.t_s[self.start : self.start + self.length]

    @property
    def position_m(self) -> np.ndarray:
        return self.reference.position_m[self.start : self.start + self.length]

    @property
    def velocity_mps(self) -> np.ndarray:
        return self.reference.velocity_mps[self.start : self.start + self.length]

    @property
    def acceleration_mps2(self) -> np.ndarray:
        return self.reference.acceleration_mps2[self.start : self.start + self.length]


class LoadController(Protocol):
    """Load controller family (report §3.1): the wrench on the load c.g. once per period.

    ``preview_steps`` (>= 1): how many reference samples :meth:`wrench` receives. ``reset`` is
    called before every run and analysis with the plant the design knows (the nominal model of
    a study, not the sampled one). The controller's memory is a flat float vector that
    :meth:`get_state` returns (a copy) and :meth:`set_state` restores, so a study can restart
    it and the analysis can linearise through it (an empty vector: no memory).
    """

    capabilities: ClassVar[frozenset[Capability]]
    preview_steps: int

    def reset(self, plant: PlantParams) -> None: ...

    def wrench(self, state: LoadState, preview: ReferencePreview, dt_s: float) -> np.ndarray:
        """(F_x, F_y, F_z [N] world frame, M_x, M_y, M_z [N m] load body frame), eq. 15, for
        the present ``state`` and reference ``preview``; ``dt_s`` [s] is the time since the
        previous call (0 for a call that must not advance the controller's memory)."""
        ...

    def get_state(self) -> np.ndarray: ...

    def set_state(self, value: np.ndarray) -> None: ...


class LinearGain(LoadController, Protocol):
    """:data:`Capability.LINEAR_GAIN`: F_CG = K e + feed-forward (eq. 15-16)."""

    gain: np.ndarray  # (6, 12), or (6, 15) with the LQI states


class DisturbanceEstimator(LoadController, Protocol):
    """:data:`Capability.DISTURBANCE_ESTIMATE`: a load controller that estimates the external
    forces on the bodies once per period and corrects the quadrotors' held forces."""

    def observe(self, x: np.ndarray, dt_s: float) -> None:
        """A sample at the full state ``x`` (slcli.model.state), ``dt_s`` [s] after the last."""
        ...

    def held_forces(self, forces_world_N: np.ndarray) -> np.ndarray:
        """The (n, 3) [N] force each quadrotor's eq. 23 receives for the allocated forces."""
        ...


class Allocator(Protocol):
    """Allocator family (report §3.2): cable forces for a load wrench, in the load body frame.

    ``model_offsets``: the allocation predicts the quadrotor positions P_i with the cable
    offsets o_i, and the hover trim places each quadrotor and balances its offset moment; with
    ``false`` both treat the cables as attached at the quadrotors' c.g. (o_i = 0), as the report
    did. The plant always has the offsets.
    """

    model_offsets: bool

    @property
    def safety_distance_m(self) -> float:
        """d_s, the separation the allocation keeps between quadrotors [m] (0: none)."""
        ...

    @property
    def geometry(self) -> AllocationGeometry:
        """The team geometry of the last :meth:`reset` (G of eq. 18-19, its null space)."""
        ...

    def reset(self, geometry: AllocationGeometry) -> None:
        """Start over for the team ``geometry`` (before a run, and when a fault changes it)."""
        ...

    def warm_start(self, forces_body_N: np.ndarray) -> None:
        """Continue from cable forces (n, 3) [N] of the present geometry's team (a team rebuilt
        after a fault starts from the forces its cables carry)."""
        ...

    def allocate(
        self,
        wrench_body: np.ndarray,
        quad_offsets_body: np.ndarray,
        extra: ExtraRows | None = None,
    ) -> AllocationResult:
        """Cable forces (n, 3) [N] in the load body frame for a wrench (F [N], M [N m]) in the
        load body frame; ``quad_offsets_body`` (n, 3) [m] are the cable offsets o_i rotated into
        the load frame; ``extra``: rows of the optional block of ``geometry.extra_rows``."""
        ...


class ConstrainedAllocator(Allocator, Protocol):
    """:data:`Capability.CONSTRAINT_ROWS`: F = F_LN + N c (eq. 20-21) and the rows of eq. 22."""

    @property
    def solution(self) -> np.ndarray:
        """The null-space coordinates c of the last allocation (a copy)."""
        ...

    def constraint_values(
        self, f_ln: np.ndarray, c: np.ndarray, offsets: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(h(F_LN + N c), dh/dc) for flat least-norm forces ``f_ln`` (3n,) [N]."""
        ...

    def forces_from(self, f_ln: np.ndarray, c: np.ndarray) -> np.ndarray:
        """F_LN + N c, flat (3n,) [N]."""
        ...


class ForcePlanner(Allocator, Protocol):
    """:data:`Capability.FORCE_PLAN`: the cable forces straight from the load state and the
    reference preview (report §3's MPC alternative), replacing load controller + allocation.

    :meth:`reset_model` is called before every run with the plant the design knows (as a load
    controller's ``reset``), then ``reset(geometry)``; ``wrench_command`` holds the wrench
    (F world [N], M body [N m]) of the last plan's forces, which the run logs as its command.
    A planner that keeps an allocator's eq. 22 rows at every step of its plan holds that
    allocator as ``constraints``: ``slcli report``'s static attitude map reads its rows.
    """

    preview_steps: int
    wrench_command: np.ndarray

    def reset_model(self, plant: PlantParams) -> None: ...

    def plan(
        self,
        state: LoadState,
        preview: ReferencePreview,
        dt_s: float,
        quad_offsets_body: np.ndarray,
    ) -> AllocationResult:
        """Cable forces (n, 3) [N] in the load body frame for the present period; ``dt_s`` and
        ``quad_offsets_body`` as for :meth:`LoadController.wrench` and :meth:`allocate`."""
        ...


class HorizonSolver(Protocol):
    """:data:`Capability.HORIZON_SOLVE`: a load controller or allocator that solves an MPC over
    its horizon every period; ``solve_time_us`` is the last period's wall time [us] of it (the
    preview's conversion, the QP's update and solve), which the run records per period."""

    solve_time_us: float


class QuadrotorController(Protocol):
    """Quadrotor controller family (report §3.3): runs inside the compiled kernel at every
    physics step (eq. 23-34), so a plugin hands the kernel its gains as one record;
    ``trim_integral`` says whether the hover trim starts e_RI (eq. 34) at the value that
    balances the cable offset's moment (else at zero)."""

    trim_integral: bool

    def gains(self) -> GeometricGains:
        """K_R [N m/rad], K_Omega [N m s/rad], K_RI [N m/(rad s)], the e_RI bound [rad s], the
        eq. 27 reference direction x_arb,des (3,) and the eq. 23 feed-forward mode."""
        ...


#: The members each family needs for ``slcli run``, checked when a config is assembled (the
#: analysis checks what it needs beyond these: the load controller's state, the allocator's
#: constraint rows).
FAMILIES: dict[str, tuple[type[Any], tuple[str, ...]]] = {
    "load_controller": (LoadController, ("preview_steps", "reset", "wrench")),
    "allocation": (
        Allocator,
        ("model_offsets", "safety_distance_m", "geometry", "reset", "warm_start", "allocate"),
    ),
    "quad_controller": (QuadrotorController, ("trim_integral", "gains")),
}


def missing_members(plugin: object, family: str) -> list[str]:
    """The members of ``family`` (a key of :data:`FAMILIES`) that ``plugin`` lacks."""
    # a property may raise before reset (the allocator's geometry): look on the class first
    return [
        name
        for name in FAMILIES[family][1]
        if not (hasattr(type(plugin), name) or hasattr(plugin, name))
    ]
