"""The log has exactly the samples it should, for any valid (duration, dt, T_opt, log rate, scene
rate): one per tick of the log clock (on the physics step nearest to it), plus the final state.

The cases that matter: a log rate that does not divide the physics rate (one row too many would
write past the compiled log buffer: heap corruption, rc 134), and 700 Hz logged at 700 Hz, not
silently at 1000 Hz.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from slcli.config.build import assemble
from slcli.outputs.mcap.scene import scene_sample_indices
from slcli.sim.loop import log_sample_steps, simulate


@st.composite
def timing(draw: st.DrawFn) -> dict[str, float]:
    dt = draw(st.sampled_from([0.0005, 0.001, 0.002]))
    period = dt * draw(st.integers(1, 60))
    duration = draw(st.floats(period, 0.6))
    rate = draw(st.floats(1.0, 1.0 / dt))
    scene = draw(st.floats(0.5, rate))
    return {"dt": dt, "period": period, "duration": duration, "rate": rate, "scene": scene}


@settings(max_examples=25, deadline=None)
@given(case=timing())
def test_log_holds_one_sample_per_tick_and_the_end(compose: Any, case: dict[str, float]) -> None:
    dt, rate = case["dt"], case["rate"]
    cfg = compose(
        "scenario=hover", "allocation=least_norm", f"sim.dt_s={dt!r}",
        f"sim.allocation_period_s={case['period']!r}", f"scenario.duration_s={case['duration']!r}",
        f"logging.rate_hz={rate!r}", f"logging.scene_rate_hz={case['scene']!r}",
    )  # fmt: skip
    outcome = simulate(assemble(cfg))
    assert outcome.status == "ok", outcome.status_reason
    n_steps = round(case["duration"] / dt)
    end_s = n_steps * dt
    assert outcome.sim_time_s == end_s
    t = outcome.log.t_s
    ticks = np.arange(math.floor(end_s * rate + 1e-9) + 1) / rate  # the log clock, 0 included
    end_is_tick = abs(ticks[-1] - end_s) <= dt / 2
    assert t.size == ticks.size + (0 if end_is_tick else 1)
    on_ticks = t if end_is_tick else t[:-1]
    assert np.all(np.abs(on_ticks - ticks) <= dt / 2 + 1e-12)  # nearest step to each tick
    assert np.allclose(t / dt, np.round(t / dt), atol=1e-6)  # every sample is a physics step
    assert np.all(np.diff(t) > 0) and t[-1] == end_s
    assert outcome.log.load_position_m.shape[0] == t.size
    assert np.all(np.isfinite(outcome.log.load_position_m))
    # every row was written (the buffers start as zeros; a written row has unit quaternions)
    assert np.allclose(np.linalg.norm(outcome.log.load_quaternion_wxyz, axis=1), 1.0)
    assert np.allclose(np.linalg.norm(outcome.log.quad_quaternion_wxyz, axis=2), 1.0)
    steps_per_period = round(case["period"] / dt)
    assert outcome.log.alloc_t_s.size == -(-n_steps // steps_per_period)

    frames = scene_sample_indices(t, case["scene"])
    scene_ticks = np.arange(math.floor(t[-1] * case["scene"] + 1e-9) + 1) / case["scene"]
    assert frames.size <= scene_ticks.size
    assert np.all(np.diff(frames) > 0)
    nearest = np.abs(t[frames][:, None] - scene_ticks[None, :]).min(axis=1)
    assert np.all(nearest <= 0.5 / rate + dt / 2 + 1e-12)


def test_divisor_rates_keep_an_exact_stride() -> None:
    assert log_sample_steps(1000, 0.001, 100.0).tolist() == list(range(0, 1001, 10))
    assert log_sample_steps(1000, 0.001, 60.0)[:5].tolist() == [0, 17, 33, 50, 67]
    assert log_sample_steps(1005, 0.001, 100.0)[-2:].tolist() == [1000, 1005]  # the end added
