"""Faults in flight: reconfigured allocation, recovery, free fall, the 3 -> 2 case."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize
from mcap.reader import make_reader

from slcli.config.build import assemble
from slcli.control.allocation import AllocationGeometry, geometry_matrix
from slcli.control.constraints import cone_polygon
from slcli.errors import ConfigError
from slcli.model.rotation import euler_to_matrix
from slcli.model.state import POS, QUAT
from slcli.outputs.mcap import read_topic_messages
from slcli.sim.loop import simulate
from slcli.sim.period import allocate_world, rebuild_team
from slcli.sim.system import System

FOUR = ("scenario=hover", "plant=four_corners")


def _system(compose: Callable[..., object], *overrides: str) -> System:
    return assemble(compose(*overrides))


def test_reconfigured_allocation_balances_the_wrench_and_keeps_every_constraint(compose):
    """Team of four without cable 1: G F = F_CG with column 1 removed, every eq. 22 row holds
    (checked here from the forces alone: predicted positions, tensions, cone angles)."""
    system = _system(compose, *FOUR)
    p = system.plant
    x = np.zeros(13 + 17 * 4)
    x[POS + 2], x[QUAT] = 1.0, 1.0
    for i in range(4):  # quadrotors level: their offsets are zero anyway
        x[13 + 17 * i + QUAT] = 1.0
    team = np.array([0, 2, 3])
    hover = np.full((4, 3), [0.0, 0.0, 1.0])
    system.allocator.reset(_geometry_all(system))
    rebuild_team(system, x, team, hover)
    # the weight's centre of pressure moved toward quadrotor 3 (-0.4, 0.2): every remaining
    # cable then has a positive vertical share (at the bare hover wrench quadrotor 3's is zero)
    weight = p.load_mass_kg * p.gravity_mps2
    wrench = np.array([0.0, 0.0, weight, 0.025 * weight, 0.05 * weight, 0.005])
    for _ in range(40):  # allocation periods from the warm start
        result, forces_world = allocate_world(system, x, wrench, team=team)
        if result.status == 0:
            break
    assert result.status == 0
    forces = result.forces_body_N  # load level: body frame = world frame
    assert np.allclose(forces_world, forces)
    assert np.all(forces[1] == 0.0)
    rho = p.load_attachment_m
    total = forces[team].sum(axis=0)
    moment = sum(np.cross(rho[i], forces[i]) for i in team)
    assert np.allclose(np.concatenate([total, moment]), wrench, atol=1e-9)
    alloc = system.allocator
    magnitude = np.linalg.norm(forces[team], axis=1)
    assert np.all(magnitude <= alloc.max_force_N + 1e-6)
    assert system.faults is None  # no fault config: the rebuilt team keeps T_min of the allocator
    assert np.all(magnitude >= alloc.min_tension_N - 1e-6)
    cone = np.degrees(np.arccos(forces[team, 2] / magnitude))
    assert np.all(cone <= alloc.cone_half_angle_deg + 1e-6)
    reach = p.cable_length_m[team, None] + magnitude[:, None] / p.cable_stiffness_Npm
    predicted = rho[team] + reach * forces[team] / magnitude[:, None]
    for a in range(3):
        for b in range(a + 1, 3):
            gap = np.linalg.norm(predicted[a] - predicted[b])
            assert gap >= alloc.safety_distance_m - 1e-4


def _geometry_all(system: System) -> AllocationGeometry:
    p = system.plant
    return AllocationGeometry(p.load_attachment_m, p.cable_length_m, p.cable_stiffness_Npm)


@pytest.mark.slow
def test_hovering_team_of_four_recovers_within_5_cm_after_losing_one(compose):
    system = _system(compose, *FOUR, "fault=quad_loss", "fault.time_s=2", "scenario.duration_s=25")
    outcome = simulate(system)
    log = outcome.log
    assert outcome.status == "ok", outcome.status_reason
    error = np.linalg.norm(log.position_error_m, axis=1)
    assert error[-1] < 0.05
    assert error[log.t_s > 2.0].max() > error[-1]  # the fault did disturb the load
    assert log.cable_tension_N[log.t_s > 2.0, 1].max() == 0.0  # the cable was let go
    fallen = log.quad_position_m[-1, 1]
    assert fallen[2] == pytest.approx(0.0, abs=1e-12)  # landed on the flat ground
    assert np.all(log.quad_velocity_mps[-1, 1] == 0.0)


def test_falling_vehicle_follows_the_closed_form_of_gravity_and_linear_drag(compose):
    """Released, rotors off: m dv/dt = -m g e_z - A v, so with v1 = v(t1)
    v(t) = v_inf + (v1 - v_inf) e^{-A (t - t1) / m}, v_inf = -(m g / A_z) e_z, and x(t) its
    integral; t1 = 0.1 s after the fault, when the rotor thrust has decayed by e^-20."""
    start = "[0.0,0.0,20.0]"
    system = _system(
        compose,
        *FOUR,
        f"scenario.initial_position_m={start}",
        "scenario.trajectory.start=[0.0,0.0,20.0,0.0,0.0,0.0]",
        "fault=quad_loss",
        "fault.time_s=1.0",
        "scenario.duration_s=3.0",
    )
    log = simulate(system).log
    p = system.plant
    m, g, drag = p.quad_mass_kg, p.gravity_mps2, p.quad_drag_Nspm
    k1 = int(np.searchsorted(log.t_s, 1.1))
    t = log.t_s[k1:] - log.t_s[k1]
    x1, v1 = log.quad_position_m[k1, 1], log.quad_velocity_mps[k1, 1]
    v_inf = np.array([0.0, 0.0, -m * g / drag[2]])
    decay = np.exp(-np.outer(t, drag) / m)
    velocity = v_inf + (v1 - v_inf) * decay
    position = x1 + v_inf * t[:, None] + (v1 - v_inf) * (m / drag) * (1.0 - decay)
    assert log.quad_position_m[-1, 1, 2] > 1.0  # still in the air: no landing in the window
    assert np.abs(log.quad_velocity_mps[k1:, 1] - velocity).max() < 1e-6
    assert np.abs(log.quad_position_m[k1:, 1] - position).max() < 1e-6
    assert t[-1] > 1.5 and v1[2] < -0.5  # a long fall, from a falling start


def test_three_to_two_ends_infeasible_with_exit_1_and_all_outputs(slcli, tmp_path: Path):
    out = tmp_path / "run"
    done = slcli(
        "run", "scenario=hover", "fault=quad_loss", "fault.time_s=0.5",
        "scenario.duration_s=2", f"hydra.run.dir={out}",
    )  # fmt: skip
    assert done.returncode == 1, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "infeasible"
    assert "quad_loss of quadrotor 1" in summary["status_reason"]
    assert "rank 5 < 6" in summary["status_reason"]
    assert summary["sim_time_s"] == pytest.approx(0.6)  # detected 0.1 s after the fault
    assert summary["fault_time_s"] == 0.5
    with open(out / "log.mcap", "rb") as handle:
        messages = sum(1 for _ in make_reader(handle, validate_crcs=True).iter_messages())
    assert messages > 0
    scenes = read_topic_messages(out / "log.mcap", "/scene")
    for log_time, scene in scenes:  # the released cable vanishes, the lost vehicle's trail is red
        entities = {e.id: e for e in scene.entities}
        cable = entities["cable_1"].lines[0]
        ends = np.array([[q.x, q.y, q.z] for q in cable.points])
        released = log_time >= 0.5e9
        assert (np.linalg.norm(ends[1] - ends[0]) == 0.0) == released
        assert (cable.color.a == 0.0) == released
        assert (
            entities["trail_quad_1"].lines[0].color.r
            > 0.8
            > entities["trail_quad_0"].lines[0].color.r
        )
    for name in ("states.png", "errors.png", "forces_separation.png", "trajectory_3d.png"):
        assert (out / "figures" / name).stat().st_size > 0


def test_cut_loose_vehicle_holds_its_position(compose):
    system = _system(
        compose, *FOUR, "fault=cable_break", "fault.time_s=1.0", "scenario.duration_s=8"
    )
    outcome = simulate(system)
    log = outcome.log
    assert outcome.status == "ok", outcome.status_reason
    k = int(np.searchsorted(log.t_s, 1.1))
    hold = log.quad_position_m[k, 1]
    assert np.all(log.cable_tension_N[log.t_s >= 1.0, 1] == 0.0)
    drift = np.linalg.norm(log.quad_position_m[k:, 1] - hold, axis=1)
    assert drift[-1] < 0.01 and drift.max() < 0.2


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("fault.quad=4", "fault.quad=4"),
        ("fault.time_s=-1", "fault.time_s=-1"),
        ("fault.kind=meteor", "fault.kind='meteor'"),
        ("fault.more=[{kind:cable_break,quad:0,time_s:1,colour:red}]", "fault.more.0.colour"),
    ],
)
def test_bad_fault_values_name_the_key(compose, override: str, key: str):
    with pytest.raises(ConfigError, match=None) as error:
        assemble(compose(*FOUR, "fault=quad_loss", override))
    assert str(error.value).startswith(key.split("=")[0])


def _best_smallest_lift_N(rho: np.ndarray, euler_deg: tuple[float, float, float]) -> float | None:
    """max over cable forces F (G F = the static hold wrench, every F_i inside the eq. 22 cone
    polygon) of min_i F_i,z (load body z); None when no such F exists (a linear program)."""
    rotation = euler_to_matrix(*np.radians(euler_deg))
    wrench = np.concatenate([rotation.T @ [0.0, 0.0, 0.4 * 9.81], np.zeros(3)])
    n = rho.shape[0]
    normals = cone_polygon(45.0, 8)
    upper = np.zeros((n * (len(normals) + 1), 3 * n + 1))
    for i in range(n):
        rows = upper[i * (len(normals) + 1) :][: len(normals) + 1]
        rows[:-1, 3 * i : 3 * i + 3] = normals  # a . F_i <= 0
        rows[-1, 3 * i + 2], rows[-1, -1] = -1.0, 1.0  # s <= F_i,z
    cost = np.zeros(3 * n + 1)
    cost[-1] = -1.0
    result = scipy.optimize.linprog(
        cost, A_ub=upper, b_ub=np.zeros(len(upper)),
        A_eq=np.hstack([geometry_matrix(rho), np.zeros((6, 1))]), b_eq=wrench,
        bounds=[(None, None)] * (3 * n + 1),
    )  # fmt: skip
    return -float(result.fun) if result.status == 0 else None


FOUR_CORNERS = np.array([[0.4, 0.2, 0.1], [0.4, -0.2, 0.1], [-0.4, -0.2, 0.1], [-0.4, 0.2, 0.1]])


@pytest.mark.parametrize("lost", [0, 1, 2, 3])
def test_a_corner_team_that_loses_one_leaves_the_diagonal_vehicle_no_lift_at_hover(lost: int):
    """Why the rebuilt team's T_min defaults to 0 (docs/results/faults.md): with the c.g. on the
    diagonal of the remaining three attachment points (all at the same height), no allocation
    gives the vehicle opposite the lost one any lift at level hover; at the §5.1 final attitude
    losing quadrotor 0 or 3 leaves no allocation inside the cones at all (the fault_timing
    sweep's infeasible columns)."""
    team = FOUR_CORNERS[[i for i in range(4) if i != lost]]
    assert _best_smallest_lift_N(FOUR_CORNERS, (0.0, 0.0, 0.0)) > 0.5  # all four: ~0.98 N each
    assert abs(_best_smallest_lift_N(team, (0.0, 0.0, 0.0))) < 1e-9
    tilted = _best_smallest_lift_N(team, (10.0, -10.0, 70.0))
    if lost in (0, 3):
        assert tilted is None
    else:
        assert tilted is not None and 0.0 < tilted < 0.3


def test_a_lost_vehicle_lands_on_the_terrain_under_it(compose):
    """Over terrain the falling vehicle stops on the surface at its own (x, y), not on z = 0:
    here a ground 2 m below the flat-ground plane, with a cross-track wave under the team."""
    system = _system(
        compose, *FOUR, "terrain=rolling_hills", "terrain.surface.base_height_m=-2.0",
        "fault=quad_loss", "fault.time_s=0.5", "scenario.duration_s=3.0",
    )  # fmt: skip
    assert system.terrain is not None
    log = simulate(system).log
    fallen = log.quad_position_m[-1, 1]
    surface = system.terrain.surface
    ground = float(np.asarray(surface.height(fallen[:1], fallen[1:2]))[0])
    assert ground < -1.5  # the terrain, far from the flat ground's z = 0
    assert fallen[2] == pytest.approx(ground, abs=1e-4)  # the height is taken once a period
    assert np.all(log.quad_velocity_mps[-1, 1] == 0.0)  # landed, not falling through
