"""Independent oracles for the allocation's rows, the terrain clearance rows and the disturbance.

Every expected value here is computed by a separate, deliberately plain numpy transcription of
the report's definitions (eq. 18-22, the clearance row, eq. 8-9 with the eq. 38 wrench), never by
the function under test: the rows of ``constraint_rows`` against ``numpy_rows``; allocations in
which each constraint family binds are checked for feasibility by ``numpy_rows`` and for the
wrench by a G built from cross products; clearance rows against ``x_L + R P_i`` and a plane's
height written out by hand; the disturbance by the load's initial acceleration.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from slcli.control.allocation import (
    AllocationGeometry,
    NullspaceQpAllocator,
    SlsqpAllocator,
    constraint_count,
    constraint_rows,
)
from slcli.control.clearance import ClearanceRows
from slcli.model.dynamics import system_rhs
from slcli.model.faults import no_faults
from slcli.model.params import PlantParams
from slcli.model.state import LOAD_SIZE, OMEGA, POS, QUAD_SIZE, QUAT, VEL, state_size
from slcli.scenario.disturbance import FilteredStep
from slcli.scenario.terrain.surfaces import AnalyticTerrain

RHO = np.array([[0.4, 0.2, 0.1], [0.4, -0.2, 0.1], [-0.4, 0.0, 0.1]])  # Table 3
LENGTH = np.array([3.0, 3.0, 3.0])
STIFFNESS = 100.0
WEIGHT = np.array([0.0, 0.0, 0.4 * 9.81, 0.0, 0.0, 0.0])  # load weight as (F, M)
PAIRS = list(itertools.combinations(range(3), 2))
#: The SQP stops within its feasibility tolerance (1e-4 N or m) of a binding row; measured on
#: these requests: within 2e-6 (PIQP) and 1e-9 (SLSQP), so 1e-5 leaves room for rounding only.
BIND_TOL = 1e-5


def numpy_geometry_matrix(rho: np.ndarray) -> np.ndarray:
    """G of eq. 18-19 from its definition: sum F_i = F, sum rho_i x F_i = M."""
    columns = []
    for r in rho:
        for e in np.eye(3):
            columns.append(np.concatenate([e, np.cross(r, e)]))
    return np.array(columns).T


def numpy_positions(forces: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """P_i = rho_i + (l_i + |F_i| / K) F_i / |F_i| - o_i, load frame."""
    out = np.empty((3, 3))
    for i in range(3):
        f = forces[i]
        size = np.sqrt(f @ f)
        out[i] = RHO[i] + (LENGTH[i] + size / STIFFNESS) * f / size - offsets[i]
    return out


def cone_row_values(force: np.ndarray, half_angle_deg: float, faces: int) -> np.ndarray:
    """The polygon inscribed in the cone (vertices on it at azimuths 2 pi k / faces): a face
    between vertices k and k+1 has outward normal (cos phi, sin phi, -tan(a) cos(pi/faces))
    at phi = 2 pi (k + 1/2) / faces; the row is that normal dotted with F."""
    rows = []
    for k in range(faces):
        phi = 2 * math.pi * (k + 0.5) / faces
        rows.append(
            math.cos(phi) * force[0]
            + math.sin(phi) * force[1]
            - math.tan(math.radians(half_angle_deg)) * math.cos(math.pi / faces) * force[2]
        )
    return np.array(rows)


def numpy_rows(
    forces: np.ndarray,
    offsets: np.ndarray,
    *,
    safety: float = 1.45,
    t_min: float = 0.2,
    f_max: float = 6.0,
    cone_deg: float = 45.0,
    faces: int = 8,
) -> np.ndarray:
    """Every row h(F) <= 0 of eq. 22 in constraint_rows' order, written out one by one."""
    p = numpy_positions(forces, offsets)
    separation = [safety - np.linalg.norm(p[i] - p[j]) for i, j in PAIRS]
    crossing = []
    for i, j in PAIRS:
        e = (RHO[i] - RHO[j])[:2]
        e = e / np.linalg.norm(e)
        crossing.append(-(e @ (p[i] - p[j])[:2]))
    magnitudes = np.linalg.norm(forces, axis=1)
    taut = list(t_min - magnitudes)
    limit = list(magnitudes - f_max)
    cone = [v for i in range(3) for v in cone_row_values(forces[i], cone_deg, faces)]
    return np.array(separation + crossing + taut + limit + cone)


