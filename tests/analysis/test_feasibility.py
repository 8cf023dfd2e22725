"""Static attitude feasibility (slcli.analysis.feasibility, ``slcli feasibility``): the cable
forces' cone bounds the attitude at rest; level hover is feasible; the map and the command."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from slcli.analysis.feasibility import (
    FeasibilityPoint,
    hover_wrench_body,
    largest_feasible,
    least_violation,
    static_map,
)
from slcli.config.build import assemble
from slcli.control.allocation import AllocationGeometry, SlsqpAllocator
from slcli.sim.system import System

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def system(compose: Any) -> System:
    return assemble(compose("scenario=hover"))


def _allocator(system: System, **settings: Any) -> SlsqpAllocator:
    allocator = SlsqpAllocator(**settings)
    p = system.plant
    allocator.reset(
        AllocationGeometry(p.load_attachment_m, p.cable_length_m, p.cable_stiffness_Npm)
    )
    return allocator


def test_hover_wrench_is_the_weight_in_the_load_frame(system: System) -> None:
    wrench = hover_wrench_body(system.plant, 30.0, 0.0)
    weight = system.plant.load_mass_kg * system.plant.gravity_mps2
    np.testing.assert_allclose(wrench, [0, weight * 0.5, weight * np.cos(np.radians(30)), 0, 0, 0])


def test_level_hover_is_feasible_and_a_tilt_beyond_the_cone_is_not(system: System) -> None:
    """Every cable force lies within the cone about the load's z axis, so their sum does too:
    at rest the load cannot tilt further than the cone's half-angle (35 deg here)."""
    allocator = _allocator(system, cone_half_angle_deg=35.0)
    offsets = np.zeros((3, 3))
    level = least_violation(allocator, hover_wrench_body(system.plant, 0, 0), offsets, 8)
    assert level <= allocator.feasibility_tolerance
    beyond = least_violation(allocator, hover_wrench_body(system.plant, 0, 38.0), offsets, 8)
    assert beyond > 0.01


def test_static_map_rays_and_largest_feasible(system: System) -> None:
    allocator = _allocator(system, cone_half_angle_deg=35.0)
    pitches = np.arange(0.0, 45.1, 5.0)
    points = static_map(system.plant, allocator, np.array([0.0]), pitches, starts=6)
    assert [p.pitch_deg for p in points] == list(pitches)
    limit = largest_feasible(points, (0.0, 1.0))
    assert 20.0 <= limit <= 35.0
    assert all(p.feasible == (p.pitch_deg <= limit) for p in points)


def test_largest_feasible_stops_at_the_first_infeasible_point() -> None:
    points = [
        FeasibilityPoint(a, a, 0.0 if ok else 1.0, ok)
        for a, ok in ((0, True), (10, True), (20, False), (30, True))
    ]
    assert largest_feasible(points, (1.0, 1.0)) == 10.0
    assert largest_feasible(points, (1.0, 0.0)) == 0.0  # only the origin lies on this ray


@pytest.mark.slow
def test_feasibility_command_writes_the_map_csv_and_png(slcli: Any, tmp_path: Path) -> None:
    result = slcli("feasibility", f"out={tmp_path}", "step_deg=15", "max_deg=45")
    assert result.returncode == 0, result.stderr
    rows = (tmp_path / "static_feasibility.csv").read_text().splitlines()
    assert rows[0] == "roll_deg,pitch_deg,worst_row,feasible" and len(rows) == 1 + 4 * 7
    assert "0,0," in rows[1 + 3] and rows[1 + 3].endswith("True")  # level hover
    assert (tmp_path / "attitude_feasibility.png").read_bytes()[:8] == PNG_SIGNATURE
    assert "roll=" in result.stdout


def test_feasibility_command_rejects_a_bad_step(slcli: Any, tmp_path: Path) -> None:
    result = slcli("feasibility", f"out={tmp_path}", "step_deg=-1")
    assert result.returncode == 2
    assert (
        result.stderr.strip() == "slcli: error: step_deg=-1: must be a finite number > 0 and <= 90"
    )
