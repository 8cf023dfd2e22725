"""Closed-loop modes: the sampled-data loop linearised about a trim (``slcli analyze``).

The report leaves stability unproven (§3.3: "more work is needed in order to prove stability").
Here the whole loop of one allocation period T_opt — load controller (eq. 12-16), allocation
(eq. 17-22) held over the period, geometric controllers (eq. 23-34) and plant (eq. 1-11) at every
physics step — is the map z_{k+1} = Phi(z_k) of :mod:`slcli.analysis.period_map`, in the
coordinates of :mod:`slcli.analysis.state_layout`, and it is linearised by central finite
differences of exactly that code about its fixed point z*, the trim
(:mod:`slcli.analysis.closed_loop_trim`), with the allocation's active set frozen
(:mod:`slcli.analysis.frozen_allocation`). The least-damped mode is checked against the nonlinear
loop (:mod:`slcli.analysis.kick_validation`); :mod:`slcli.analysis.modes_files` writes the result.

Eigenvalues mu of the period map give continuous-equivalent eigenvalues lambda = ln(mu) / T_opt:
frequency |Im lambda| / 2 pi, damping ratio -Re lambda / |lambda|. The dominant states of a mode are
those of largest participation factor |v_i w_i| (right and left eigenvectors; unit-free).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from slcli.analysis.closed_loop_trim import Trim, find_trim
from slcli.analysis.kick_validation import validate_kick
from slcli.analysis.mode_records import KickValidation, Mode
from slcli.analysis.period_map import PeriodMap, smooth_plant, steady_reference
from slcli.control.capabilities import Capability, declares
from slcli.errors import ConfigError
from slcli.scenario.faults import FaultPlan
from slcli.sim.loop import linear_gain
from slcli.sim.period import plans_forces
from slcli.sim.system import System


def modes_of(matrix: np.ndarray, period_s: float, names: list[str], top: int = 4) -> list[Mode]:
    """One mode per real eigenvalue or complex pair (Im >= 0), least damped first.

    Eigenvalues of modulus < 1e-12 (dead-beat within one period) have no continuous
    equivalent and are left out.
    """
    values, left, right = scipy.linalg.eig(matrix, left=True, right=True)
    modes = []
    for k, mu in enumerate(values):
        if abs(mu) < 1e-12 or mu.imag < -1e-12 * max(1.0, abs(mu)):
            continue
        lam = complex(np.log(complex(mu))) / period_s
        v, w = right[:, k], left[:, k]
        w = w / np.conj(np.vdot(w, v))  # so that w^H v = 1
        participation = np.abs(np.conj(w) * v)
        participation = participation / participation.sum()
        order = np.argsort(participation)[::-1][:top]
        damping = -lam.real / abs(lam) if abs(lam) > 0 else 1.0
        modes.append(
            Mode(
                complex(mu),
                lam,
                abs(lam.imag) / (2 * math.pi),
                abs(lam) / (2 * math.pi),
                float(damping),
                1.0 / -lam.real if lam.real < 0 else math.inf,
                [(names[i], float(participation[i])) for i in order],
                v,
                w,
            )
        )
    return sorted(modes, key=lambda m: (m.damping_ratio, m.frequency_hz))


@dataclass
class Analysis:
    scenario: str
    time_s: float
    period_s: float
    names: list[str]
    trim: Trim
    modes: list[Mode]
    validation: KickValidation | None
    lqr_gain: np.ndarray | None  # None: a design without a linear gain
    limitations: list[str]  # what the analysis cannot do for this load controller, and why


def limitations_of(controller: object, n_states: int) -> list[str]:
    """One line per optional capability the load controller lacks: what the analysis does
    without it."""
    lines = []
    if not declares(controller, Capability.LINEAR_GAIN):
        lines.append(
            "no linear_gain capability: there is no feedback gain to report "
            "(summary.json lqr_gain is null)"
        )
    if not declares(controller, Capability.INTEGRAL_STATE):
        names = f"its {n_states} state entries are named load_controller.state_<k>"
        lines.append(
            "no integral_state capability: the trim is searched from the controller's state "
            "after reset, not solved for the integral that commands the trim wrench; "
            + (names if n_states else "it has no state")
        )
    return lines


def fault_refusal(faults: FaultPlan) -> str:
    """Why a run with faults is not analysed: the trim and its modes belong to one team, and a
    fault changes the team in flight (the allocation is rebuilt for the cables left, eq. 18-19,
    under another tension bound), so the loop is not one time-invariant map to linearise."""
    kinds = ", ".join(dict.fromkeys(e.kind for e in faults.events))
    first = faults.events[0]
    return (
        f"analyze fault={kinds} (quadrotor {first.quad} at t={first.time_s:g} s): analyze "
        "linearises the intact team about its trim and does not model faults; add fault=none "
        "to analyse the intact team, or use slcli run to fly the fault"
    )


def analyze_system(
    system: System,
    time_s: float,
    relative_step: float = 1e-6,
    kick_size: float = 0.01,
    kick_cycles: float = 4.0,
    validate: bool = True,
) -> Analysis:
    """Trim, linearise, decompose and (``validate``) kick the least-damped mode."""
    if plans_forces(system):
        allocator = type(system.allocator)
        raise ConfigError(
            f"allocation ({allocator.__module__}.{allocator.__name__}): the analysis freezes "
            "the eq. 22 allocation at the trim and this design plans the cable forces over a "
            "horizon instead (use load_controller=mpc with allocation=nullspace_qp for the "
            "wrench MPC linearised about its trim)"
        )
    if system.faults is not None:
        raise ConfigError(fault_refusal(system.faults))
    reference = steady_reference(system, time_s)
    linear = PeriodMap(system, reference, smooth_plant(system.plant))
    exact = PeriodMap(system, reference)  # eq. 11 as simulated, for the kick
    trim = find_trim(linear, relative_step)
    names = linear.layout.names()
    modes = modes_of(trim.matrix, linear.period_s, names)
    validation = validate_kick(exact, trim, modes[0], kick_size, kick_cycles) if validate else None
    return Analysis(
        system.scenario,
        time_s,
        linear.period_s,
        names,
        trim,
        modes,
        validation,
        linear_gain(system.load_controller),
        limitations_of(system.load_controller, linear.layout.n_integral),
    )