def rows_under_test(
    geometry: AllocationGeometry,
    forces: np.ndarray,
    offsets: np.ndarray,
    allocator: NullspaceQpAllocator,
) -> np.ndarray:
    lim = allocator._limits()
    size = constraint_count(3, allocator.cone_faces)
    values, jac, njac = np.zeros(size), np.zeros((size, 9)), np.zeros((size, 3))
    constraint_rows(
        forces.ravel(), np.zeros(3), geometry.null_basis, geometry.load_attachment_m, offsets,
        geometry.cable_length_m, geometry.cable_stiffness_Npm, geometry.pairs,
        geometry.order_directions, lim.safety_distance_m, lim.min_tension_N, lim.max_force_N,
        lim.cone_normals, values, jac, njac,
    )  # fmt: skip
    return values


@pytest.fixture()
def geometry() -> AllocationGeometry:
    return AllocationGeometry(RHO, LENGTH, STIFFNESS)


@pytest.mark.parametrize("seed", range(5))
def test_constraint_rows_equal_their_numpy_transcription(
    geometry: AllocationGeometry, seed: int
) -> None:
    """Tilted, stretched cables with quadrotor offsets and limits other than the defaults: every
    row value agrees with the plain transcription to rounding (1e-12 on values of order 1)."""
    rng = np.random.default_rng(seed)
    forces = np.array([0.0, 0.0, 1.4]) + rng.normal(0.0, 0.6, (3, 3))
    offsets = rng.normal(0.0, 0.05, (3, 3))
    settings = dict(
        safety_distance_m=1.2 + 0.1 * seed, min_tension_N=0.3, max_force_N=2.5,
        cone_half_angle_deg=35.0, cone_faces=6,
    )  # fmt: skip
    allocator = NullspaceQpAllocator(**settings)  # type: ignore[arg-type]
    expected = numpy_rows(
        forces, offsets, safety=settings["safety_distance_m"], t_min=0.3, f_max=2.5,
        cone_deg=35.0, faces=6,
    )  # fmt: skip
    np.testing.assert_allclose(
        rows_under_test(geometry, forces, offsets, allocator), expected, rtol=0, atol=1e-12
    )


def test_cone_polygon_is_inscribed_in_the_cone() -> None:
    """Geometry of the linear cone rows, from the cone itself: a force on the cone surface at a
    vertex azimuth is on the polygon (max row 0); at a face's mid-azimuth it is outside (the
    polygon is inside the cone); a force 1 degree inside the cone's inscribed circle is inside."""
    alpha, faces = math.radians(45.0), 8
    for k in range(faces):
        vertex = 2 * math.pi * k / faces
        on_cone = np.array(
            [
                math.sin(alpha) * math.cos(vertex),
                math.sin(alpha) * math.sin(vertex),
                math.cos(alpha),
            ]
        )
        assert cone_row_values(on_cone, 45.0, faces).max() == pytest.approx(0.0, abs=1e-12)
        middle = vertex + math.pi / faces
        outside = np.array(
            [
                math.sin(alpha) * math.cos(middle),
                math.sin(alpha) * math.sin(middle),
                math.cos(alpha),
            ]
        )
        assert cone_row_values(outside, 45.0, faces).max() > 0.02
    inner = math.atan(math.tan(alpha) * math.cos(math.pi / faces)) - math.radians(1.0)
    for phi in np.linspace(0, 2 * math.pi, 17):
        f = np.array(
            [math.sin(inner) * math.cos(phi), math.sin(inner) * math.sin(phi), math.cos(inner)]
        )
        assert cone_row_values(f, 45.0, faces).max() < 0.0


def _angle_deg(forces: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(forces[:, 2] / np.linalg.norm(forces, axis=1)))


def _check_allocation(forces: np.ndarray, wrench: np.ndarray, rows: np.ndarray) -> None:
    """The wrench is reproduced exactly (eq. 17) and every row is met."""
    np.testing.assert_allclose(numpy_geometry_matrix(RHO) @ forces.ravel(), wrench, atol=1e-12)
    assert rows.max() <= BIND_TOL, rows


#: A wrench that unloads the third (rear) cable: hover weight plus a pitch moment.
UNLOADING = WEIGHT + np.array([0.0, 0.0, 0.0, 0.0, -1.2, 0.0])
#: Hover weight plus 1 N along x: the cables lean forward (the fronts by 17.7 degrees).
LATERAL = WEIGHT + np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
#: Row blocks of ``numpy_rows`` (3 pairs, 3 cables, 8 cone faces).
BLOCKS = {"separation": slice(0, 3), "tension": slice(6, 9), "force": slice(9, 12)}
BLOCKS["cone"] = slice(12, 36)


