"""The allocation's QP on a guessed active set (slcli.control.dense_active_set): with the QP's
true binding rows it gives the QP's solution (closed form, and PIQP's to its tolerance); with a
wrong guess it says no, so the caller asks PIQP. The allocator solves the same QPs with either
solver: runs with ``allocation.solver=active_set`` and ``piqp`` agree."""

from __future__ import annotations

import numpy as np
import piqp
import pytest

from slcli.config.build import assemble
from slcli.config.compose import compose_config
from slcli.control.allocation import DenseQp
from slcli.control.dense_active_set import equality_qp_point
from slcli.sim.loop import simulate

NONE3 = np.zeros(3, dtype=bool)


def _point(
    q: np.ndarray, g: np.ndarray, h: np.ndarray, held: list[bool], bound: float = 10.0
) -> tuple[bool, np.ndarray]:
    x = np.zeros(q.size)
    lower, upper = np.full(q.size, -bound), np.full(q.size, bound)
    ok = equality_qp_point(
        np.eye(q.size) / 2.0, q, np.asfortranarray(g), h, lower, upper, np.array(held),
        np.zeros(q.size, dtype=bool), np.zeros(q.size, dtype=bool), x,
    )  # fmt: skip
    return ok, x


def test_the_binding_row_gives_the_projection_onto_its_half_space() -> None:
    """min |x - a|^2 (P = 2 I, q = -2 a) s.t. x_1 + x_2 + x_3 <= 1, a = (1, 1, 1): the point is
    a's projection onto the plane, (1/3, 1/3, 1/3), with multiplier 4/3 > 0."""
    a = np.ones(3)
    g, h = np.ones((1, 3)), np.array([1.0])
    ok, x = _point(-2.0 * a, g, h, [True])
    assert ok
    np.testing.assert_allclose(x, np.full(3, 1.0 / 3.0), atol=1e-15)


def test_a_wrong_guess_is_refused_both_ways() -> None:
    a = np.ones(3)
    g, h = np.ones((1, 3)), np.array([1.0])
    dropped, x = _point(-2.0 * a, g, h, [False])  # the unconstrained optimum breaks the row
    assert not dropped and np.allclose(x, a)
    # the row held where it does not bind: a negative multiplier (the optimum is inside)
    inside, _ = _point(-2.0 * a, g, np.array([5.0]), [True])
    assert not inside
    twice, _ = _point(-2.0 * a, np.vstack([g, g]), np.array([1.0, 1.0]), [True, True])
    assert not twice  # the same row held twice: dependent rows, PIQP decides


def test_a_held_bound_is_an_equality_with_a_non_negative_multiplier() -> None:
    """min |x - (3, 0, 0)|^2 within the box |x_i| <= 1: x = (1, 0, 0), the upper bound of x_1
    binds; held as a lower bound instead, it is refused."""
    q = -2.0 * np.array([3.0, 0.0, 0.0])
    lower, upper, x = -np.ones(3), np.ones(3), np.zeros(3)
    at_upper = np.array([True, False, False])
    empty_g = np.zeros((0, 3), order="F")
    inverse = np.eye(3) / 2.0
    args = (inverse, q, empty_g, np.zeros(0), lower, upper, np.zeros(0, dtype=bool))
    assert equality_qp_point(*args, NONE3, at_upper, x)
    np.testing.assert_allclose(x, [1.0, 0.0, 0.0], atol=1e-15)
    assert not equality_qp_point(*args, at_upper, NONE3, x)


def _tight_piqp(
    hessian: np.ndarray, q: np.ndarray, g: np.ndarray, h: np.ndarray, bound: np.ndarray
) -> np.ndarray:
    """The QP by PIQP at 1e-12 instead of its default 1e-8: the reference point."""
    solver = piqp.DenseSolver()
    solver.settings.verbose = False
    solver.settings.eps_abs = solver.settings.eps_rel = 1e-12
    solver.settings.max_iter = 500
    solver.setup(hessian, q, None, None, g, None, h, -bound, bound)
    assert solver.solve() == piqp.PIQP_SOLVED
    return np.array(solver.result.x)


