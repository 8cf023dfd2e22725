"""Every config value is checked against its declaration (slcli.rules), before anything runs.

In-process through ``prevalidate`` (what ``slcli run`` calls before Hydra starts): each bad value
gives one line naming the key, the value and what is allowed; every shipped config passes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import pytest
from omegaconf import OmegaConf

from slcli.app.hydra_app import prevalidate
from slcli.config.checks import check_config
from slcli.errors import ConfigError
from slcli.files import conf_dir
from slcli.rules import POSITIVE, Length, OneOf, Range

BAD_VALUES = [
    # mode strings: a misspelt choice lists the choices
    ("load_controller.design_model=phyiscal", "load_controller.design_model", "report, physical"),
    ("plant.cable.damping=foo", "plant.cable.damping", "stretching_only, while_taut"),
    ("load_controller.integral=foo", "load_controller.integral", "report, augmented, none"),
    ("quad_controller.feedforward=foo", "quad_controller.feedforward", "load_desired, none"),
    ("plant.team.layout=rng", "plant.team.layout", "explicit, ring"),
    # signs and zeros
    ("allocation.cone_faces=0", "allocation.cone_faces", ">= 3"),
    ("quad_controller.attitude_gain=-1", "quad_controller.attitude_gain", "> 0"),
    ("quad_controller.rate_gain=0", "quad_controller.rate_gain", "> 0"),
    ("load_controller.input_weights=[1,1,1,1,1,0]", "load_controller.input_weights", "> 0"),
    ("allocation.cone_half_angle_deg=90", "allocation.cone_half_angle_deg", "(0, 90)"),
    ("allocation.seed=1.5", "allocation.seed", "whole number"),
    ("sim.max_quad_tilt_deg=0", "sim.max_quad_tilt_deg", "(0, 180]"),
    ("plant.load.mass_kg=0", "plant.load.mass_kg", "> 0"),
    # vector lengths
    ("load_controller.state_weights=[1,2]", "load_controller.state_weights", "12 entries"),
    ("scenario.initial_position_m=[0,0]", "scenario.initial_position_m", "3 entries"),
    ("scenario.trajectory.start=[0,0,1]", "scenario.trajectory.start", "6 entries"),
    ("scenario.trajectory.moves.0.target=[1,2,3]", "moves.0.target", "6 entries"),
    # trajectory moves
    ("scenario.trajectory.moves.0.kind=positon", "moves.0.kind", "position, velocity"),
    ("scenario.trajectory.moves.0.duration_s=0", "moves.0.duration_s", "> 0"),
    # keys no schema knows
    ("+sim.dtt_s=0.001", "sim.dtt_s", "dt_s"),
    ("+scenario.trajectory.moves.0.kindd=1", "moves.0.kindd", "kind"),
    ("+allocation.safety_distance=1", "allocation.safety_distance", "safety_distance_m"),
    # degenerate geometry, memory, rates
    (
        "plant.team.load_attachment_m=[[0.4,0.2,0.1],[0.4,0.2,0.1],[-0.4,0,0.1]]",
        "plant.team.load_attachment_m",
        "collinear",
    ),
    ("scenario.duration_s=1e7", "scenario.duration_s", "GiB"),
    ("logging.rate_hz=2000", "logging.rate_hz", "physics rate"),
    ("logging.scene_rate_hz=500", "logging.scene_rate_hz", "logging.rate_hz"),
]


@pytest.mark.parametrize(("override", "key", "allowed"), BAD_VALUES)
def test_bad_value_is_named_with_what_is_allowed(override: str, key: str, allowed: str) -> None:
    message = prevalidate(["scenario=nominal", override])
    assert message is not None, f"{override} was accepted"
    assert "\n" not in message and key in message and allowed in message, message


def test_disturbance_vector_length() -> None:
    message = prevalidate(
        ["scenario=constant_velocity_disturbance", "scenario.disturbance.force_N=[0,1]"]
    )
    assert message == "scenario.disturbance.force_N=[0, 1]: needs a list of 3 entries"


def _config_group_options() -> list[str]:
    """Every shipped option of every config group except the sweeps (they need -m); studies and
    experiments are added to the defaults with ``+``."""
    added = ("study", "experiment")
    return sorted(
        f"{'+' if path.parent.name in added else ''}{path.parent.name}={path.stem}"
        for path in conf_dir().glob("*/*.yaml")
        if path.parent.name not in ("sweep", "hydra")
    )


@pytest.mark.parametrize("option", _config_group_options())
def test_every_shipped_option_passes(option: str) -> None:
    group = option.split("=")[0].lstrip("+")
    extra = ["scenario=terrain_following"] if group == "terrain" else []
    assert prevalidate([*extra, option]) is None


def test_valid_edge_values_pass() -> None:
    assert prevalidate(["logging.rate_hz=1000", "logging.scene_rate_hz=1000"]) is None
    assert prevalidate(["logging.rate_hz=60", "allocation.cone_faces=3"]) is None
    assert prevalidate(["quad_controller.integral_gain=0", "load_controller.integral=none"]) is None


# The mechanism itself, on a plugin declared the way slcli.rules documents.

MODES = ("fast", "slow")


@dataclass
class _Part:
    width_m: Annotated[float, POSITIVE] = 1.0


@dataclass
class _Plugin:
    mode: Literal["a", "b"] = "a"
    speed: Annotated[str, OneOf(*MODES)] = "fast"
    count: Annotated[int, Range(1, 5)] = 2
    gains: Annotated[Sequence[float], Length(2), POSITIVE] = (1.0, 2.0)
    limit: float | None = None
    parts: Sequence[_Part | dict[str, Any]] = field(default_factory=list)


@dataclass
class _Root:
    plugin: Any = None


def _check(**plugin: Any) -> None:
    node = {"_target_": f"{__name__}._Plugin", **plugin}
    check_config(OmegaConf.create({"plugin": node}), _Root)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"mode": "c"}, "plugin.mode=c: allowed: a, b"),
        ({"speed": "medium"}, "plugin.speed=medium: allowed: fast, slow"),
        ({"count": 6}, "plugin.count=6: must be in [1, 5]"),
        ({"count": True}, "plugin.count=True: must be a whole number"),
        ({"gains": [1.0]}, "plugin.gains=[1.0]: needs a list of 2 entries"),
        ({"gains": [1.0, -1.0]}, "plugin.gains=[1.0, -1.0]: entries must be > 0"),
        ({"limit": "x"}, "plugin.limit=x: must be a finite number"),
        ({"parts": [{"width_m": 0}]}, "plugin.parts.0.width_m=0: must be > 0"),
        ({"parts": [{"w": 1}]}, "plugin.parts.0.w=1: unknown key of _Part; allowed: width_m"),
        ({"colour": 1}, "plugin.colour=1: unknown key of _Plugin; allowed: mode, speed, count"),
    ],
)
def test_declared_rules_reject_with_one_line(values: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError) as error:
        _check(**values)
    assert str(error.value).startswith(message)


def test_declared_rules_accept_valid_values() -> None:
    _check(mode="b", speed="slow", count=5, gains=[0.5, 3], limit=None, parts=[{"width_m": 2}])
    _check(limit=2)
