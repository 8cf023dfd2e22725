"""The kick validation of ``slcli analyze``: the nonlinear loop (the real eq. 11 plant and the
real warm-started allocation) started at the trim plus a kick along a mode, and the mode fitted
back from its response, model-free.
"""

from __future__ import annotations

import math

import numpy as np

from slcli.analysis.closed_loop_trim import Trim
from slcli.analysis.mode_records import KickValidation, Mode
from slcli.analysis.period_map import PeriodMap
from slcli.control.allocation import SolveStatus

#: Relative frequency or decay error of the kick fit above which the kick does not confirm the
#: linearised mode: the fit of a 1 % kick at a stable trim agrees to a few tenths of a per cent
#: (docs/results/modes.md), so 10 % means the loop left the linear regime (the active set
#: changed, the solver relaxed rows) or the trim is not the one flown.
TOLERANCE = 0.10


def fit_mode(signal: np.ndarray, period_s: float, oscillating: bool) -> complex:
    """Continuous eigenvalue of the one mode in ``signal``, model-free by least squares:
    s_{k+1} = a1 s_k + a2 s_{k-1} + b (a damped oscillation, mu the root of z^2 - a1 z - a2 with
    Im > 0) or s_{k+1} = a s_k + b (a real mode, mu = a)."""
    s = np.asarray(signal, dtype=float)
    if oscillating:
        rows = np.stack([s[1:-1], s[:-2], np.ones(s.size - 2)], axis=1)
        (a1, a2, _), *_ = np.linalg.lstsq(rows, s[2:], rcond=None)
        roots = np.roots([1.0, -a1, -a2])
        mu = complex(roots[np.argmax(roots.imag)])
    else:
        rows = np.stack([s[:-1], np.ones(s.size - 1)], axis=1)
        (a, _), *_ = np.linalg.lstsq(rows, s[1:], rcond=None)
        mu = complex(a)
    return complex(np.log(mu)) / period_s


def pose_indices(names: list[str]) -> np.ndarray:
    """Minimal coordinates that are body positions (m) or rotations (rad)."""
    return np.array([k for k, n in enumerate(names) if ".pos_" in n or ".rot_" in n])


def validate_kick(
    phi: PeriodMap, trim: Trim, mode: Mode, kick_size: float, cycles: float
) -> KickValidation:
    """Start the nonlinear loop at z* + a kick along Re(v) of ``mode``, scaled so that the
    largest body position or rotation deviation is ``kick_size`` (m or rad); run it with the
    real warm-started allocator for ``cycles`` periods of the mode (time constants for a real
    mode) and fit the mode back from that coordinate (:func:`fit_mode`)."""
    layout, names = phi.layout, phi.layout.names()
    pose = pose_indices(names)
    index = int(pose[np.argmax(np.abs(mode.right[pose]))])
    direction = np.real(mode.right * np.exp(-1j * np.angle(mode.right[index])))
    direction = direction / direction[index] * kick_size
    oscillating = abs(mode.discrete.imag) > 1e-9
    horizon = cycles / mode.frequency_hz if oscillating else cycles * mode.time_constant_s
    horizon = min(horizon, 120.0) if math.isfinite(horizon) else 60.0
    periods = max(int(round(horizon / phi.period_s)), 8)
    full = layout.retract(trim.state, direction)
    z = direction.copy()
    signal, prediction, relaxed = [direction[index]], [direction[index]], 0
    for _ in range(periods):
        full, result = phi.step(full, phi.system.allocator)  # the warm-started SQP, as in a run
        relaxed += int(result.status == SolveStatus.RELAXED)
        signal.append(layout.local(trim.state, full)[index])
        z = trim.matrix @ z
        prediction.append(z[index])
    series = np.asarray(signal)
    fitted = fit_mode(series, phi.period_s, oscillating)
    nonlinear_frequency = abs(fitted.imag) / (2 * math.pi) if oscillating else 0.0
    return KickValidation(
        names[index],
        kick_size,
        periods * phi.period_s,
        mode.frequency_hz,
        nonlinear_frequency,
        -mode.continuous.real,
        -fitted.real,
        _relative(nonlinear_frequency, mode.frequency_hz),
        _relative(-fitted.real, -mode.continuous.real),
        relaxed,
        np.arange(series.size) * phi.period_s,
        series,
        np.asarray(prediction),
        TOLERANCE,
    )


def _relative(measured: float, predicted: float) -> float:
    if predicted == 0:
        return abs(measured)
    return abs(measured - predicted) / abs(predicted)
