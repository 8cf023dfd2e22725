"""What ``slcli report`` runs and what its claims read: the three scenarios of report §5, the
two columns (slcli's defaults and ``+experiment=report_faithful``), the probes (a scenario rerun
with one switch changed, to isolate one cause) and the evidence gathered from them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from slcli.sim.runlog import RunLog

NOMINAL, OFFSET, DISTURBANCE = "nominal", "offset_attachment", "constant_velocity_disturbance"
SCENARIOS = (
    (NOMINAL, "§5.1 position and attitude maneuver", 2),
    (OFFSET, "§5.2 cables attached off the quadrotors' c.g.", 6),
    (DISTURBANCE, "§5.3 constant velocity with constant disturbance", 10),
)
COLUMNS = {"default": (), "faithful": ("+experiment=report_faithful",)}
DISTURBANCE_TIME_S = 35.0  # §5.3: the step starts at t = 35 s
DISTURBANCE_N = (0.0, 2.0, -1.0)  # §5.3: 2 N along y, -1 N along z
ACCELERATION_END_S = 7.0  # §5.3: 0 -> 2 m/s from t = 1 s in 6 s
MANEUVER_END_S = 20.0  # §5.1: to (5, 3, 8) m and (10, -10, 70)° in 20 s


@dataclass(frozen=True)
class Probe:
    """A scenario rerun from the defaults with one switch changed, to isolate one cause."""

    name: str
    scenario: str
    overrides: tuple[str, ...]


PROBES = (
    Probe("physical design", DISTURBANCE, ("load_controller.design_model=physical",)),
    Probe("e_RI from zero", OFFSET, ("quad_controller.trim_integral=false",)),
    Probe("offsets ignored", OFFSET, ("allocation.model_offsets=false",)),
)

Run = tuple[RunLog, dict[str, Any]]

#: What a design may not give the report (:attr:`Evidence.gaps`): the allocation's constraint
#: rows (the static attitude map, the force limit) and the notes, which explain the report
#: design's disagreements through its linear gain and the probes' switches.
ROWS, NOTES = "rows", "notes"


@dataclass(frozen=True)
class Measured:
    text: str
    agrees: bool | None  # None: not judged (runs too short, or the design lacks what it reads)


@dataclass
class Evidence:
    """Everything the claims and notes read: both columns, the probes and the side analyses."""

    columns: dict[str, dict[str, Run]]
    probes: dict[str, Run]  # empty where the notes are not written (gaps[NOTES])
    # static feasibility: largest angle along each ray; empty without rows (gaps[ROWS])
    attitude_limits_deg: dict[str, float]
    point_mass_peak_m: dict[str, float]  # ideal point mass under the run's gains, §5.3 step
    max_force_N: float
    cone_face_deg: float  # half-angle of the cone polygon's faces (inscribed in the cone)
    # load_drag_Nspm, integral_gain, physical_velocity_gain, cable_stiffness_Npm,
    # cone_half_angle_deg, min_tension_N
    extra: dict[str, float] = field(default_factory=dict)
    # ROWS / NOTES -> why this design does not give them (a design other than the report's)
    gaps: dict[str, str] = field(default_factory=dict)
    # a column's setting the design does not have -> why it was left out of that column
    dropped_settings: dict[str, str] = field(default_factory=dict)


Measure = Callable[[dict[str, Run], "Evidence"], Measured]


@dataclass(frozen=True)
class Claim:
    """One stated result. ``needs_s``: how long every run must last for it to be judged — the
    windows its criterion and note read, the §5.1 maneuver's end for a peak, the settled end
    for a final or steady value, the §5.3 step for "at all times"; a report of shorter runs
    marks it not judged, as a design without constraint rows does a claim ``needs_rows``."""

    section: str
    statement: str
    criterion: str
    measure: Measure
    explain: Callable[[Evidence], str] | None = None
    needs_s: float = 0.0
    needs_rows: bool = False  # it reads the allocation's constraint rows or their limits
