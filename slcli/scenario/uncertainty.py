"""Model uncertainty: the plant's parameters drawn around their nominal values (issue 16).

Each parameter has its own spread, ``{relative: 0.1}`` (sigma = 10 % of the nominal value) or
``{absolute: 0.01}`` (sigma in the parameter's unit), and is drawn from a normal distribution
truncated to +-``truncate_sigmas`` sigma and to physical values (masses, inertias, lengths,
stiffness, time constant and thrust constant > 0; damping >= 0), by rejection. Vector and
per-cable parameters draw each entry independently. Only the plant changes: the controllers
keep the nominal design (the study passes the nominal plant to them as ``design_plant``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, NamedTuple

import numpy as np

from slcli.model.params import PlantParams
from slcli.rules import NON_NEGATIVE, Keys, Range


class ParameterSpec(NamedTuple):
    """How a drawable parameter reads from and writes into the plant."""

    lower: float  # physical bound: draws must be > lower (>= lower when ``inclusive``)
    inclusive: bool
    doc: str


#: The drawable parameters, in the order they are drawn (fixed, so a sample's draws do not depend
#: on the order of the config's keys). ``load_cg_offset_m`` moves the load's c.g. in its body frame
#: (every rho_i moves by minus it); ``lift_constant`` scales the rotor thrust k of eq. 4 (the
#: roll, pitch and thrust rows of the mixer), nominally 1 here as a factor.
PARAMETERS: dict[str, ParameterSpec] = {
    "load_mass_kg": ParameterSpec(0.0, False, "load mass m_l (Table 2)"),
    "load_inertia_kgm2": ParameterSpec(0.0, False, "load principal inertias I_l (3)"),
    "load_cg_offset_m": ParameterSpec(-np.inf, False, "load c.g. offset, body frame (3)"),
    "cable_stiffness_Npm": ParameterSpec(0.0, False, "cable stiffness K_s (eq. 10)"),
    "cable_damping_Nspm": ParameterSpec(0.0, True, "cable damping C_d (eq. 11)"),
    "cable_length_m": ParameterSpec(0.0, False, "cable rest lengths l (n)"),
    "load_attachment_m": ParameterSpec(-np.inf, False, "load attachment points rho_i (n x 3)"),
    "quad_attachment_m": ParameterSpec(-np.inf, False, "quadrotor cable offsets R_q,i (n x 3)"),
    "quad_mass_kg": ParameterSpec(0.0, False, "quadrotor mass m (Table 1, one airframe)"),
    "motor_time_constant_s": ParameterSpec(0.0, False, "motor time constant tau (eq. 5)"),
    "lift_constant": ParameterSpec(0.0, False, "rotor lift constant k (eq. 4), as k/k_nominal"),
}


def _nominal(plant: PlantParams, name: str) -> np.ndarray:
    if name == "load_cg_offset_m":
        return np.zeros(3)
    if name == "lift_constant":
        return np.ones(1)
    return np.atleast_1d(np.asarray(getattr(plant, name), dtype=float))


def _column_names(name: str, shape: tuple[int, ...]) -> list[str]:
    if shape in ((), (1,)):
        return [name]
    return [f"{name}[{','.join(map(str, index))}]" for index in np.ndindex(*shape)]


def truncated_normal(
    rng: np.random.Generator,
    mean: np.ndarray,
    sigma: np.ndarray,
    truncate_sigmas: float,
    lower: float,
    inclusive: bool,
) -> np.ndarray:
    """Draws of N(mean, sigma) within +-truncate_sigmas sigma and above ``lower``, by rejection
    (the draws keep the normal shape inside the bounds)."""
    values = np.array(mean, dtype=float, copy=True)
    pending = np.ones(values.shape, dtype=bool)
    for _ in range(10_000):
        z = rng.standard_normal(values.shape)
        candidate = mean + sigma * z
        physical = candidate >= lower if inclusive else candidate > lower
        accept = pending & (np.abs(z) <= truncate_sigmas) & physical
        values[accept] = candidate[accept]
        pending &= ~accept
        if not pending.any():
            return values
    raise ValueError(f"cannot draw values > {lower} around {mean} with sigma {sigma}")


SPREADS = ("relative", "absolute")
#: A parameter's spread: ``{relative: sigma/nominal}`` or ``{absolute: sigma}``.
Spread = Annotated[Mapping[str, Annotated[float, NON_NEGATIVE]], Keys(*SPREADS)]


@dataclass(frozen=True)
class ParameterUncertainty:
    """The config group ``uncertainty``: a spread per parameter name of :data:`PARAMETERS`.

    ``truncate_sigmas`` >= 0.1: the rejection sampler then accepts a draw with probability
    >= 4 % (a narrower band would never finish)."""

    parameters: Annotated[Mapping[str, Spread], Keys(*PARAMETERS)] = field(default_factory=dict)
    truncate_sigmas: Annotated[float, Range(0.1)] = 3.0

    def __post_init__(self) -> None:
        for name, spread in self.parameters.items():
            if name not in PARAMETERS:
                raise ValueError(f"parameters.{name}: unknown; allowed: {', '.join(PARAMETERS)}")
            kinds = set(spread)
            if len(kinds) != 1 or not kinds <= set(SPREADS):
                raise ValueError(
                    f"parameters.{name}={dict(spread)}: needs exactly one of relative, absolute"
                )
            value = next(iter(spread.values()))
            if not (isinstance(value, int | float) and np.isfinite(value) and value >= 0):
                raise ValueError(f"parameters.{name}.{next(iter(kinds))}={value}: must be >= 0")
            if "relative" in kinds and name in ("load_cg_offset_m",):
                raise ValueError(f"parameters.{name}: nominally zero, needs an absolute sigma")

    @property
    def active(self) -> bool:
        """True when any parameter is drawn."""
        return bool(self.parameters)

    def draw(
        self, plant: PlantParams, rng: np.random.Generator
    ) -> tuple[PlantParams, dict[str, Any]]:
        """(the drawn plant, {column name: drawn true value}) for one sample."""
        drawn: dict[str, np.ndarray] = {}
        columns: dict[str, Any] = {}
        for name, spec in PARAMETERS.items():
            spread = self.parameters.get(name)
            if spread is None:
                continue
            nominal = _nominal(plant, name)
            sigma = spread.get("relative", 0.0) * np.abs(nominal) + spread.get("absolute", 0.0)
            value = truncated_normal(
                rng, nominal, sigma, self.truncate_sigmas, spec.lower, spec.inclusive
            )
            drawn[name] = value
            shape = np.shape(getattr(plant, name, value))
            flat = value.reshape(-1)
            columns.update(zip(_column_names(name, shape), flat.tolist(), strict=True))
        return apply_draws(plant, drawn), columns


def _laid_out_like(nominal: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` in an array of the nominal's shape and memory layout (C or Fortran order):
    a drawn plant then has the nominal's numba type, so the kernel compiled (and cached) for
    the nominal serves every sample instead of a second compilation (~20 s)."""
    out = np.empty_like(nominal)
    out[...] = np.reshape(values, np.shape(nominal))
    return out


def apply_draws(plant: PlantParams, drawn: Mapping[str, np.ndarray]) -> PlantParams:
    """The plant with the drawn values in place (the nominal plant is not changed)."""
    changes: dict[str, Any] = {}
    for name, value in drawn.items():
        if name in ("load_cg_offset_m", "lift_constant"):
            continue
        nominal = getattr(plant, name)
        changes[name] = float(value[0]) if np.ndim(nominal) == 0 else _laid_out_like(nominal, value)
    if "load_cg_offset_m" in drawn:  # rho_i are measured from the c.g.: they move by -offset
        rho = changes.get("load_attachment_m", plant.load_attachment_m)
        changes["load_attachment_m"] = _laid_out_like(rho, rho - drawn["load_cg_offset_m"])
    if "lift_constant" in drawn:  # eq. 4: tau_phi, tau_theta and T are linear in k
        factor = np.array([drawn["lift_constant"][0]] * 2 + [1.0] + [drawn["lift_constant"][0]])
        changes["mixer"] = _laid_out_like(plant.mixer, plant.mixer * factor[:, None])
        changes["mixer_inverse"] = _laid_out_like(
            plant.mixer_inverse, plant.mixer_inverse / factor[None, :]
        )
    return plant._replace(**changes)
