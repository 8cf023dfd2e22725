"""The plugin interfaces (slcli.control.interfaces) as the loop, the analysis and the builder
read them: the kernel's input record, declared capabilities, missing members in one line."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from omegaconf import DictConfig, OmegaConf, open_dict

from slcli.analysis.modes import limitations_of
from slcli.analysis.period_map import PeriodMap, steady_reference
from slcli.config.build import assemble
from slcli.control.interfaces import LoadState, ReferencePreview
from slcli.control.templates.load_controller_template import TemplateLoadController
from slcli.errors import ConfigError
from slcli.model.params import PlantParams
from slcli.scenario.trajectory import Move, PoseTrajectory
from slcli.sim.kernel import KernelInputs, advance
from slcli.sim.loop import simulate

TEMPLATE = "slcli.control.templates.load_controller_template.TemplateLoadController"


def _with_load_controller(cfg: DictConfig, target: str) -> DictConfig:
    """``cfg`` with the load controller built from ``target`` and its defaults."""
    with open_dict(cfg):
        cfg.load_controller = OmegaConf.create({"_target_": target})
    return cfg


def test_the_kernel_record_names_the_kernels_parameters_in_order() -> None:
    """``advance(*inputs)`` passes each field to the parameter of its name."""
    parameters = list(inspect.signature(advance.py_func).parameters)
    assert list(KernelInputs._fields) == parameters


def test_the_preview_holds_the_next_samples_one_period_apart() -> None:
    """Sample j of a preview from period k is the reference at (k + j) T_opt; outside the
    horizon is an error, not a silent wrap."""
    trajectory = PoseTrajectory(moves=[Move(duration_s=4.0, target=(4.0, 0, 1.0, 0, 0, 0))])
    times = np.arange(10) * 0.5
    preview = ReferencePreview(trajectory.sample(times), 2, 3)
    assert len(preview) == 3
    np.testing.assert_array_equal(preview.t_s, [1.0, 1.5, 2.0])
    np.testing.assert_array_equal(preview.at(2).position_m, preview.position_m[2])
    assert preview.position_m[0, 0] < preview.position_m[2, 0]  # moving along +x
    with pytest.raises(IndexError):
        preview.at(3)


def test_a_design_without_a_linear_gain_has_a_null_lqr_gain(
    compose: Callable[..., Any],
) -> None:
    cfg = _with_load_controller(compose("scenario=hover", "scenario.duration_s=1"), TEMPLATE)
    outcome = simulate(assemble(cfg))
    assert outcome.status == "ok" and outcome.lqr_gain is None
    lqr = simulate(assemble(compose("scenario=hover", "scenario.duration_s=1")))
    assert lqr.lqr_gain is not None and lqr.lqr_gain.shape == (6, 12)


@dataclass
class _NoWrench:
    """A load controller that forgot ``wrench``."""

    preview_steps: int = 1

    def reset(self, plant: PlantParams) -> None:
        pass


@dataclass
class _Stateless:
    """A load controller with no get_state/set_state: it runs, it cannot be analysed."""

    preview_steps: int = 1

    def reset(self, plant: PlantParams) -> None:
        self._inner = TemplateLoadController()
        self._inner.reset(plant)

    def wrench(self, state: LoadState, preview: ReferencePreview, dt_s: float) -> np.ndarray:
        return self._inner.wrench(state, preview, dt_s)


def test_a_missing_member_is_one_line_before_the_run(compose: Callable[..., Any]) -> None:
    cfg = _with_load_controller(compose(), f"{__name__}._NoWrench")
    with pytest.raises(ConfigError, match=r"^load_controller \(.*_NoWrench\): lacks wrench of"):
        assemble(cfg)


def test_the_analysis_names_the_state_a_design_lacks(compose: Callable[..., Any]) -> None:
    cfg = _with_load_controller(compose("scenario=hover"), f"{__name__}._Stateless")
    system = assemble(cfg)
    assert simulate(system).status == "ok"  # the run does not need the state
    with pytest.raises(ConfigError, match="has no get_state or set_state"):
        PeriodMap(system, steady_reference(system, 5.0))


def test_the_analysis_names_the_capabilities_a_design_lacks(compose: Callable[..., Any]) -> None:
    lqr = assemble(compose("scenario=hover")).load_controller
    assert limitations_of(lqr, 3) == []  # a linear gain and the eq. 16 integral
    gain, integral = limitations_of(TemplateLoadController(), 0)
    assert gain.startswith("no linear_gain capability") and "lqr_gain is null" in gain
    assert integral.startswith("no integral_state capability") and integral.endswith("no state")
    assert limitations_of(TemplateLoadController(), 2)[1].endswith(
        "its 2 state entries are named load_controller.state_<k>"
    )


def test_the_analysis_refuses_a_design_with_a_disturbance_estimate(
    compose: Callable[..., Any],
) -> None:
    """The period map holds the allocated forces; a design that hands the kernel other held
    forces (Capability.DISTURBANCE_ESTIMATE) is named in one line instead of linearised wrong."""
    system = assemble(compose("scenario=hover", "+experiment=wind_robust"))
    with pytest.raises(ConfigError, match=r"DisturbanceRejectingLqr\): the analysis's period map"):
        PeriodMap(system, steady_reference(system, 5.0))
