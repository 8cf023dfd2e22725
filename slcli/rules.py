"""Allowed values of config parameters, declared where the parameter is defined.

A plugin (any class a config node names by ``_target_``) and every schema dataclass of
``slcli.config.schema`` declare what each field accepts in its type annotation; the config layer
(:func:`slcli.config.checks.check_config`) reads those annotations and rejects anything else
before a run starts, with one line naming the key, the value and what is allowed (exit 2):

- the type: ``float`` (finite number), ``int`` (whole number), ``bool``, ``str``,
  ``Sequence[float]`` / ``tuple[float, float, float]`` (lists), a nested dataclass (a mapping of
  its fields), ``X | None`` (null allowed), ``Any`` (not checked);
- a mode: ``Literal["report", "physical"]`` in a plugin, or ``Annotated[str, OneOf(*MODES)]``
  (works in OmegaConf-typed schema dataclasses too, which reject ``Literal``);
- a range or a length: ``Annotated[float, POSITIVE]``, ``Annotated[int, Range(3)]``,
  ``Annotated[Sequence[float], Length(6), NON_NEGATIVE]`` (a range on a list applies to each
  entry);
- a mapping of names: ``Annotated[Mapping[str, float], Keys(*METRICS)]`` (each key one of the
  names, each value checked against the value type).

Keys a node's class does not declare are rejected too (``+sim.dtt_s=1`` names ``sim.dtt_s``).
Checks across fields (``max_force_N > min_tension_N``) belong in the plugin's ``__post_init__``
raising ``ValueError("key=value: what is allowed")`` with ``key`` one of its fields: it runs when
the config is validated, still before the run, and the message is shown under the node's full
key (``allocation.max_force_N=...``). A bound from this machine's memory uses
:func:`memory_budget_bytes`. Example, a new plugin parameter ``load_controller.feedforward``::

    FEEDFORWARD = ("full", "gravity_only", "none")

    @dataclass
    class LqrLoadController:
        feedforward: Annotated[str, OneOf(*FEEDFORWARD)] = "full"   # or Literal[...]
        feedforward_gain: Annotated[float, Range(0.0, 2.0)] = 1.0

This module imports nothing of slcli, so every layer can declare its parameters with it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Range:
    """A number (or each entry of a list) in [low, high]; ``open`` ends exclude the bound."""

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False

    def problem(self, value: float) -> str | None:
        too_low = value <= self.low if self.low_open else value < self.low
        too_high = value >= self.high if self.high_open else value > self.high
        return f"must be {self.describe()}" if too_low or too_high else None

    def describe(self) -> str:
        lower = f"{'>' if self.low_open else '>='} {self.low:g}" if self.low > -math.inf else ""
        upper = f"{'<' if self.high_open else '<='} {self.high:g}" if self.high < math.inf else ""
        if lower and upper:
            return f"in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}" + (
                ")" if self.high_open else "]"
            )
        return lower or upper or "finite"


POSITIVE = Range(0.0, low_open=True)
NON_NEGATIVE = Range(0.0)


@dataclass(frozen=True)
class OneOf:
    """One of a fixed set of choices (a mode string)."""

    choices: tuple[Any, ...]

    def __init__(self, *choices: Any) -> None:
        object.__setattr__(self, "choices", tuple(choices))

    def problem(self, value: Any) -> str | None:
        if value in self.choices:
            return None
        return "allowed: " + ", ".join(str(c) for c in self.choices)


@dataclass(frozen=True)
class Length:
    """A list of exactly ``n`` entries."""

    n: int

    def problem(self, value: Any) -> str | None:
        return None if len(value) == self.n else f"needs a list of {self.n} entries"


@dataclass(frozen=True)
class Keys:
    """A mapping whose every key is one of a fixed set of names (metrics, parameters)."""

    choices: tuple[str, ...]

    def __init__(self, *choices: str) -> None:
        object.__setattr__(self, "choices", tuple(choices))

    def unknown(self, value: Any) -> list[str]:
        """The keys of ``value`` that are not among the names."""
        return [str(k) for k in value if k not in self.choices]

    def describe(self) -> str:
        return "unknown name; allowed: " + ", ".join(self.choices)


Rule = Range | OneOf | Length | Keys

#: The share of this machine's physical memory that one job may plan for.
MEMORY_FRACTION = 0.5


def memory_budget_bytes() -> float:
    """The memory one job may plan for: :data:`MEMORY_FRACTION` of this machine's physical
    memory (unbounded where the system does not say)."""
    try:
        return MEMORY_FRACTION * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not a POSIX system: do not refuse
        return math.inf
