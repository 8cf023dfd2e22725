"""Static wind envelope (slcli.analysis.wind_envelope, ``slcli feasibility mode=wind``): the
mirror symmetry of the report's team, the thrust-limit closed form, monotonicity in the speed,
the drag sign, and the command's files."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from slcli.analysis.wind_envelope import WindEnvelope, wind_vector, wind_wrench
from slcli.config.build import assemble
from slcli.control.allocation import SlsqpAllocator
from slcli.sim.system import System


@pytest.fixture(scope="module")
def report(compose: Any) -> System:
    return assemble(compose("scenario=hover"))


def _envelope(system: System, **settings: Any) -> WindEnvelope:
    return WindEnvelope(system.plant, SlsqpAllocator(), system.max_thrust_N, **settings)


def test_wrench_opposes_the_load_drag(report: System) -> None:
    """At rest the air pushes the load along the wind (A_l w): the cables pull against it."""
    p = report.plant
    wrench = wind_wrench(p, wind_vector(2.0, 0.0))
    np.testing.assert_allclose(wrench, [-0.6, 0, p.load_mass_kg * p.gravity_mps2, 0, 0, 0])


def test_report_team_is_mirror_symmetric_in_y(report: System) -> None:
    """The report's team is symmetric about the load's x-z plane: wind towards +theta and
    -theta have the same limit."""
    envelope = _envelope(report)
    for direction in (90.0, 150.0):
        plus, minus = envelope.limit(direction), envelope.limit(-direction)
        assert plus.limit_mps == pytest.approx(minus.limit_mps, abs=2 * envelope.tolerance_mps)
        assert 5.0 < plus.limit_mps < 20.0


def test_feasible_below_the_limit_and_not_above(report: System) -> None:
    """Monotone in the speed: feasible at every speed up to the limit, infeasible past it."""
    envelope = _envelope(report)
    point = envelope.limit(0.0)
    tolerance = envelope.allocator.feasibility_tolerance
    for speed in np.linspace(0.0, point.limit_mps, 5):
        assert envelope.violation(float(speed), 0.0)[0] <= tolerance
    for speed in (point.limit_mps + 0.3, point.limit_mps + 2.0):
        assert envelope.violation(speed, 0.0)[0] > tolerance


def test_without_constraints_the_thrust_limit_binds_as_by_hand(report: System) -> None:
    """Four cables at the corners of a plane through the load c.g. (sum rho_i = 0), every row but
    the thrust limit removed: equal thrusts t_i = ((m_l + n m) g e_z - (A_l + n A) w) / n are
    optimal (max |t_i| >= |sum t_i| / n), so the limit is |sum t_i| = n T_max:
    V = sqrt((n T_max)^2 - ((m_l + n m) g)^2) / (A_l + n A), the same from every direction."""
    corners = np.array([[0.4, 0.2, 0.0], [0.4, -0.2, 0.0], [-0.4, -0.2, 0.0], [-0.4, 0.2, 0.0]])
    p = report.plant._replace(
        load_attachment_m=corners,
        quad_attachment_m=np.zeros((4, 3)),
        cable_length_m=np.full(4, 3.0),
    )
    allocator = SlsqpAllocator(
        safety_distance_m=0.0, min_tension_N=0.0, max_force_N=1e3, cone_half_angle_deg=89.9
    )
    envelope = WindEnvelope(p, allocator, report.max_thrust_N, max_tilt_deg=89.9)
    n, weight = 4, (p.load_mass_kg + 4 * p.quad_mass_kg) * p.gravity_mps2
    drag = p.load_drag_Nspm[0] + n * p.quad_drag_Nspm[0]
    by_hand = math.sqrt((n * report.max_thrust_N) ** 2 - weight**2) / drag
    for direction in (0.0, 60.0):
        point = envelope.limit(direction)
        assert point.binding == "thrust"
        assert point.limit_mps == pytest.approx(by_hand, abs=2 * envelope.tolerance_mps)


def test_command_writes_tables_and_polar_figure(slcli: Any, tmp_path: Path) -> None:
    out = tmp_path / "env"
    result = slcli(
        "feasibility",
        "mode=wind",
        f"out={out}",
        "direction_step_deg=90",
        "plants=report",
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    rows = list(csv.DictReader((out / "wind_envelope_report.csv").open()))
    assert [float(r["direction_deg"]) for r in rows] == [-180.0, -90.0, 0.0, 90.0]
    assert all(5.0 < float(r["limit_mps"]) < 20.0 for r in rows)
    assert "| 90 |" in (out / "wind_envelope_report.md").read_text()
    assert (out / "wind_envelope.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    assert "plant=report: limit min" in result.stdout


def test_command_rejects_a_bad_mode(slcli: Any, tmp_path: Path) -> None:
    result = slcli("feasibility", "mode=windy", f"out={tmp_path / 'x'}")
    assert result.returncode == 2
    assert "mode=windy" in result.stderr
    assert not (tmp_path / "x").exists()


def test_a_load_free_to_tilt_holds_past_the_level_limit(report: System) -> None:
    """With the load's attitude free it leans into the wind (the cone turns with it): 2 m/s past
    the level limit towards +x an equilibrium exists, with the load pitched, not rolled (mirror
    symmetry), and its cable forces carry the load's weight less its drag."""
    level = _envelope(report)
    speed = level.limit(0.0).limit_mps + 2.0
    tolerance = level.allocator.feasibility_tolerance
    assert level.violation(speed, 0.0)[0] > tolerance
    free = _envelope(report, load_attitude="free")
    worst, point = free.violation(speed, 0.0)
    assert worst <= tolerance
    assert abs(point.pitch_rad) > np.radians(5.0)
    assert abs(point.roll_rad) < np.radians(0.5)
    need = wind_wrench(report.plant, wind_vector(speed, 0.0))[:3]
    np.testing.assert_allclose(point.forces_world_N.sum(axis=0), need, atol=1e-6)


def test_a_yawed_load_turns_its_envelope_with_it(report: System) -> None:
    """Yaw is a symmetry of the static problem (gravity is along the yaw axis): the load held
    at yaw psi has, towards world direction theta, the level limit towards theta - psi."""
    level, yawed = _envelope(report), _envelope(report, load_euler_deg=(0.0, 0.0, 70.0))
    for direction in (0.0, 110.0):
        turned = yawed.limit(direction + 70.0).limit_mps
        assert turned == pytest.approx(
            level.limit(direction).limit_mps, abs=2 * level.tolerance_mps
        )


def test_a_tilted_load_leaning_into_the_wind_holds_more(report: System) -> None:
    """The cone turns with the load: pitched by -10 deg its z axis leans towards -x, the way the
    cables must lean against a wind towards +x (F_CG = m_l g e_z - A_l w), so the limit towards
    +x is higher than level and the one towards -x lower."""
    level, pitched = _envelope(report), _envelope(report, load_euler_deg=(0.0, -10.0, 0.0))
    assert pitched.limit(0.0).limit_mps > level.limit(0.0).limit_mps + 0.5
    assert pitched.limit(180.0).limit_mps < level.limit(180.0).limit_mps - 0.5


def test_command_rejects_bad_euler_angles(slcli: Any, tmp_path: Path) -> None:
    result = slcli("feasibility", "mode=wind", "load_euler_deg=10,95,0", f"out={tmp_path / 'x'}")
    assert result.returncode == 2
    assert "load_euler_deg=10,95,0" in result.stderr and "|pitch| < 90" in result.stderr
    assert not (tmp_path / "x").exists()
