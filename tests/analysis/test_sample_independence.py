"""A study runs its samples one after another on the same plugin objects: each sample must
be what it is alone (``study.only=i`` reruns it so), whatever ran before it in the process."""

from __future__ import annotations

import pytest

from slcli.analysis.study import sample_system
from slcli.app.study import build_study
from slcli.config.build import assemble
from slcli.sim.loop import simulate

DESIGNS = [
    [],
    ["+experiment=wind_robust"],
    ["load_controller=mpc"],
    ["allocation=mpc_forces"],
]


@pytest.mark.parametrize("design", DESIGNS, ids=lambda d: d[0] if d else "default")
def test_a_sample_after_another_is_the_sample_alone(compose, design: list[str]) -> None:
    cfg = compose(
        "+study=monte_carlo_nominal", "study.samples=2", "scenario.duration_s=1.5",
        "wind.onset_s=0", *design,
    )  # fmt: skip
    settings, uncertainty = build_study(cfg)
    base = assemble(cfg)
    first, _ = sample_system(base, uncertainty, settings.seed, 0)
    second, _ = sample_system(base, uncertainty, settings.seed, 1)
    alone = simulate(second).log
    simulate(first)
    after = simulate(second).log
    assert (after.allocated_force_N == alone.allocated_force_N).all()
    assert (after.load_position_m == alone.load_position_m).all()
