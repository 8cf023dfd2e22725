"""What ``slcli analyze`` writes and prints: modes.json, modes.csv, the figures, summary.json
and the text table of the least-damped modes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from slcli.analysis.mode_records import KickValidation, Mode
from slcli.analysis.modes import Analysis
from slcli.files import write_json_atomic, write_text_atomic


def summary_of(analysis: Analysis) -> dict[str, Any]:
    """Flat summary (summary.json, one row of a sweep table)."""
    least = analysis.modes[0]
    trim = analysis.trim
    summary: dict[str, Any] = {
        "status": "ok",
        "status_reason": "",
        "scenario": analysis.scenario,
        "trim_time_s": analysis.time_s,
        "n_states": len(analysis.names),
        "n_modes": len(analysis.modes),
        "n_unstable": sum(abs(m.discrete) > 1.0 for m in analysis.modes),
        "spectral_radius": max(abs(m.discrete) for m in analysis.modes),
        "least_damped_frequency_hz": least.frequency_hz,
        "least_damped_damping_ratio": least.damping_ratio,
        "least_damped_eigenvalue_re": least.continuous.real,
        "least_damped_eigenvalue_im": least.continuous.imag,
        "least_damped_state": least.dominant_states[0][0],
        "trim_residual": trim.residual,
        "active_rows": " ".join(map(str, trim.active_rows)),
        "allocation_mismatch_N": trim.allocation_mismatch_N,
        "lqr_gain": None if analysis.lqr_gain is None else analysis.lqr_gain.tolist(),
    }
    if analysis.validation is not None:
        v = analysis.validation
        summary.update(
            kick_state=v.state,
            kick_frequency_hz=v.nonlinear_frequency_hz,
            kick_decay_per_s=v.nonlinear_decay_per_s,
            kick_frequency_error=v.frequency_error,
            kick_decay_error=v.decay_error,
            kick_tolerance=v.tolerance,
            kick_mismatch=v.mismatch,
        )
        if v.mismatch:
            summary["status_reason"] = kick_mismatch_line(v)
    return summary


def kick_mismatch_line(validation: KickValidation) -> str:
    """One line saying that the kick does not confirm the linearised mode, with the errors."""
    return (
        f"kick validation mismatch: {validation.mismatch} "
        f"(the nonlinear loop kicked along the least-damped mode, {validation.state}, does not "
        "behave as the linearised mode predicts)"
    )


CSV_COLUMNS = (
    "rank", "frequency_hz", "damping_ratio", "eigenvalue_re", "eigenvalue_im",
    "discrete_re", "discrete_im", "natural_frequency_hz", "time_constant_s", "dominant_states",
)  # fmt: skip


def modes_csv(modes: list[Mode]) -> str:
    lines = [",".join(CSV_COLUMNS)]
    for rank, m in enumerate(modes):
        states = " ".join(f"{s}:{p:.3f}" for s, p in m.dominant_states)
        values = (
            m.frequency_hz, m.damping_ratio, m.continuous.real, m.continuous.imag,
            m.discrete.real, m.discrete.imag, m.natural_frequency_hz, m.time_constant_s,
        )  # fmt: skip
        lines.append(",".join([str(rank), *(f"{v:.9g}" for v in values), states]))
    return "\n".join(lines) + "\n"


def write_analysis(analysis: Analysis, out_dir: Path) -> dict[str, Any]:
    """modes.json, modes.csv, figures (pole map, kick) and summary.json (last) in ``out_dir``."""
    from slcli.analysis.modes_plots import plot_kick, plot_pole_map  # lazy: matplotlib

    out_dir.mkdir(parents=True, exist_ok=True)
    trim = analysis.trim
    document = {
        "scenario": analysis.scenario,
        "trim_time_s": analysis.time_s,
        "period_s": analysis.period_s,
        "states": analysis.names,
        "trim": {
            "residual": trim.residual,
            "newton_iterations": trim.newton_iterations,
            "active_rows": trim.active_rows,
            "multipliers": trim.multipliers,
            "allocation_mismatch_N": trim.allocation_mismatch_N,
        },
        "modes": [m.as_dict() for m in analysis.modes],
        "kick_validation": None if analysis.validation is None else analysis.validation.as_dict(),
    }
    write_json_atomic(out_dir / "modes.json", document)
    write_text_atomic(out_dir / "modes.csv", modes_csv(analysis.modes))
    plot_pole_map(analysis.modes, out_dir / "pole_map.png", title=analysis.scenario)
    if analysis.validation is not None:
        plot_kick(analysis.validation, out_dir / "kick.png")
    summary = summary_of(analysis)
    write_json_atomic(out_dir / "summary.json", summary)
    return summary


def format_modes(analysis: Analysis, count: int = 8) -> str:
    """The least-damped modes as a small text table (what ``slcli analyze`` prints)."""
    lines = [
        f"closed-loop modes of {analysis.scenario} at t={analysis.time_s:g} s "
        f"({len(analysis.names)} states, T_opt={analysis.period_s:g} s; least damped first)",
    ]
    lines += [f"  load_controller: {line}" for line in analysis.limitations]
    lines.append(f"  {'f [Hz]':>8} {'zeta':>8} {'Re lambda':>10}  dominant states")
    for m in analysis.modes[:count]:
        states = ", ".join(f"{s} {p:.2f}" for s, p in m.dominant_states[:3])
        lines.append(
            f"  {m.frequency_hz:8.4f} {m.damping_ratio:8.4f} {m.continuous.real:10.4f}  {states}"
        )
    if analysis.validation is not None:
        v = analysis.validation
        lines.append(
            f"kick along the least-damped mode ({v.state} {v.kick_size:g}, {v.duration_s:g} s): "
            f"nonlinear {v.nonlinear_frequency_hz:.4f} Hz, decay {v.nonlinear_decay_per_s:.4f}/s "
            f"(errors {100 * v.frequency_error:.2f} %, {100 * v.decay_error:.2f} %)"
        )
        if v.mismatch:
            lines.append(f"  {kick_mismatch_line(v)}")
    return "\n".join(lines)