@pytest.mark.parametrize(
    ("family", "settings", "wrench"),
    [
        ("separation", {}, WEIGHT),
        ("tension", {"min_tension_N": 0.6}, UNLOADING),
        ("force", {"max_force_N": 1.85, "safety_distance_m": 0.3}, LATERAL),
        ("cone", {"cone_half_angle_deg": 15.0, "safety_distance_m": 0.3}, LATERAL),
    ],
)
def test_each_constraint_family_binds_and_holds(
    geometry: AllocationGeometry, family: str, settings: dict[str, float], wrench: np.ndarray
) -> None:
    """For each family a request whose optimum without that bound breaks it (separation: the
    least-norm split of eq. 20; the others: the allocation at the default bound): the allocation,
    by PIQP and by the SLSQP reference, meets every row and holds the family's row at its bound,
    checked by the numpy rows and the numpy G."""
    offsets = np.zeros((3, 3))
    kwargs: dict[str, Any] = dict(
        safety=settings.get("safety_distance_m", 1.45), t_min=settings.get("min_tension_N", 0.2),
        f_max=settings.get("max_force_N", 6.0), cone_deg=settings.get("cone_half_angle_deg", 45.0),
    )  # fmt: skip
    if family == "separation":
        unbounded = (np.linalg.pinv(numpy_geometry_matrix(RHO)) @ wrench).reshape(3, 3)
    else:
        default = NullspaceQpAllocator(safety_distance_m=kwargs["safety"])
        default.reset(geometry)
        unbounded = default.allocate(wrench, offsets).forces_body_N
    assert numpy_rows(unbounded, offsets, **kwargs)[BLOCKS[family]].max() > 0.01  # would break
    for allocator in (NullspaceQpAllocator(**settings), SlsqpAllocator(**settings)):  # type: ignore[arg-type]
        allocator.reset(geometry)
        result = allocator.allocate(wrench, offsets)
        assert not result.failed, (family, result.status)
        forces = result.forces_body_N
        rows = numpy_rows(forces, offsets, **kwargs)
        _check_allocation(forces, wrench, rows)
        assert rows[BLOCKS[family]].max() == pytest.approx(0.0, abs=BIND_TOL), (family, rows)
        magnitudes = np.linalg.norm(forces, axis=1)
        if family == "separation":
            distances = [np.linalg.norm(p - q) for p, q in itertools.combinations(
                numpy_positions(forces, offsets), 2)]  # fmt: skip
            assert min(distances) == pytest.approx(1.45, abs=BIND_TOL)
        if family == "tension":
            assert magnitudes.min() == pytest.approx(0.6, abs=BIND_TOL)
        if family == "force":
            assert magnitudes.max() == pytest.approx(1.85, abs=BIND_TOL)
        if family == "cone":  # inside the polygon, so inside the 15-degree cone
            assert _angle_deg(forces).max() == pytest.approx(15.0, abs=1e-3)


def _plane_height(x: np.ndarray, y: np.ndarray, slope: tuple[float, float]) -> np.ndarray:
    return slope[0] * x + slope[1] * y


ROTATED = Rotation.from_euler("xyz", [8.0, -5.0, 30.0], degrees=True).as_matrix()


def test_clearance_rows_equal_the_world_positions_over_a_plane(
    geometry: AllocationGeometry,
) -> None:
    """Rotated, displaced load; cable offsets; a tilted plane h = a x + b y: each row equals
    margin - (p_z - h(p_x, p_y)) at p = x_L + R (rho + (l + |F|/K) F/|F| - o), written out."""
    slope = (0.3, -0.2)
    load_position = np.array([1.5, -0.7, 2.0])
    rng = np.random.default_rng(3)
    forces = np.array([0.0, 0.0, 1.3]) + rng.normal(0.0, 0.4, (3, 3))
    offsets = rng.normal(0.0, 0.05, (3, 3))
    rows = ClearanceRows(AnalyticTerrain(slope=slope), load_position, ROTATED, 1.1, 0.01, 3)
    values, jac = np.zeros(3), np.zeros((3, 9))
    rows.evaluate(forces.ravel(), offsets, geometry, values, jac)
    world = load_position + numpy_positions(forces, offsets) @ ROTATED.T
    expected = 1.1 - (world[:, 2] - _plane_height(world[:, 0], world[:, 1], slope))
    np.testing.assert_allclose(values, expected, rtol=0, atol=1e-12)


