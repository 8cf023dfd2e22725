"""The ``fault`` config group -> :class:`~slcli.scenario.faults.FaultPlan` (issue 17).

Every rejection names the key, the value and the allowed range (exit 2).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from omegaconf import DictConfig, OmegaConf

from slcli.errors import ConfigError, show_value
from slcli.scenario.faults import KINDS, FaultEvent, FaultPlan

EVENT_KEYS = ("kind", "quad", "time_s", "release", "rotor", "efficiency")


def _number(key: str, value: Any, low: float, high: float, integer: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and low <= value <= high and (not integer or float(value).is_integer())
    if not ok:
        kind = "a whole number" if integer else "a number"
        raise ConfigError(f"{key}={show_value(value)}: must be {kind} in [{low:g}, {high:g}]")
    return float(value)


def _event(node: dict[str, Any], prefix: str, n: int, duration_s: float) -> FaultEvent:
    unknown = sorted(set(node) - set(EVENT_KEYS))
    if unknown:
        raise ConfigError(f"{prefix}.{unknown[0]}: unknown key; allowed: {', '.join(EVENT_KEYS)}")
    kind = node.get("kind")
    if kind not in KINDS:
        raise ConfigError(f"{prefix}.kind={show_value(kind)}: allowed: none, {', '.join(KINDS)}")
    release = node.get("release", True)
    if not isinstance(release, bool):
        raise ConfigError(f"{prefix}.release={show_value(release)}: must be true or false")
    return FaultEvent(
        kind=str(kind),
        quad=int(_number(f"{prefix}.quad", node.get("quad", 0), 0, n - 1, integer=True)),
        time_s=_number(f"{prefix}.time_s", node.get("time_s"), 0.0, duration_s),
        release=release,
        rotor=int(_number(f"{prefix}.rotor", node.get("rotor", 0), 0, 3, integer=True)),
        efficiency=_number(f"{prefix}.efficiency", node.get("efficiency", 1.0), 0.0, 1.0),
    )


def fault_plan(cfg: DictConfig, n_quadrotors: int, quad_mass_kg: float) -> FaultPlan | None:
    """The run's faults (None for ``fault.kind: none`` with no ``fault.more``)."""
    node = OmegaConf.select(cfg, "fault")
    if node is None:
        return None
    fault = OmegaConf.to_container(node, resolve=True)
    assert isinstance(fault, dict)
    duration = float(cfg.scenario.duration_s)
    nodes: list[tuple[dict[str, Any], str]] = []
    if fault.get("kind") != "none":
        nodes.append(({k: fault[k] for k in EVENT_KEYS if k in fault}, "fault"))
    more = fault.get("more") or []
    for k, item in enumerate(more):
        if not isinstance(item, dict):
            raise ConfigError(f"fault.more.{k}={show_value(item)}: must be a mapping of fault keys")
        nodes.append((item, f"fault.more.{k}"))
    if not nodes:
        return None
    events = [_event(item, prefix, n_quadrotors, duration) for item, prefix in nodes]
    delay = _number("fault.detection_delay_s", fault.get("detection_delay_s"), 0.0, duration)
    omega = _number(
        "fault.hold_natural_frequency_radps",
        fault.get("hold_natural_frequency_radps"),
        1e-3,
        100.0,
    )
    # the hold loop of a cut-loose vehicle: critically damped, natural frequency omega
    gains = (quad_mass_kg * omega**2, 2.0 * quad_mass_kg * omega)
    min_tension = _number(
        "fault.min_tension_after_N", fault.get("min_tension_after_N"), 0.0, math.inf
    )
    ordered = compound_degradations(sorted(events, key=lambda e: e.time_s))
    return FaultPlan(ordered, delay, gains, min_tension)


def compound_degradations(events: list[FaultEvent]) -> tuple[FaultEvent, ...]:
    """The events (in time order) with each ``motor_degradation`` of a rotor already degraded
    carrying the product of the efficiencies so far: the second fault takes its share of what
    the rotor has left (0.5 then 0.9 leaves 0.45), as the plant applies each event's efficiency
    as the rotor's whole."""
    left: dict[tuple[int, int], float] = {}
    compounded = []
    for event in events:
        if event.kind == "motor_degradation":
            rotor = (event.quad, event.rotor)
            left[rotor] = left.get(rotor, 1.0) * event.efficiency
            event = replace(event, efficiency=left[rotor])
        compounded.append(event)
    return tuple(compounded)
