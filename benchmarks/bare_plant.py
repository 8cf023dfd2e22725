"""Bare plant + per-step geometric control: 60 s of the 3-quadrotor team at dt = 1 ms in one
compiled call (the allocation held at its hover value). Prints the median of 5 warm runs.

    python benchmarks/bare_plant.py [duration_s]
"""

from __future__ import annotations

import json
import statistics
import sys
import time

import numpy as np

from slcli.app.hydra_app import compose_config
from slcli.config.build import assemble
from slcli.control.allocation import AllocationGeometry
from slcli.control.interfaces import ReferencePreview
from slcli.model.faults import no_faults
from slcli.model.state import POS, QUAT, state_size
from slcli.sim.kernel import KernelInputs, LogBuffers, Scratch, advance
from slcli.sim.period import control_period
from slcli.sim.trim import hover_trim

LOG_EVERY_STEPS = 10  # the default 100 Hz log at dt = 1 ms


def main(duration_s: float = 60.0, dt_s: float = 0.001, repeat: int = 5) -> dict[str, float]:
    system = assemble(compose_config(["scenario=hover", "sim.progress=false"]))
    p, s = system.plant, system.settings
    system.load_controller.reset(p)
    system.allocator.reset(
        AllocationGeometry(p.load_attachment_m, p.cable_length_m, p.cable_stiffness_Npm)
    )
    gains = system.quad_controller.gains()
    x = np.zeros(state_size(p.n_quadrotors))
    x[POS + 2], x[QUAT] = 1.0, 1.0  # the load 1 m up, level
    preview = ReferencePreview(system.trajectory.sample(np.zeros(1)), 0, 1)
    _, _, _, forces = control_period(system, x, preview, 0.0)
    n, n_steps = p.n_quadrotors, round(duration_s / dt_s)
    zeros3 = np.zeros((n_steps, 3))
    disturbance = np.zeros((n_steps, 6))
    times = []
    for _ in range(repeat + 1):
        x0, integral = hover_trim(p, gains, system.initial_position_m,
                                  system.initial_quaternion_wxyz, forces)  # fmt: skip
        log_steps = np.arange(0, n_steps + 1, LOG_EVERY_STEPS)
        n_log = log_steps.size
        log = LogBuffers(np.zeros((n_log, x0.size)), np.zeros((n_log, n, 5)),
                         np.zeros((n_log, n)), np.zeros((n_log, 3)))  # fmt: skip
        inputs = KernelInputs(
            x=x0, p=p, model=p, gains=gains, limits=s.limits, allocated_force=forces,
            attitude_integral=integral, desired_velocity=zeros3, desired_acceleration=zeros3,
            disturbance=disturbance, wind=zeros3, dt_s=dt_s, first_step=0, log_steps=log_steps,
            log_row=0, log=log, scratch=Scratch(np.zeros((6, x0.size)), np.zeros((n, 4))),
            faults=no_faults(n),
        )  # fmt: skip
        start = time.perf_counter()
        advance(*inputs)
        times.append(time.perf_counter() - start)
    wall = statistics.median(times[1:])
    return {"sim_time_s": duration_s, "wall_time_s": wall, "us_per_step": wall / n_steps * 1e6}


if __name__ == "__main__":
    print(json.dumps(main(*(float(a) for a in sys.argv[1:2]))))
