"""Uncertainty sampling: truncation to +-k sigma and to physical values, draws that
depend only on (seed, sample index), and what each drawn parameter does to the plant."""

from __future__ import annotations

import numpy as np
import pytest

from slcli.analysis.study import StudySettings, sample_generators
from slcli.config.build import plant_params
from slcli.model.quadrotor import mixer_matrices
from slcli.scenario.uncertainty import ParameterUncertainty, truncated_normal


@pytest.fixture(scope="module")
def nominal(compose):
    cfg = compose()
    from hydra.utils import instantiate

    return plant_params(cfg, instantiate(cfg.plant.cable)), cfg


def test_truncation_to_sigmas_and_to_physical_values() -> None:
    """sigma = 100 % of a positive value: without the physical bound a sixth of the draws would
    be <= 0; every draw must be > 0 and within 2 sigma; damping may reach 0 but not below."""
    rng = np.random.default_rng(3)
    mean, sigma = np.full(20_000, 0.4), np.full(20_000, 0.4)
    draws = truncated_normal(rng, mean, sigma, 2.0, 0.0, inclusive=False)
    assert draws.min() > 0.0 and draws.max() <= 0.4 + 2 * 0.4
    assert np.mean(draws > 0.8) == pytest.approx(0.1359 / (0.3413 + 0.4772), abs=0.01)
    zero = truncated_normal(rng, np.zeros(1000), np.ones(1000), 3.0, 0.0, inclusive=True)
    assert zero.min() >= 0.0 and np.mean(zero == 0.0) == 0.0
    narrow = truncated_normal(rng, np.full(20_000, 1.0), np.full(20_000, 0.1), 3.0, 0.0, False)
    assert np.abs(narrow - 1.0).max() <= 0.3 and narrow.std() == pytest.approx(0.0986, rel=0.03)


def test_draws_depend_only_on_seed_and_index(nominal) -> None:
    plant, _ = nominal
    spread = ParameterUncertainty(
        {"load_mass_kg": {"relative": 0.1}, "cable_length_m": {"absolute": 0.05}}
    )

    def draws(seed: int, index: int) -> dict:
        return spread.draw(plant, sample_generators(seed, index)[0])[1]

    assert draws(5, 17) == draws(5, 17)
    assert draws(5, 17) != draws(5, 18) and draws(5, 17) != draws(6, 17)
    assert sample_generators(5, 17)[1] == sample_generators(5, 17)[1]
    assert sample_generators(5, 17)[1] != sample_generators(5, 16)[1]
    # a shard runs a subset of the indices; each index keeps its draws
    shard = StudySettings(samples=10, shard=1, shards=3)
    assert shard.indices() == [1, 4, 7]
    assert StudySettings(samples=10, only=4).indices() == [4]
    assert set(draws(5, 4)) == {
        "load_mass_kg",
        "cable_length_m[0]",
        "cable_length_m[1]",
        "cable_length_m[2]",
    }


def test_each_parameter_reaches_the_plant(nominal) -> None:
    """The drawn plant carries the drawn values; the c.g. offset moves every rho_i by minus it;
    the thrust factor gives the mixer of eq. 4 with k scaled (built from the formula)."""
    plant, cfg = nominal
    spread = ParameterUncertainty(
        {
            "load_mass_kg": {"relative": 0.1},
            "load_cg_offset_m": {"absolute": 0.02},
            "lift_constant": {"relative": 0.05},
            "quad_attachment_m": {"absolute": 0.01},
            "motor_time_constant_s": {"relative": 0.1},
        }
    )
    drawn_plant, drawn = spread.draw(plant, np.random.default_rng(11))
    assert drawn_plant.load_mass_kg == drawn["load_mass_kg"] != plant.load_mass_kg
    offset = np.array([drawn[f"load_cg_offset_m[{k}]"] for k in range(3)])
    assert np.allclose(drawn_plant.load_attachment_m, plant.load_attachment_m - offset)
    quad = cfg.plant.quadrotor
    k = quad.lift_constant * drawn["lift_constant"]
    mixer, mixer_inverse = mixer_matrices(k, quad.drag_constant, quad.arm_length_m)
    assert np.allclose(drawn_plant.mixer, mixer, rtol=1e-12)
    assert np.allclose(drawn_plant.mixer_inverse, mixer_inverse, rtol=1e-12)
    assert drawn_plant.quad_attachment_m[2, 1] == drawn["quad_attachment_m[2,1]"]
    assert drawn_plant.motor_time_constant_s == drawn["motor_time_constant_s"]
    assert plant.load_mass_kg == cfg.plant.load.mass_kg  # the nominal plant is untouched


def test_bad_spreads_name_the_parameter() -> None:
    with pytest.raises(ValueError, match="parameters.load_colour"):
        ParameterUncertainty({"load_colour": {"relative": 0.1}})
    with pytest.raises(ValueError, match="exactly one of relative, absolute"):
        ParameterUncertainty({"load_mass_kg": {"relative": 0.1, "absolute": 0.01}})
    with pytest.raises(ValueError, match="needs an absolute sigma"):
        ParameterUncertainty({"load_cg_offset_m": {"relative": 0.1}})
    with pytest.raises(ValueError, match=">= 0"):
        ParameterUncertainty({"quad_mass_kg": {"relative": -0.1}})


def test_a_drawn_plant_has_the_numba_type_of_the_nominal(nominal) -> None:
    """Every drawn array keeps the nominal's dtype, shape class and memory layout (M_C^T is
    Fortran-ordered): otherwise each study compiles the kernel a second time (~20 s)."""
    from numba import typeof

    plant, _ = nominal
    spread = ParameterUncertainty(
        {name: {"relative": 0.05} for name in (
            "load_mass_kg", "load_inertia_kgm2", "cable_length_m", "load_attachment_m",
            "quad_attachment_m", "quad_mass_kg", "motor_time_constant_s", "lift_constant",
        )} | {"load_cg_offset_m": {"absolute": 0.02}}
    )  # fmt: skip
    drawn, _ = spread.draw(plant, np.random.default_rng(1))
    assert typeof(drawn) == typeof(plant)
    assert not np.array_equal(drawn.mixer_inverse, plant.mixer_inverse)  # it was drawn