def test_piqp_s_binding_rows_give_the_qp_s_solution() -> None:
    """300 random strictly convex QPs of the allocation's size (3 unknowns, 12 rows, a box),
    each solved twice by the DenseQp that guesses: the second solve, from the rows PIQP found
    binding, is the QP's solution (PIQP at 1e-12, to 1e-6) without an interior-point step, where
    PIQP at its default tolerance can be 1e-5 away (seen near a degenerate row); a guess PIQP's
    loose complementarity got wrong goes back to PIQP (rare)."""
    guessed = 0
    for seed in range(300):
        rng = np.random.default_rng(seed)
        root = rng.normal(size=(3, 3))
        hessian = root @ root.T + 0.5 * np.eye(3)
        q = rng.normal(size=3) * 3.0
        g = np.asfortranarray(rng.normal(size=(12, 3)))
        h = np.abs(rng.normal(size=12)) + 0.1  # x = 0 is feasible
        bound = np.full(3, 1.0)
        guessing = DenseQp(hessian, -bound, bound, 100, guess_active_set=True)
        first, first_iterations = guessing.solve(q, g, h)
        assert first is not None and first_iterations > 0  # nothing to guess from yet: PIQP
        again, again_iterations = guessing.solve(q, g, h)
        assert again is not None
        exact = _tight_piqp(hessian, q, g, h, bound)
        np.testing.assert_allclose(again, exact, atol=1e-6 if again_iterations == 0 else 1e-4)
        guessed += again_iterations == 0
    assert guessed >= 285, guessed


def test_a_changed_qp_falls_back_to_piqp_and_still_solves_it() -> None:
    """The guess of one QP, tried on a QP where another row binds: refused, PIQP solves it."""
    bound = np.full(3, 5.0)
    guessing = DenseQp(2.0 * np.eye(3), -bound, bound, 100, guess_active_set=True)
    g = np.asfortranarray(np.vstack([np.eye(3), -np.eye(3)]))
    toward_plus = -2.0 * np.array([2.0, 0.0, 0.0])  # to (2, 0, 0) with x_1 <= 1: row 0 binds
    x, _ = guessing.solve(toward_plus, g, np.ones(6))
    assert x is not None
    np.testing.assert_allclose(x, [1.0, 0.0, 0.0], atol=1e-6)
    x, iterations = guessing.solve(-toward_plus, g, np.ones(6))  # to (-2, 0, 0): row 3 binds
    assert x is not None and iterations > 0
    np.testing.assert_allclose(x, [-1.0, 0.0, 0.0], atol=1e-6)


def _run(scenario: str, solver: str, duration_s: float) -> tuple[str, np.ndarray, np.ndarray]:
    cfg = compose_config(
        [f"scenario={scenario}", f"scenario.duration_s={duration_s}", f"allocation.solver={solver}",
         "sim.progress=false", "logging.mcap=false", "logging.figures=false",
         "logging.table=false"],
    )  # fmt: skip
    outcome = simulate(assemble(cfg))
    return outcome.status, outcome.log.allocated_force_N, outcome.log.qp_iterations


@pytest.mark.parametrize(
    ("scenario", "duration_s"), [("nominal", 25.0), ("constant_velocity_disturbance", 40.0)]
)
def test_the_allocation_gives_the_same_forces_with_either_solver(
    scenario: str, duration_s: float
) -> None:
    """§5.1 through its maneuver, §5.3 into its step (where the binding rows change: both
    solvers are used): the same statuses, the allocated forces within PIQP's tolerance's
    effect (1e-5 N), and most periods solved without PIQP."""
    status, forces, _ = _run(scenario, "piqp", duration_s)
    guessed_status, guessed, iterations = _run(scenario, "active_set", duration_s)
    assert guessed_status == status == "ok"
    assert float(np.abs(guessed - forces).max()) < 1e-5
    assert float(np.mean(iterations == 0)) > 0.5
    if scenario == "constant_velocity_disturbance":
        assert (iterations[1:] > 0).sum() > 10  # misses after the first solve: PIQP's steps
