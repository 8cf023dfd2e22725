"""The kick validation says when the nonlinear loop does not confirm the linearised mode: in the
summary, the modes.json record and the printed table, with the error and the tolerance."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from slcli.analysis.closed_loop_trim import Trim
from slcli.analysis.kick_validation import TOLERANCE
from slcli.analysis.mode_records import KickValidation, Mode
from slcli.analysis.modes import Analysis
from slcli.analysis.modes_files import format_modes, summary_of

#: The yaw mode of the four-quadrotor team at the end of §5.1 (slcli analyze
#: scenario=quad_failure fault=none): linear decay 0.2669 1/s, the kicked loop's 0.1750 1/s.
LINEAR_DECAY, KICKED_DECAY = 0.2669, 0.1750


def _validation(frequency_error: float, decay_error: float) -> KickValidation:
    t = np.arange(72) * 0.05
    signal = 0.01 * np.exp(-KICKED_DECAY * t) * np.cos(2 * math.pi * 1.1288 * t)
    return KickValidation(
        state="load.rot_z_rad", kick_size=0.01, duration_s=3.55, linear_frequency_hz=1.1288,
        nonlinear_frequency_hz=1.1288 * (1 + frequency_error), linear_decay_per_s=LINEAR_DECAY,
        nonlinear_decay_per_s=LINEAR_DECAY * (1 - decay_error), frequency_error=frequency_error,
        decay_error=decay_error, relaxed_periods=0, t_s=t, signal=signal, prediction=signal,
        tolerance=TOLERANCE,
    )  # fmt: skip


def _analysis(validation: KickValidation) -> Analysis:
    lam = complex(-LINEAR_DECAY, 2 * math.pi * 1.1288)
    mode = Mode(
        complex(np.exp(lam * 0.05)), lam, lam.imag / (2 * math.pi), abs(lam) / (2 * math.pi),
        -lam.real / abs(lam), 1 / -lam.real, [("load.rot_z_rad", 0.28)], np.ones(2), np.ones(2),
    )  # fmt: skip
    frozen: Any = None  # the frozen allocator is not read by the outputs
    trim = Trim(np.zeros(2), np.eye(2), frozen, 1e-4, 3, [0, 1], [0.08, 0.09], 1e-10)
    return Analysis("quad_failure", 60.0, 0.05, ["a", "b"], trim, [mode], validation, None, [])


def test_a_decay_error_above_the_tolerance_is_flagged_with_its_number() -> None:
    decay_error = 1 - KICKED_DECAY / LINEAR_DECAY  # 34.4 %
    validation = _validation(0.0004, decay_error)
    assert validation.mismatch == "decay 34.4 % > 10 %"
    assert validation.as_dict()["mismatch"] == "decay 34.4 % > 10 %"
    summary = summary_of(_analysis(validation))
    assert summary["kick_mismatch"] == "decay 34.4 % > 10 %"
    assert summary["kick_tolerance"] == TOLERANCE
    assert "mismatch" in summary["status_reason"] and "34.4 %" in summary["status_reason"]
    table = format_modes(_analysis(validation)).splitlines()
    flagged = [line for line in table if "mismatch" in line]
    assert len(flagged) == 1 and "decay 34.4 % > 10 %" in flagged[0]


def test_a_kick_within_the_tolerance_is_not_flagged() -> None:
    validation = _validation(0.0002, 0.0031)  # the hover kick of docs/results/modes.md
    assert validation.mismatch == ""
    summary = summary_of(_analysis(validation))
    assert summary["kick_mismatch"] == "" and summary["status_reason"] == ""
    assert "mismatch" not in format_modes(_analysis(validation))


@pytest.mark.parametrize("error", [0.25, math.nan])
def test_a_frequency_off_or_no_fit_at_all_is_a_mismatch(error: float) -> None:
    """A fit that returns NaN (a signal with no mode in it) confirms nothing."""
    mismatch = _validation(error, 0.0).mismatch
    assert mismatch.startswith("frequency ") and mismatch.endswith(" > 10 %")
