"""Elastic cables between the load and the quadrotors (report eq. 10, 11).

A cable is massless: a unilateral spring-damper along the chord between its two attachment
points. It pulls only while stretched (Delta l > 0) and never pushes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from slcli.model.rotation import Vec3, dot, inline_jit, norm, scale, sub
from slcli.rules import NON_NEGATIVE, POSITIVE, OneOf

#: Damping as printed in eq. 11: C_d * l_dot only while the cable is taut *and* stretching.
DAMPING_STRETCHING_ONLY = 0
#: Kelvin-Voigt damping while taut in both directions, tension clipped at zero (no push).
DAMPING_WHILE_TAUT = 1

DAMPING_MODES = {"stretching_only": DAMPING_STRETCHING_ONLY, "while_taut": DAMPING_WHILE_TAUT}


@dataclass(frozen=True)
class SpringDamperCable:
    """Cable model plugin: eq. 10 spring with eq. 11 damping (``damping: stretching_only``)."""

    stiffness_Npm: Annotated[float, POSITIVE] = 100.0
    damping_Nspm: Annotated[float, NON_NEGATIVE] = 10.0
    damping: Annotated[str, OneOf(*DAMPING_MODES)] = "stretching_only"

    @property
    def model_id(self) -> int:
        return DAMPING_MODES[self.damping]


@inline_jit
def cable_tension(
    model: int, stiffness: float, damping: float, stretch_m: float, stretch_rate_mps: float
) -> float:
    """Tension magnitude from eq. 10 (spring) + eq. 11 (damper)."""
    if stretch_m <= 0.0:
        return 0.0
    spring = stiffness * stretch_m
    if model == DAMPING_STRETCHING_ONLY:
        return spring + damping * stretch_rate_mps if stretch_rate_mps > 0.0 else spring
    return max(spring + damping * stretch_rate_mps, 0.0)


@inline_jit
def cable_force_on_load(
    model: int,
    stiffness: float,
    damping: float,
    rest_length_m: float,
    load_point: Vec3,
    load_point_velocity: Vec3,
    quad_point: Vec3,
    quad_point_velocity: Vec3,
) -> tuple[Vec3, float, float]:
    """Force F_i the cable applies on the load (world), its tension and its stretch Delta l."""
    chord = sub(quad_point, load_point)
    length = norm(chord)
    direction = scale(1.0 / length, chord) if length > 0.0 else (0.0, 0.0, 1.0)
    stretch = length - rest_length_m  # as cable_stretch
    stretch_rate = dot(direction, sub(quad_point_velocity, load_point_velocity))
    tension = cable_tension(model, stiffness, damping, stretch, stretch_rate)
    return scale(tension, direction), tension, stretch


@inline_jit
def cable_stretch(rest_length_m: float, load_point: Vec3, quad_point: Vec3) -> float:
    """Delta l of eq. 10 from the attachment points alone (negative while slack)."""
    return norm(sub(quad_point, load_point)) - rest_length_m