def test_clearance_binds_on_a_rotated_load_and_is_met_in_the_world(
    geometry: AllocationGeometry,
) -> None:
    """Yawed, tilted load over a cross slope with a margin above what the free allocation gives
    its lowest quadrotor: the allocation lifts it to exactly the margin (numpy world positions),
    meets every other row and reproduces the body-frame wrench."""
    slope = (0.0, 0.5)
    load_position = np.array([0.0, 0.0, 0.0])
    offsets = np.zeros((3, 3))
    wrench = np.concatenate([ROTATED.T @ WEIGHT[:3], np.zeros(3)])  # weight in the body frame

    def clearances(forces: np.ndarray) -> np.ndarray:
        world = load_position + numpy_positions(forces, offsets) @ ROTATED.T
        return world[:, 2] - _plane_height(world[:, 0], world[:, 1], slope)

    free = NullspaceQpAllocator()
    free.reset(geometry)
    free_clearance = clearances(free.allocate(wrench, offsets).forces_body_N)
    margin = float(free_clearance.min()) + 0.1
    bound = AllocationGeometry(RHO, LENGTH, STIFFNESS, extra_rows=3)
    allocator = NullspaceQpAllocator()
    allocator.reset(bound)
    rows = ClearanceRows(AnalyticTerrain(slope=slope), load_position, ROTATED, margin, 0.01, 3)
    result = allocator.allocate(wrench, offsets, rows)
    assert not result.failed, result.status
    forces = result.forces_body_N
    assert clearances(forces).min() == pytest.approx(margin, abs=BIND_TOL)
    assert result.extra_active >= 1
    _check_allocation(forces, wrench, numpy_rows(forces, offsets))


@pytest.fixture(scope="module")
def plant(compose: Any) -> PlantParams:
    from slcli.config.build import assemble

    return assemble(compose("scenario=hover")).plant


@pytest.mark.parametrize("which", ["force", "moment"])
def test_disturbance_sets_the_initial_acceleration_of_a_rotated_load(
    plant: PlantParams, which: str
) -> None:
    """A load at rest, rotated, on slack cables (each quadrotor at its attachment point) under the
    eq. 38 step at full strength: a = F/m - g e_z and, with omega = 0, I omega_dot = R^T M (the
    moment is given in the world frame). Tolerance: rounding of values of order 10."""
    force, moment = np.array([0.3, 2.0, -1.0]), np.array([0.02, -0.015, 0.01])
    step = FilteredStep(
        start_time_s=0.0,
        force_N=tuple(force) if which == "force" else (0.0, 0.0, 0.0),
        moment_Nm=tuple(moment) if which == "moment" else (0.0, 0.0, 0.0),
    )
    disturbance = step.sample(np.array([50.0]))[0]  # H_f's step response has settled to 1
    parts = [force, np.zeros(3)] if which == "force" else [np.zeros(3), moment]
    np.testing.assert_allclose(disturbance, np.concatenate(parts), atol=1e-12)
    n = plant.n_quadrotors
    x = np.zeros(state_size(n))
    x[POS : POS + 3] = (0.5, -1.0, 3.0)
    q_xyzw = Rotation.from_matrix(ROTATED).as_quat()
    x[QUAT : QUAT + 4] = (q_xyzw[3], *q_xyzw[:3])
    for i in range(n):
        base = LOAD_SIZE + QUAD_SIZE * i
        x[base + POS : base + POS + 3] = x[POS : POS + 3] + ROTATED @ plant.load_attachment_m[i]
        x[base + QUAT] = 1.0
    dx = np.zeros_like(x)
    system_rhs(x, plant, np.zeros((n, 4)), disturbance, np.zeros(3), no_faults(n), dx)  # still air
    expected_accel = disturbance[:3] / plant.load_mass_kg - np.array([0, 0, plant.gravity_mps2])
    np.testing.assert_allclose(dx[VEL : VEL + 3], expected_accel, rtol=0, atol=1e-12)
    expected_alpha = (ROTATED.T @ disturbance[3:]) / plant.load_inertia_kgm2
    np.testing.assert_allclose(dx[OMEGA : OMEGA + 3], expected_alpha, rtol=1e-12, atol=1e-12)
    if which == "moment":
        assert np.abs(expected_alpha).max() > 1.0  # a moment large enough to be seen


