"""The first run's compile on two cores (issue 15).

With an empty numba cache the first call of :func:`~slcli.sim.kernel.advance` compiles it and
every compiled function it calls, one after another (~13 s here). :class:`CompileAhead` forks a
child as a run starts that compiles three of them, the RK4 step (eq. 1-11, inlined system_rhs),
the divergence check and the quadrotor controller (eq. 23-34), into the cache while the run
compiles the load controller and the allocation and then the other callees of ``advance``; when
the run reaches ``advance`` it loads the child's three from the cache instead of compiling them.

Nothing depends on the child: if it fails, or a signature here differs from the one ``advance``
uses, the run compiles that function itself as before (slower, same machine code).
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any

import numpy as np
from numba import typeof

from slcli.control.geometric import GeometricGains, geometric_control
from slcli.model.dynamics import rk4_step
from slcli.model.faults import no_faults
from slcli.model.params import PlantParams
from slcli.model.state import state_size
from slcli.processes import die_with_parent, kill_and_reap, second_core_available
from slcli.sim.kernel import (
    DivergenceLimits,
    KernelInputs,
    check_divergence,
    hold_forces,
    kernel_cached,
    land_free_falls,
    record_acceleration,
    record_sample,
)

#: How often the run, waiting for the child, checks whether it should stop.
POLL_S = 0.02


def _child_signatures(
    p: PlantParams, model: PlantParams, gains: GeometricGains, limits: DivergenceLimits
) -> list[tuple[Any, tuple[Any, ...]]]:
    """(function, argument types) as ``advance`` calls them, for the child's three functions
    (array types depend on dtype, rank and layout only, not on the values: a healthy team's
    fault flags, zero arrays of the run's kinds serve)."""
    n = p.n_quadrotors
    x = typeof(np.zeros(state_size(n)))
    row = typeof(np.zeros(3))  # a row of the disturbance or the wind table
    per_quadrotor = typeof(np.zeros((n, 3)))  # the held allocation, the attitude integrals
    rotor_command = typeof(np.zeros((n, 4)))
    vec3 = typeof((0.0, 0.0, 0.0))
    work = typeof(np.zeros((6, 1)))
    flags = typeof(no_faults(n))
    return [
        (rk4_step, (x, typeof(p), rotor_command, row, row, flags, typeof(0.0), work)),
        (check_divergence, (x, typeof(p), typeof(limits), flags)),
        (geometric_control, (x, typeof(model), typeof(gains), per_quadrotor, vec3, vec3,
                             per_quadrotor, typeof(0.0), rotor_command)),
    ]  # fmt: skip


#: The callees of ``advance`` that the run compiles itself while the child compiles its three
#: (in the order of :func:`_run_signatures`).
PARENT_SHARE = (hold_forces, record_sample, record_acceleration, land_free_falls)


def _run_signatures(inputs: KernelInputs) -> list[tuple[Any, tuple[Any, ...]]]:
    """(function, argument types) of :data:`PARENT_SHARE`, from the run's kernel inputs."""
    vec3 = typeof((0.0, 0.0, 0.0))
    step = typeof(0)
    xt, ft, log_t = typeof(inputs.x), typeof(inputs.faults), typeof(inputs.log)
    types = (
        (xt, typeof(inputs.model), typeof(inputs.gains), ft, vec3, vec3,
         typeof(inputs.allocated_force)),
        (xt, typeof(inputs.p), log_t, step, ft),
        (log_t, step, typeof(inputs.scratch)),
        (xt, ft),
    )  # fmt: skip
    return list(zip(PARENT_SHARE, types, strict=True))


class CompileAhead:
    """``with CompileAhead(p, model, gains, limits) as ahead:`` ... ``ahead.finish(...)``.

    On entry, when the kernel is not in numba's cache and a second core is available, forks
    the child that compiles the RK4 step, the divergence check and the quadrotor controller.
    :meth:`finish` compiles the other callees of ``advance`` in this process, then waits for
    the child; leaving the block (an error, or :meth:`finish` never called) stops a child still
    compiling.
    """

    def __init__(
        self, p: PlantParams, model: PlantParams, gains: GeometricGains, limits: DivergenceLimits
    ) -> None:
        self._pid: int | None = None
        if kernel_cached() or not second_core_available():
            return
        signatures = _child_signatures(p, model, gains, limits)
        parent = os.getpid()
        pid = os.fork()
        if pid == 0:  # the child: compile into the cache, then leave without any cleanup
            code = 1
            try:
                die_with_parent(parent)
                for signum in (signal.SIGINT, signal.SIGTERM):
                    signal.signal(signum, signal.SIG_DFL)  # a signal to the run's group ends it
                for function, types in signatures:
                    function.compile(types)
                code = 0
            finally:
                os._exit(code)
        self._pid = pid

    def __enter__(self) -> CompileAhead:
        return self

    def finish(self, should_stop: Callable[[], bool], inputs: KernelInputs) -> None:
        """Compile this process's share (:data:`PARENT_SHARE`) for the run's values, then wait
        for the child (or stop it, if ``should_stop``)."""
        if self._pid is None:
            return
        for function, types in _run_signatures(inputs):
            function.compile(types)
        while not should_stop():
            done, _ = os.waitpid(self._pid, os.WNOHANG)
            if done:
                self._pid = None
                return
            time.sleep(POLL_S)

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._pid is not None:
            kill_and_reap(self._pid)
            self._pid = None
