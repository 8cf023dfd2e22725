"""Static wind envelope: the strongest steady horizontal wind in which the team can hold the load
at rest, from each direction (the physical limit a controller in wind is held to).

The report's drag model (eq. 1, 8) acts on the airspeed v - w, so at rest in a wind w the load
feels A_l w and each quadrotor A w (both at their c.g.: no moment). The equilibrium is then

* load: sum F_i = m_l g e_z - A_l w and sum rho_i x F_i = 0 (eq. 15, 19: F_CG with M = 0);
* quadrotor i: thrust vector t_i = F_i + m g e_z - A w, with |t_i| <= T_max = 4 k_f omega_max^2
  (eq. 4) and its tilt angle(t_i, e_z) <= the tilt limit;

plus eq. 22's rows on the cable forces F_i (separation of the quadrotors at the ends of the
straight cables along F_i, no crossing, taut, force limit, cone about the load z axis). At rest
the cables are straight along their forces, so eq. 22's predicted positions are exact here.

The drag acts at the load's c.g., so every attitude balances the same wrench. ``level`` holds
the load level, the attitude its controller keeps in hover (the reference): the limit the
report's controllers are held to. ``free`` adds the load's roll and pitch as unknowns (tilt at
most ``max_load_tilt_deg``): a load leaning into the wind turns the cone with the cables, so
its limit is higher, but a controller must then be told to tilt the load.

Each speed is a phase-1 problem (:func:`slcli.analysis.feasibility.phase_one`) on the
null-space term (and the load's angles), with the thrust and tilt rows added; the limit is
found by bisection on the speed, warm-started from the last feasible speed's equilibrium. The
allocation uses the load frame with yaw 0, so the wind direction is measured from the load's
+x axis (0 deg: blowing towards +x, i.e. from behind the load).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.projections.polar import PolarAxes

from slcli.analysis.feasibility import RowsFunction, phase_one
from slcli.control.allocation import AllocationGeometry, ConstrainedAllocatorBase
from slcli.files import write_text_atomic
from slcli.model.params import PlantParams
from slcli.model.rotation import euler_to_matrix
from slcli.outputs.figures.common import new_figure, save_figure


@dataclass(frozen=True)
class EnvelopePoint:
    direction_deg: float  # towards which the wind blows, from the load's +x axis
    limit_mps: float  # largest feasible speed (within the bisection tolerance)
    binding: str  # the largest row group just past the limit (several may tie there)
    capped: bool  # feasible up to the search's largest speed: the limit is beyond it
    roll_deg: float = 0.0  # the load's attitude at the limit
    pitch_deg: float = 0.0


def wind_vector(speed_mps: float, direction_deg: float) -> np.ndarray:
    """A horizontal wind of ``speed_mps`` blowing towards ``direction_deg`` (world frame, from
    its x axis: the load's at yaw 0)."""
    angle = math.radians(direction_deg)
    return speed_mps * np.array([math.cos(angle), math.sin(angle), 0.0])


def wind_wrench(plant: PlantParams, wind_mps: np.ndarray) -> np.ndarray:
    """(F_CG world, M) that holds the load at rest in wind ``wind_mps``: its weight less its
    drag A_l w, no moment (the drag acts at the c.g.). For a level load at yaw 0 the world is
    its body frame."""
    force = -plant.load_drag_Nspm * wind_mps
    force[2] += plant.load_mass_kg * plant.gravity_mps2
    return np.concatenate([force, np.zeros(3)])


def quadrotor_rows(
    plant: PlantParams, wind_mps: np.ndarray, max_tilt_deg: float, max_thrust_N: float
) -> RowsFunction:
    """Thrust rows |t_i| - T_max <= 0 and tilt rows |t_i,xy| - tan(tilt) t_i,z <= 0 of every
    quadrotor at rest, t_i = F_i + m g e_z - A w, with dh/dF (flat forces)."""
    offset = -plant.quad_drag_Nspm * wind_mps
    offset[2] += plant.quad_mass_kg * plant.gravity_mps2
    slope = math.tan(math.radians(max_tilt_deg))
    n = plant.n_quadrotors

    def rows(forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        values = np.zeros(2 * n)
        jacobian = np.zeros((2 * n, 3 * n))
        for i in range(n):
            thrust = forces[3 * i : 3 * i + 3] + offset
            magnitude = float(np.linalg.norm(thrust))
            values[i] = magnitude - max_thrust_N
            jacobian[i, 3 * i : 3 * i + 3] = thrust / max(magnitude, 1e-12)
            horizontal = math.sqrt(thrust[0] ** 2 + thrust[1] ** 2 + 1e-12)
            values[n + i] = horizontal - slope * thrust[2]
            jacobian[n + i, 3 * i : 3 * i + 3] = (
                thrust[0] / horizontal, thrust[1] / horizontal, -slope,
            )  # fmt: skip
        return values, jacobian

    return rows


def row_groups(n: int, faces: int) -> list[str]:
    """Names of the rows of :meth:`WindEnvelope.rows`, in order."""
    pairs = n * (n - 1) // 2
    names = ["separation"] * pairs + ["no crossing"] * pairs + ["taut"] * n
    names += ["force limit"] * n + ["cone"] * (n * faces) + ["thrust"] * n + ["tilt"] * n
    return names + ["load tilt"] * 3


LOAD_ATTITUDES = ("level", "free")
FINITE_STEP_RAD = 1e-6


@dataclass(frozen=True)
class Equilibrium:
    """A candidate equilibrium: cable forces (world) and the load's roll and pitch."""

    forces_world_N: np.ndarray  # (n, 3)
    roll_rad: float = 0.0
    pitch_rad: float = 0.0


@dataclass
class WindEnvelope:
    """Bisection on the wind speed of the static equilibrium problem, direction by direction.

    ``load_attitude``: ``level`` holds the load at ``load_euler_deg`` (roll, pitch, yaw, ZYX as
    eq. 3; level at yaw 0 by default, the attitude its controller keeps in hover; a maneuver's
    target attitude otherwise); ``free`` adds its roll and pitch as unknowns, tilted at most
    ``max_load_tilt_deg``, at the yaw of ``load_euler_deg``. Wind directions are in the world
    frame.
    """

    plant: PlantParams
    allocator: ConstrainedAllocatorBase
    max_thrust_N: float  # T_max, one quadrotor's rotors at the speed limit (eq. 4)
    max_tilt_deg: float = 45.0
    max_speed_mps: float = 40.0
    tolerance_mps: float = 0.05
    starts: int = 24  # fewer starts miss the feasible family: envelope(90) != envelope(-90)
    load_attitude: str = "level"
    max_load_tilt_deg: float = 30.0
    load_euler_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.load_attitude not in LOAD_ATTITUDES:
            raise ValueError(f"load_attitude={self.load_attitude}: one of {LOAD_ATTITUDES}")
        p = self.plant
        self.allocator.reset(
            AllocationGeometry(p.load_attachment_m, p.cable_length_m, p.cable_stiffness_Npm)
        )
        self._geometry = self.allocator._geometry
        self._offsets = np.zeros_like(p.load_attachment_m)
        self._groups = np.array(row_groups(p.n_quadrotors, self.allocator.cone_faces))
        self._free = self.load_attitude == "free"
        roll, pitch, yaw = np.radians(np.asarray(self.load_euler_deg, dtype=float))
        self._yaw = float(yaw)
        self._held = euler_to_matrix(float(roll), float(pitch), float(yaw))

    def _rotation(self, roll: float, pitch: float) -> np.ndarray:
        """Load body -> world at the unknowns' roll and pitch (free) or the held attitude."""
        return euler_to_matrix(roll, pitch, self._yaw) if self._free else self._held

    def _least_norm(self, wind: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """F_LN (eq. 20) of the wind's wrench in the load frame at ``rotation``."""
        world = wind_wrench(self.plant, wind)
        return self._geometry.least_norm(np.concatenate([rotation.T @ world[:3], world[3:]]))

    def _split(self, y: np.ndarray) -> tuple[np.ndarray, float, float]:
        """(null-space term c, roll, pitch) of the unknowns y."""
        if self._free:
            return y[:-2], float(y[-2]), float(y[-1])
        return y, 0.0, 0.0

    def _rows_at(
        self, wind: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, Equilibrium]:
        """Every row h(y), dh/dc, and the equilibrium at the unknowns y."""
        c, roll, pitch = self._split(y)
        rotation = self._rotation(roll, pitch)
        f_ln = self._least_norm(wind, rotation)
        values, jacobian = self.allocator.constraint_values(f_ln, c, self._offsets)
        forces = self.allocator.forces_from(f_ln, c).reshape(-1, 3) @ rotation.T
        thrust_rows = quadrotor_rows(self.plant, wind, self.max_tilt_deg, self.max_thrust_N)
        extra, extra_jacobian = thrust_rows(forces.ravel())
        body = np.kron(np.eye(self.plant.n_quadrotors), rotation) @ self._geometry.null_basis
        load_tilt = math.cos(math.radians(self.max_load_tilt_deg)) - math.cos(roll) * math.cos(
            pitch
        )
        # |roll|, |pitch| < 90 deg: excludes the equivalent Euler pairs of a load turned about
        # its z axis (roll + 180, 180 - pitch), which would mean another wind direction
        flips = [roll**2 - (math.pi / 2) ** 2, pitch**2 - (math.pi / 2) ** 2]
        values = np.concatenate([values, extra, [load_tilt], flips])
        jacobian = np.vstack([jacobian, extra_jacobian @ body, np.zeros((3, c.size))])
        return values, jacobian, Equilibrium(forces, roll, pitch)

    def rows(self, wind: np.ndarray) -> RowsFunction:
        """h(y) and dh/dy for the wind ``wind``; the load's angles by central differences."""

        def rows(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            values, jacobian, _ = self._rows_at(wind, y)
            if not self._free:
                return values, jacobian
            columns = []
            for k in (-2, -1):
                step = np.zeros_like(y)
                step[k] = FINITE_STEP_RAD
                upper = self._rows_at(wind, y + step)[0]
                lower = self._rows_at(wind, y - step)[0]
                columns.append((upper - lower) / (2 * FINITE_STEP_RAD))
            return values, np.hstack([jacobian, np.stack(columns, axis=1)])

        return rows

    def _unknowns(self, wind: np.ndarray, warm: Equilibrium) -> np.ndarray:
        """The unknowns y of an equilibrium (its forces on the present wind's f_LN)."""
        rotation = self._rotation(warm.roll_rad, warm.pitch_rad)
        f_ln = self._least_norm(wind, rotation)
        c = self._geometry.null_basis.T @ ((warm.forces_world_N @ rotation).ravel() - f_ln)
        return np.concatenate([c, [warm.roll_rad, warm.pitch_rad]]) if self._free else c

    def violation(
        self, speed_mps: float, direction_deg: float, warm: Equilibrium | None = None
    ) -> tuple[float, Equilibrium]:
        """(least max row, the equilibrium reaching it) at one wind speed and direction."""
        wind = wind_vector(speed_mps, direction_deg)
        level = self._least_norm(wind, self._rotation(0.0, 0.0))
        guesses = self.allocator.initial_guesses(level)
        rng = np.random.default_rng(self.seed)
        scale = max(float(np.linalg.norm(level)), 1e-3)
        while len(guesses) < self.starts:
            guesses.append(scale * rng.standard_normal(level.size - 6))
        if self._free:
            spread = 0.5 * math.radians(self.max_load_tilt_deg)
            angles = [np.zeros(2)] + [rng.uniform(-spread, spread, 2) for _ in guesses[1:]]
            guesses = [np.concatenate([g, a]) for g, a in zip(guesses, angles, strict=True)]
        if warm is not None:
            guesses.insert(0, self._unknowns(wind, warm))
        worst, y = phase_one(self.rows(wind), guesses[: self.starts])
        return worst, self._rows_at(wind, y)[2]

    def binding_row(self, speed_mps: float, direction_deg: float, point: Equilibrium) -> str:
        """The row group of the largest row at the equilibrium ``point``."""
        wind = wind_vector(speed_mps, direction_deg)
        values = self._rows_at(wind, self._unknowns(wind, point))[0]
        return str(self._groups[int(np.argmax(values))])

    def limit(self, direction_deg: float) -> EnvelopePoint:
        """The largest feasible speed towards ``direction_deg`` (0 if even still air is not)."""
        tol = self.allocator.feasibility_tolerance
        worst, best = self.violation(0.0, direction_deg)
        if worst > tol:
            binding = self.binding_row(0.0, direction_deg, best)
            return EnvelopePoint(direction_deg, 0.0, binding, False)
        low, high = 0.0, self.max_speed_mps
        worst, top = self.violation(high, direction_deg, best)
        if worst <= tol:
            return EnvelopePoint(direction_deg, high, "-", True, *self._attitude_deg(top))
        binding = self.binding_row(high, direction_deg, top)
        while high - low > self.tolerance_mps:
            middle = 0.5 * (low + high)
            worst, candidate = self.violation(middle, direction_deg, best)
            if worst <= tol:
                low, best = middle, candidate
            else:
                high, binding = middle, self.binding_row(middle, direction_deg, candidate)
        return EnvelopePoint(direction_deg, low, binding, False, *self._attitude_deg(best))

    def _attitude_deg(self, point: Equilibrium) -> tuple[float, float]:
        """(roll, pitch) [deg] of the load at ``point``: the unknowns', or the held ones."""
        if self._free:
            return math.degrees(point.roll_rad), math.degrees(point.pitch_rad)
        return float(self.load_euler_deg[0]), float(self.load_euler_deg[1])

    def sweep(self, directions_deg: np.ndarray) -> list[EnvelopePoint]:
        return [self.limit(float(d)) for d in directions_deg]


def write_envelope_tables(points: list[EnvelopePoint], stem: Path, title: str) -> list[Path]:
    """``stem``.csv and ``stem``.md: direction, limit speed, binding row group."""
    csv = ["direction_deg,limit_mps,binding,capped,load_roll_deg,load_pitch_deg"]
    csv += [
        f"{p.direction_deg:g},{p.limit_mps:.3f},{p.binding},{p.capped},"
        f"{p.roll_deg:.2f},{p.pitch_deg:.2f}"
        for p in points
    ]
    limits = np.array([p.limit_mps for p in points])
    md = [
        f"# {title}",
        "",
        f"min {limits.min():.2f} m/s, median {np.median(limits):.2f} m/s, "
        f"max {limits.max():.2f} m/s",
        "",
        "| wind towards [deg, world; the load's x at yaw 0] | limit [m/s] | largest row past it "
        "| load roll / pitch at the limit [deg] |",
        "|---:|---:|---|---|",
    ]
    md += [
        f"| {p.direction_deg:g} | {'≥ ' if p.capped else ''}{p.limit_mps:.2f} | {p.binding} "
        f"| {p.roll_deg:.1f} / {p.pitch_deg:.1f} |"
        for p in points
    ]
    csv_path, md_path = stem.with_suffix(".csv"), stem.with_suffix(".md")
    write_text_atomic(csv_path, "\n".join(csv) + "\n")
    write_text_atomic(md_path, "\n".join(md) + "\n")
    return [csv_path, md_path]


def plot_envelopes(envelopes: dict[str, list[EnvelopePoint]], out_path: Path) -> Path:
    """Polar plot of the limit speed against the wind direction, one curve per team."""
    fig = new_figure(6.5, 6.5)
    ax: PolarAxes = fig.add_subplot(projection="polar")  # type: ignore[assignment]
    for name, points in envelopes.items():
        angles = np.radians([p.direction_deg for p in points] + [points[0].direction_deg])
        speeds = [p.limit_mps for p in points] + [points[0].limit_mps]
        ax.plot(angles, speeds, marker="o", markersize=3, label=name)
    ax.set_title("static wind envelope: largest steady wind [m/s] with a constrained\n"
                 "equilibrium, against the direction it blows to (deg from load +x)")  # fmt: skip
    ax.set_rlabel_position(100)
    ax.text(math.radians(100), ax.get_rmax() * 1.08, "m/s", fontsize=8)
    ax.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.12), fontsize="small")
    return save_figure(fig, out_path, 110)