def test_position_integral_is_clipped_at_its_anti_windup_limit() -> None:
    """Eq. 16's K_pI int e_p with |int e_p| <= 40 m s per axis: a 1-m error held for 10 s gives
    0.075 x 10 = 0.75 N, held for 100 s the clipped 0.075 x 40 = 3 N (not 7.5 N); the other sign
    alike. No feedback gain or drag, so only the integral and the weight remain (by hand)."""
    from slcli.control.lqr import lqr_wrench

    for sign in (1.0, -1.0):
        integral, error = np.zeros(3), np.zeros(12)
        error[0] = sign
        forces = []
        for _ in range(100):
            wrench = lqr_wrench(
                np.zeros((6, 12)), integral, 0, 0.075, 40.0, 1.0, 0.4, np.zeros(3), 9.81,
                error, np.zeros(3), np.zeros(3), True,
            )  # fmt: skip
            forces.append(wrench[0])
        assert forces[9] == pytest.approx(sign * 0.75, abs=1e-12)
        assert forces[-1] == pytest.approx(sign * 3.0, abs=1e-12)
        assert integral[0] == sign * 40.0
        assert wrench[2] == pytest.approx(0.4 * 9.81, abs=1e-12)


def test_gain_cache_tells_designs_apart(
    plant: PlantParams, tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two designs that differ only in R read back their own gains from a warm cache, each equal
    to python-control's for that design (not the first one cached)."""
    import control

    from slcli.control.gain_cache import lqr_gain
    from slcli.control.lqr import simplified_model

    monkeypatch.setenv("SLCLI_CACHE_DIR", str(tmp_path))
    a, b = simplified_model(plant)
    q = np.diag([100.0] * 3 + [400.0] * 3 + [4.0] * 6)
    designs = [np.diag([400.0] * 3 + [625.0] * 3), np.diag([100.0] * 3 + [625.0] * 3)]
    for r in designs:
        lqr_gain(a, b, q, r)  # computed and cached
    for r in designs:  # read back
        np.testing.assert_allclose(lqr_gain(a, b, q, r), control.lqr(a, b, q, r)[0], atol=1e-9)


@pytest.mark.parametrize("poison", ["nan", "shape"])
def test_gain_cache_replaces_an_unusable_entry(
    plant: PlantParams, tmp_path: Any, monkeypatch: pytest.MonkeyPatch, poison: str
) -> None:
    """A cached gain with a NaN (or of the wrong shape) is never used: the design is recomputed
    (python-control's gain) and the entry replaced by a finite one."""
    import control

    from slcli.control.gain_cache import lqr_gain
    from slcli.control.lqr import simplified_model

    monkeypatch.setenv("SLCLI_CACHE_DIR", str(tmp_path))
    a, b = simplified_model(plant)
    q, r = np.diag([100.0] * 3 + [400.0] * 3 + [4.0] * 6), np.diag([400.0] * 3 + [625.0] * 3)
    expected = control.lqr(a, b, q, r)[0]
    lqr_gain(a, b, q, r)
    (entry,) = tmp_path.rglob("*.npy")
    bad = np.full((6, 12), np.nan) if poison == "nan" else np.zeros((6, 11))
    np.save(entry, bad)
    np.testing.assert_allclose(lqr_gain(a, b, q, r), expected, atol=1e-9)
    np.testing.assert_allclose(np.load(entry), expected, atol=1e-9)


def test_rotor_speed_commands_saturate_at_the_maximum(plant: PlantParams) -> None:
    """Eq. 4 inverted and clipped to [0, w_max]: four times the rotor set's maximum thrust asks
    w^2 = 4 w_max^2 of each rotor and gets w_max; a negative thrust gets 0 (by hand)."""
    from slcli.model.quadrotor import rotor_speed_command

    w_max = plant.rotor_speed_max_radps
    out = np.zeros((1, 4))
    max_thrust = 4 * float(plant.mixer[3, 0]) * w_max**2  # T = k sum w^2 (eq. 4's last row)
    rotor_speed_command(plant.mixer_inverse, (0.0, 0.0, 0.0), 4 * max_thrust, w_max, 0, out)
    np.testing.assert_allclose(out[0], w_max, rtol=1e-12)
    rotor_speed_command(plant.mixer_inverse, (0.0, 0.0, 0.0), -1.0, w_max, 0, out)
    np.testing.assert_allclose(out[0], 0.0, atol=0.0)
