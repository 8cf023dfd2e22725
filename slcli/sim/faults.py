"""Faults during a run: onsets inside the physics, detection at allocation periods.

:class:`FaultRuntime` turns a :class:`~slcli.scenario.faults.FaultPlan` into the kernel's
:class:`~slcli.model.faults.FaultFlags`. The loop splits an allocation period at every fault
onset (so a fault starts on its own physics step, not at the next period) and asks, at the start
of every period, which faults have been detected; a detected fault that removes a cable shrinks
the team the allocation works with.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from slcli.control.allocation import geometry_matrix
from slcli.model.faults import FaultFlags, no_faults
from slcli.model.state import POS, quad_base
from slcli.scenario.faults import FaultEvent, FaultPlan

#: Ground height z(x, y) under a point (flat ground z = 0 without terrain).
GroundHeight = Callable[[float, float], float]


class FaultRuntime:
    """The fault state of one run; with no plan every method is a no-op on healthy flags."""

    def __init__(
        self,
        plan: FaultPlan | None,
        n_quadrotors: int,
        dt_s: float,
        ground_height: GroundHeight,
    ) -> None:
        self.events: tuple[FaultEvent, ...] = () if plan is None else plan.events
        self.delay_s = 0.0 if plan is None else plan.detection_delay_s
        self.flags: FaultFlags = no_faults(
            n_quadrotors, (0.0, 0.0) if plan is None else plan.hold_gains
        )
        self.team = np.ones(n_quadrotors, dtype=bool)  # cables the allocation uses
        self._onset_steps = [round(e.time_s / dt_s) for e in self.events]
        self._detected = [False] * len(self.events)
        self._ground = ground_height
        self._falling: list[int] = []  # quadrotors with rotors off (flags.rotors_off), in order
        self.reconfigured_time_s: float | None = None

    def segments(self, first: int, last: int) -> list[tuple[int, int]]:
        """[start, stop) step ranges of one period, split at the fault onsets inside it."""
        if not self._onset_steps:  # most runs: the period whole, without the search below
            return [(first, last)]
        cuts = sorted({s for s in self._onset_steps if first < s < last})
        return list(zip([first, *cuts], [*cuts, last], strict=True))

    def begin(self, step: int, x: np.ndarray) -> None:
        """Apply the faults whose onset is physics step ``step`` (state ``x`` at that step)."""
        flags = self.flags
        for event, onset in zip(self.events, self._onset_steps, strict=True):
            if onset != step:
                continue
            i = event.quad
            if event.kind == "motor_degradation":
                flags.rotor_efficiency[i, event.rotor] = event.efficiency
                continue
            if event.kind == "quad_loss" and not flags.rotors_off[i]:
                flags.rotors_off[i] = 1
                self._falling.append(i)
            if event.cable_gone:
                flags.cable_attached[i] = 0.0
            self.update_landing(x)

    def update_landing(self, x: np.ndarray) -> None:
        """Ground height under every falling vehicle (the kernel lands it there); a landed one
        is lifted onto the ground at its own (x, y) (it drifted since the height was taken)."""
        for i in self._falling:
            b = quad_base(i) + POS
            ground = self._ground(float(x[b]), float(x[b + 1]))
            self.flags.landing_height_m[i] = ground
            if self.flags.landed[i]:
                x[b + 2] = max(float(x[b + 2]), ground)

    def detect(self, t_s: float, x: np.ndarray) -> list[FaultEvent]:
        """Faults detected by period start ``t_s`` (onset + delay), newly: those that remove a
        cable leave the team; a cut-loose vehicle starts holding its present position."""
        found = []
        for k, event in enumerate(self.events):
            if self._detected[k] or event.time_s + self.delay_s > t_s + 1e-9:
                continue
            self._detected[k] = True
            if not event.removes_cable:
                continue
            found.append(event)
            self.team[event.quad] = False
            if event.kind == "cable_break" and not self.flags.rotors_off[event.quad]:
                b = quad_base(event.quad) + POS
                self.flags.hold_position_m[event.quad] = x[b : b + 3]
                self.flags.hold[event.quad] = 1
        if found:
            self.reconfigured_time_s = t_s
        return found

    def team_reason(self, load_attachment_m: np.ndarray, found: list[FaultEvent]) -> str:
        """'' if the remaining team can still produce every load wrench, else why not."""
        members = np.flatnonzero(self.team)
        rank = np.linalg.matrix_rank(geometry_matrix(load_attachment_m[members]))
        if rank == 6:
            return ""
        what = ", ".join(e.describe() for e in found)
        return (
            f"after {what} the remaining {members.size} cables give G rank {rank} < 6: "
            f"the team cannot carry the load's 6-DOF wrench"
        )
