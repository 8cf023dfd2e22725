"""Solve time per period of the two MPCs at N = 40 (2 s at T_opt = 0.05 s), warm and cold.

The load flies the §5.1 maneuver (``scenario=nominal``'s reference, from 0.5 m off it) on the
MPC's own discretised model, driven by the MPC's wrench (the cable-force MPC: by G F_0), so
every period meets a new state and a new preview, as in a run. Timed per call of ``wrench`` /
``forces`` (preview conversion included); ``cold`` forgets the last active set and PIQP's
set-up problem before every solve (the guess is then no active row; a QP it does not solve
goes to PIQP set up anew). Also
the condensed alternative of the wrench MPC (inputs only, dense Hessian, PIQP's dense solver,
box bounds) on the same periods, the reason the MPCs are sparse. Prints one JSON object of
medians of the CPU time per period in microseconds.

    python benchmarks/mpc_solve.py [periods]
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np
import piqp

from slcli.app.hydra_app import compose_config
from slcli.config.build import assemble
from slcli.control.allocation import AllocationGeometry
from slcli.control.lqr import LoadState
from slcli.control.mpc import STATES, LoadMpcBase, ModelPreview, MpcLoadController, frame_matrix
from slcli.control.mpc_forces import MpcForceController
from slcli.model.params import PlantParams
from slcli.model.rotation import matrix_to_quaternion
from slcli.scenario.trajectory import Reference, ReferencePoint

START_OFFSET_M = np.array([0.5, -0.3, 0.0])


def _load_state(x: np.ndarray, rotation: np.ndarray) -> LoadState:
    return LoadState(x[0:3].copy(), x[6:9].copy(), matrix_to_quaternion(rotation), x[9:12].copy(),
                     rotation)  # fmt: skip


def fly(
    controller: LoadMpcBase,
    command: Callable[[LoadState, list[ReferencePoint]], np.ndarray],
    reference: Reference,
    periods: int,
    cold: bool,
    gravity_mps2: float = 9.81,
) -> list[float]:
    """Per-period CPU times [us] of ``command`` along the reference (the process's CPU clock:
    on a shared machine the wall clock also counts other processes' turns); the load follows the
    MPC's discrete model (attitude kept at the reference's, rates integrated)."""
    x = np.zeros(STATES)
    x[0:3] = reference.position_m[0] + START_OFFSET_M
    times = []
    model = controller.model
    for period in range(periods):
        preview = [reference.at(min(period + k, len(reference.t_s) - 1))
                   for k in range(controller.horizon_steps + 1)]  # fmt: skip
        rotation = reference.rotation[period]
        if cold:
            controller.restart_solver()
        start = time.process_time()
        wrench = command(_load_state(x, rotation), preview)
        times.append((time.process_time() - start) * 1e6)
        x = (
            model.a @ x
            + model.b @ wrench
            + model.e @ np.array([gravity_mps2, *preview[0].position_m])
        )
        x[3:6] = 0.0  # attitude re-expressed about the reference's at the next period
    return times


class CondensedBox:
    """The wrench MPC condensed onto its inputs (dense PIQP), box bounds, level load."""

    def __init__(self, mpc: MpcLoadController):
        m, n = mpc.model, mpc.horizon_steps
        self.mpc = mpc
        self.phi = np.vstack([np.linalg.matrix_power(m.a, k + 1) for k in range(n)])
        gamma = np.zeros((n * STATES, n * 6))
        affine = np.zeros((n * STATES, n * STATES))
        for row in range(n):
            for col in range(row + 1):
                power = np.linalg.matrix_power(m.a, row - col)
                gamma[row * STATES : (row + 1) * STATES, col * 6 : (col + 1) * 6] = power @ m.b
                affine[row * STATES : (row + 1) * STATES, col * STATES : (col + 1) * STATES] = power
        self.gamma, self.affine = gamma, affine
        weights = np.zeros((n * STATES, n * STATES))
        for k, hessian in enumerate(mpc._state_hessians):
            weights[k * STATES : (k + 1) * STATES, k * STATES : (k + 1) * STATES] = hessian
        self.weights = weights
        r_bar = np.kron(np.eye(n), 2.0 * mpc._r)
        self.hessian = np.asfortranarray(gamma.T @ weights @ gamma + r_bar)
        self.lower, self.upper = np.tile(mpc.lower, n), np.tile(mpc.upper, n)
        self.solver: piqp.DenseSolver | None = None

    def wrench(self, state: LoadState, preview: list[ReferencePoint]) -> np.ndarray:
        p: ModelPreview = self.mpc.model_preview(state, preview)
        free = self.phi @ p.initial_state + self.affine @ p.offsets.ravel()
        target = p.reference_states[1:].ravel()
        linear = (
            self.gamma.T @ self.weights @ (free - target)
            - 2.0 * np.kron(np.eye(self.mpc.horizon_steps), self.mpc._r) @ p.feedforward.ravel()
        )
        if self.solver is None:
            self.solver = piqp.DenseSolver()
            self.solver.settings.verbose = False
            self.solver.setup(self.hessian, linear, None, None, None, None, None, self.lower,
                              self.upper)  # fmt: skip
        else:
            self.solver.update(c=linear)
        self.solver.solve()
        return frame_matrix(state.rotation) @ np.array(self.solver.result.x[:6])


def main(periods: int = 120) -> dict[str, float]:
    system = assemble(compose_config(["scenario=nominal", "sim.progress=false"]))
    plant: PlantParams = system.plant
    mpc_step = MpcLoadController().step_s
    reference = system.trajectory.sample(np.arange(0.0, 40.0, mpc_step))
    out: dict[str, float] = {"horizon_steps": float(MpcLoadController().horizon_steps)}
    for bounds in ("box", "polytope", "none"):
        for cold in (False, True):
            mpc = MpcLoadController(wrench_bounds=bounds)
            mpc.reset(plant)
            times = fly(mpc, lambda s, p, c=mpc: c.wrench(s, p, mpc_step), reference, periods, cold)
            out[f"mpc_{bounds}_{'cold' if cold else 'warm'}_median_us"] = statistics.median(
                times[1:]
            )
    boxed = MpcLoadController(wrench_bounds="box")
    boxed.reset(plant)
    condensed = CondensedBox(boxed)
    times = fly(boxed, condensed.wrench, reference, periods, cold=False)
    out["mpc_box_condensed_dense_median_us"] = statistics.median(times[1:])
    for cold in (False, True):
        forces_mpc = MpcForceController()
        forces_mpc.reset_model(plant)
        forces_mpc.reset(
            AllocationGeometry(
                plant.load_attachment_m, plant.cable_length_m, plant.cable_stiffness_Npm
            )
        )

        def forces(
            state: LoadState, preview: list[ReferencePoint], c: MpcForceController = forces_mpc
        ) -> np.ndarray:
            result = c.plan(state, preview, mpc_step)
            return frame_matrix(state.rotation) @ c.geometry.g @ (result.forces_body_N.ravel())

        times = fly(forces_mpc, forces, reference, periods, cold)
        out[f"mpc_forces_{'cold' if cold else 'warm'}_median_us"] = statistics.median(times[1:])
    return out


if __name__ == "__main__":
    print(json.dumps(main(*(int(a) for a in sys.argv[1:])), indent=1))
