"""Faults in flight (docs/how-to/faults.md): what fails, when, and how the team learns of it.

* ``quad_loss``: quadrotor ``quad`` loses its rotors at ``time_s`` (rotor commands go to zero, the
  thrust decays with the motor lag of eq. 5); with ``release`` its cable is let go as well (the
  cable force of eq. 10-11 is zero from then on) and the vehicle falls under gravity and drag
  (eq. 1) until it reaches the ground.
* ``cable_break``: cable ``quad`` snaps at ``time_s``; the vehicle keeps flying under its own
  controller and, once it has detected the break, holds the position it has at that moment.
* ``motor_degradation``: rotor ``rotor`` of quadrotor ``quad`` keeps ``efficiency`` of its lift
  constant k (eq. 4) from ``time_s`` on; the team is unchanged.

After ``detection_delay_s`` the load controller and the allocation know which cables are gone
(the first allocation period from then on rebuilds G, eq. 18-19, for the remaining team).
"""

from __future__ import annotations

from dataclasses import dataclass

KINDS = ("quad_loss", "cable_break", "motor_degradation")


@dataclass(frozen=True)
class FaultEvent:
    kind: str  # one of KINDS
    quad: int  # 0-based quadrotor (and cable) index, as in the logs
    time_s: float
    release: bool = True  # quad_loss: the cable is released
    rotor: int = 0  # motor_degradation: rotor 0-3 (slcli.model.quadrotor numbering)
    efficiency: float = 1.0  # motor_degradation: fraction of the nominal lift constant

    @property
    def removes_cable(self) -> bool:
        """Whether the team loses this cable (the allocation must do without it)."""
        return self.kind in ("quad_loss", "cable_break")

    @property
    def cable_gone(self) -> bool:
        """Whether the cable force becomes zero (released or broken)."""
        return self.kind == "cable_break" or (self.kind == "quad_loss" and self.release)

    def describe(self) -> str:
        what = f"rotor {self.rotor} at {self.efficiency:g} efficiency, " * (
            self.kind == "motor_degradation"
        )
        return f"{self.kind} of quadrotor {self.quad} ({what}t={self.time_s:.3f} s)"


@dataclass(frozen=True)
class FaultPlan:
    """The faults of one run, in time order, and how they are handled."""

    events: tuple[FaultEvent, ...]
    detection_delay_s: float = 0.1
    hold_gains: tuple[float, float] = (0.0, 0.0)  # K_p [N/m], K_d [N s/m] of the position hold
    min_tension_after_N: float = 0.0  # taut bound T_min of eq. 22 for a team rebuilt after a fault

    @property
    def first_time_s(self) -> float:
        return min(e.time_s for e in self.events)
