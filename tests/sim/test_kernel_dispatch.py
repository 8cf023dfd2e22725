"""The loop calls the kernel's machine code directly (slcli.sim.kernel.compiled_overload): the
machine code does not check its arguments, so every period must pass the types it was bound to."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from numba import njit

import slcli.sim.loop as loop
from slcli.config.build import assemble
from slcli.config.compose import compose_config
from slcli.sim.kernel import compiled_overload


@njit(cache=False)
def _scaled_sum(values: np.ndarray, factor: float) -> float:
    return float(values.sum()) * factor


def test_the_overload_of_exactly_these_types_is_called_without_dispatch() -> None:
    values = np.arange(4.0)
    assert _scaled_sum(values, 2.0) == 12.0
    direct = compiled_overload(_scaled_sum, (values, 2.0))
    assert direct is not _scaled_sum
    assert direct(values, 3.0) == 18.0


def test_without_an_overload_of_these_types_the_dispatcher_is_kept() -> None:
    _scaled_sum(np.arange(4.0), 2.0)
    assert compiled_overload(_scaled_sum, (np.arange(4, dtype=np.int32), 2.0)) is _scaled_sum

    def plain(values: np.ndarray) -> float:  # no numba (as with NUMBA_DISABLE_JIT)
        return float(values.sum())

    assert compiled_overload(plain, (np.arange(4.0),)) is plain

    @functools.wraps(_scaled_sum)  # a timing wrapper: it copies the dispatcher's attributes
    def wrapper(*args: Any) -> Any:
        return _scaled_sum(*args)

    assert compiled_overload(wrapper, (np.arange(4.0), 2.0)) is wrapper


def _type_checked(
    dispatcher: Any, args: tuple[Any, ...], calls: list[tuple[Any, ...]]
) -> Callable[..., Any]:
    """A stand-in for the bound machine code that checks each call's types against the
    warm-up call's, records the call in ``calls``, then runs the dispatcher."""
    bound = tuple(dispatcher.typeof_pyval(value) for value in args)

    def checked(*values: Any) -> Any:
        now = tuple(dispatcher.typeof_pyval(value) for value in values)
        changed = [(k, b, n) for k, (b, n) in enumerate(zip(bound, now, strict=True)) if b != n]
        assert not changed, f"argument (index, bound type, passed type): {changed}"
        calls.append(now)
        return dispatcher(*values)

    return checked


@pytest.mark.parametrize(
    "overrides",
    [
        ["scenario=nominal", "scenario.duration_s=2"],
        # faults: the team shrinks (the forces are built from a subset of cables), a cut-loose
        # vehicle holds its position (the kernel overwrites its row of the held forces)
        ["scenario=quad_failure", "scenario.duration_s=3", "fault.time_s=1"],
        ["scenario=quad_failure", "scenario.duration_s=3", "fault=cable_break", "fault.time_s=1"],
        ["scenario=terrain_following", "scenario.duration_s=2"],
        [
            "scenario=nominal",
            "scenario.duration_s=2",
            "wind=dryden",
            "wind.intensity=light",
            "wind.mean_mps=[0,0,0]",
        ],
    ],
    ids=["nominal", "quad_loss", "cable_break", "terrain", "wind"],
)
def test_every_period_passes_the_types_the_machine_code_was_bound_to(
    overrides: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    bindings: list[tuple[Any, ...]] = []
    calls: list[tuple[Any, ...]] = []

    def bind(dispatcher: Any, args: tuple[Any, ...]) -> Callable[..., Any]:
        bindings.append(args)
        return _type_checked(dispatcher, args, calls)

    monkeypatch.setattr(loop, "compiled_overload", bind)
    outcome = loop.simulate(assemble(compose_config([*overrides, "sim.progress=false"])))
    assert outcome.status == "ok", outcome.status_reason
    assert len(bindings) == 1 and len(calls) >= 40


def test_a_run_through_the_machine_code_equals_one_through_the_dispatcher(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def run() -> loop.Outcome:
        overrides = ["scenario=quad_failure", "scenario.duration_s=3", "fault=cable_break",
                     "fault.time_s=1", "sim.progress=false"]  # fmt: skip
        return loop.simulate(assemble(compose_config(overrides)))

    direct = run()
    monkeypatch.setattr(loop, "compiled_overload", lambda dispatcher, args: dispatcher)
    dispatched = run()
    for name in ("load_position_m", "quad_position_m", "cable_tension_N", "allocated_force_N"):
        np.testing.assert_array_equal(getattr(direct.log, name), getattr(dispatched.log, name))
