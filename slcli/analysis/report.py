"""The reproduction of report §5: its stated results as claims measured on our runs, report.md.

Figures 2-5 are §5.1 (nominal), 6-9 §5.2 (offset attachment), 10-13 §5.3 (constant velocity
with disturbance); each group is states, errors, forces/separation, 3D trajectory. report.md
puts our measured numbers beside the report's stated results; nothing is tuned to match.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from slcli.outputs.figures.run import RUN_FIGURES
from slcli.outputs.metrics import separation_violation_pct, settling_time
from slcli.sim.runlog import RunLog

SCENARIOS = (
    ("nominal", "§5.1 position and attitude maneuver", 2),
    ("offset_attachment", "§5.2 cables attached off the quadrotors' c.g.", 6),
    ("constant_velocity_disturbance", "§5.3 constant velocity with constant disturbance", 10),
)


@dataclass
class Claim:
    """One stated result of the report and how we measure it."""

    scenario: str
    statement: str
    measure: Callable[[RunLog, dict], tuple[str, bool]]


def _violation_pct(log: RunLog, mask: np.ndarray) -> float:
    if not mask.any():
        return float("nan")
    return float(separation_violation_pct(log.separation_m[mask], log.safety_distance_m).max())


def _violation_claim(
    limit_pct: float, when: Callable[[RunLog], np.ndarray] | None = None, approx: bool = False
) -> Callable[[RunLog, dict], tuple[str, bool]]:
    def measure(log: RunLog, summary: dict) -> tuple[str, bool]:
        mask = when(log) if when else np.ones(log.t_s.size, dtype=bool)
        value = _violation_pct(log, mask)
        agrees = abs(value - limit_pct) <= 0.5 * limit_pct if approx else value < limit_pct
        return f"{value:.2f} %", agrees

    return measure


def _decay_claim(log: RunLog, summary: dict) -> tuple[str, bool]:
    error = np.linalg.norm(log.position_error_m, axis=1)
    t_pos = settling_time(log.t_s, error, 0.01)
    t_att = settling_time(log.t_s, np.degrees(log.attitude_error_rad), 0.5)
    t = max(t_pos, t_att)
    return f"within 1 cm / 0.5° from t = {t:.1f} s", t <= 45.0


def _rear_claim(log: RunLog, summary: dict) -> tuple[str, bool]:
    vertical = log.cable_force_on_load_N[-1, :, 2]
    text = ", ".join(f"{v:.3f}" for v in vertical)
    return f"final vertical cable forces [N]: {text}", bool(vertical[2] > vertical[:2].max())


def _taut_claim(log: RunLog, summary: dict) -> tuple[str, bool]:
    t_min = float(log.cable_tension_N.min())
    return f"min tension {t_min:.3f} N, slack {summary['cable_slack_time_s']:.2f} s", t_min > 0


def _force_claim(log: RunLog, summary: dict) -> tuple[str, bool]:
    ratio = summary["thrust_ratio_max"]
    return f"max thrust {100 * ratio:.1f} % of available", ratio < 1.0


def _min_separation_claim(log: RunLog, summary: dict) -> tuple[str, bool]:
    value = float(log.separation_m.min())
    return f"min separation {value:.3f} m", value >= 1.0


def _completes_claim(log: RunLog, summary: dict) -> tuple[str, bool]:
    reason = f" ({summary['status_reason']})" if summary["status_reason"] else ""
    return f"status {summary['status']}{reason}", summary["status"] == "ok"


def _before(t_s: float) -> Callable[[RunLog], np.ndarray]:
    return lambda log: log.t_s < t_s


def _after(t_s: float) -> Callable[[RunLog], np.ndarray]:
    return lambda log: log.t_s >= t_s


CLAIMS = (
    *(Claim(name, "the maneuver completes stably", _completes_claim) for name, _, _ in SCENARIOS),
    Claim("nominal", "separation violation < 1 %", _violation_claim(1.0)),
    Claim("nominal", "errors decay to zero after about 40 s", _decay_claim),
    Claim("nominal", "rear quadrotor carries more weight", _rear_claim),
    Claim("nominal", "cables taut at all times", _taut_claim),
    Claim("nominal", "forces below the maximum", _force_claim),
    Claim("offset_attachment", "separation violation ≈ 25 %", _violation_claim(25.0, approx=True)),
    Claim("offset_attachment", "separation never below 1 m", _min_separation_claim),
    Claim("offset_attachment", "cables taut at all times", _taut_claim),
    Claim(
        "constant_velocity_disturbance",
        "violation < 5 % before the disturbance",
        _violation_claim(5.0, _before(35.0)),
    ),
    Claim(
        "constant_velocity_disturbance",
        "violation ≈ 10 % after the disturbance, decaying",
        _violation_claim(10.0, _after(35.0), approx=True),
    ),
    Claim("constant_velocity_disturbance", "cables taut at all times", _taut_claim),
    Claim("constant_velocity_disturbance", "forces below the maximum", _force_claim),
)


def figure_names(first_number: int) -> dict[str, str]:
    return {name: f"fig{first_number + k:02d}.png" for k, name in enumerate(RUN_FIGURES)}


def render_markdown(results: dict[str, tuple[RunLog, dict[str, Any]]]) -> str:
    """report.md from each scenario's (run log, summary)."""
    lines = [
        "# slcli reproduction of the report's simulations (§5)",
        "",
        "Generated by `slcli report`. Each scenario was rerun with the default configuration;",
        "the table puts our measured numbers beside the report's stated results.",
        "",
        "| scenario | report says | slcli measured | agrees |",
        "|---|---|---|---|",
    ]
    for claim in CLAIMS:
        log, summary = results[claim.scenario]
        text, agrees = claim.measure(log, summary)
        lines.append(
            f"| {claim.scenario} | {claim.statement} | {text} | {'yes' if agrees else '**no**'} |"
        )
    lines += ["", "## Runs", ""]
    for scenario, title, first in SCENARIOS:
        s = results[scenario][1]
        lines += [
            f"### {title} (`{scenario}`)",
            "",
            f"status **{s['status']}** {s['status_reason']} — final position error "
            f"{s['pos_err_final_m'] * 100:.2f} cm, final attitude error "
            f"{s['att_err_final_deg']:.3f}°, min separation {s['separation_min_m']:.3f} m, "
            f"QP failures {s['qp_failures']} of {s['qp_solves']}.",
            "",
        ]
        for name, file in figure_names(first).items():
            lines.append(f"![{scenario} {name}]({file})")
        lines.append("")
    return "\n".join(lines)
