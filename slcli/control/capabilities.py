"""The optional abilities a control plugin declares (slcli.control.interfaces): a module of its
own, so that the plugins and the interfaces that name them both import it."""

from __future__ import annotations

import enum


class Capability(enum.Enum):
    """An optional ability a plugin declares in its ``capabilities``."""

    #: load controller: ``gain`` (6 x m), the linear feedback gain on the eq. 13 error (the
    #: summary key ``lqr_gain``; null for a design without one). :class:`LinearGain`.
    LINEAR_GAIN = "linear_gain"
    #: load controller: its state (``get_state``) is the position-error integral int e_p [m s]
    #: of eq. 16 (or the LQI states), so the analysis can solve its trim for the integral that
    #: commands the trim wrench. Without it the trim search starts from the state after reset.
    INTEGRAL_STATE = "integral_state"
    #: allocator: the eq. 22 rows h(F) <= 0 and their null-space Jacobian, which the closed-loop
    #: analysis freezes at the trim (``slcli analyze``). :class:`ConstrainedAllocator`.
    CONSTRAINT_ROWS = "constraint_rows"
    #: load controller: it estimates the external forces on the load and each quadrotor from
    #: the state: the loop calls ``observe(x, dt_s)`` at the start of every
    #: period after the first and holds ``held_forces(F_world)`` in the kernel (eq. 23 then
    #: compensates each quadrotor's estimate). :class:`DisturbanceEstimator`.
    DISTURBANCE_ESTIMATE = "disturbance_estimate"
    #: allocator: plans the cable forces itself from the load state and the reference preview
    #: (``plan``), in place of the load controller's wrench and its split. :class:`ForcePlanner`.
    FORCE_PLAN = "force_plan"
    #: load controller or allocator: it optimises over a prediction horizon every period (an
    #: MPC) and leaves that period's wall time [us] in ``solve_time_us`` (the summary key
    #: ``mpc_solve_time_median_us``; null for a design without one). :class:`HorizonSolver`.
    HORIZON_SOLVE = "horizon_solve"


def declares(plugin: object, capability: Capability) -> bool:
    """Whether ``plugin`` declares ``capability`` in its ``capabilities``."""
    return capability in getattr(plugin, "capabilities", frozenset())
