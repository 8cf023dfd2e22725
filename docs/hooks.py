"""mkdocs hook: the reference pages, generated from the code at every build.

- ``reference/config.md``: every config key with its type, default, unit and allowed values, read
  from the same annotations that :func:`slcli.config.checks.check_config` validates against, on
  the config slcli composes (the defaults, then every option of every config group);
- ``reference/metrics.md``: every summary.json key, its unit and when it is null, read from the
  source of :func:`slcli.outputs.metrics.summarize`;
- ``reference/mcap.md``: the channels of ``log.mcap`` and their fields
  (:mod:`slcli.outputs.mcap.channels`);
- ``reference/cli.md``: ``slcli --help`` and ``slcli run --help`` as the installed CLI prints them;
- ``reference/exit-codes.md``: the exit codes of :mod:`slcli.errors`.

A page that cannot be generated fails the build: the reference never goes stale silently.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import re
import subprocess
import sys
import textwrap
import types
import typing
from collections.abc import Iterator, Mapping
from typing import Any

from mkdocs.structure.files import File, Files
from omegaconf import OmegaConf

from slcli import errors
from slcli.config import checks
from slcli.config.compose import compose_config
from slcli.config.schema import Config
from slcli.files import conf_dir
from slcli.outputs import metrics
from slcli.outputs.mcap import channels
from slcli.rules import Length, OneOf, Range

#: Unit of a key from its name's last part (the naming rule of the code: SI units in names).
UNITS = {
    "m": "m", "s": "s", "N": "N", "Nm": "N m", "kg": "kg", "deg": "deg", "rad": "rad",
    "radps": "rad/s", "mps": "m/s", "mps2": "m/s²", "hz": "Hz", "Hz": "Hz", "pct": "%",
    "us": "µs", "kgm2": "kg m²", "Nspm": "N s/m", "Npm": "N/m", "degps": "deg/s",
    "rad2": "rad²", "m2": "m²", "MB": "MB", "bytes": "bytes", "Nms": "N m s",
}  # fmt: skip

#: Config groups chosen with ``+group=option`` (not in the defaults list).
PLUS_GROUPS = ("study", "sweep", "experiment")
#: Groups documented as a whole node per option (the rest are the defaults' nodes only).
NODE_GROUPS = (
    "plant", "load_controller", "allocation", "quad_controller", "scenario", "sim", "logging",
    "terrain", "wind", "uncertainty", "fault", "study",
)  # fmt: skip

EXIT_MEANINGS = {
    "EXIT_OK": "the run finished with status `ok` (a sweep: the sweep itself completed, "
    "whatever its jobs did)",
    "EXIT_FAILED_RUN": "the run finished but diverged (a limit, or a NaN/inf state) or the "
    "allocation stayed infeasible; outputs written, `status` says which",
    "EXIT_CONFIG": "bad command line or configuration, checked before anything runs: one line "
    "naming the key, the value and what is allowed; also a run dir in use by another run",
    "EXIT_INTERNAL": "internal error (a bug: the traceback is kept)",
    "EXIT_OUTPUT": "the outputs could not be written (disk full, permission, read-only or bad "
    "path): one line with the path and the OS error",
    "EXIT_INTERRUPTED": "interrupted (SIGINT/SIGTERM in any phase; what is under its final "
    "name is complete)",
}


def unit_of(name: str) -> str:
    last = name.rsplit("_", 1)[-1] if "_" in name else ""
    return UNITS.get(last, "")


# ---------------------------------------------------------------------------------------------
# Config keys
# ---------------------------------------------------------------------------------------------


def describe_type(hint: Any) -> tuple[str, list[str]]:
    """(type as a reader says it, the allowed values it declares) of an annotation."""
    allowed: list[str] = []
    if typing.get_origin(hint) is typing.Annotated:
        hint, *extras = typing.get_args(hint)
        for rule in extras:
            if isinstance(rule, Range):
                allowed.append(rule.describe())
            elif isinstance(rule, OneOf):
                allowed.append("one of " + ", ".join(f"`{c}`" for c in rule.choices))
            elif isinstance(rule, Length):
                allowed.append(f"{rule.n} entries")
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any or hint is object:
        return "any", allowed
    if origin is typing.Literal:
        return "str", allowed + ["one of " + ", ".join(f"`{a}`" for a in args)]
    if origin in (typing.Union, types.UnionType):
        parts = [describe_type(a) for a in args if a is not type(None)]
        name = " or ".join(p[0] for p in parts)
        allowed += [a for p in parts for a in p[1]]
        if type(None) in args:
            name += " or null"
        return name, allowed
    if origin in (list, tuple) or str(origin).endswith("Sequence'>"):
        inner = [describe_type(a) for a in args if a is not Ellipsis]
        if origin is tuple and args and args[-1] is not Ellipsis:
            allowed.append(f"{len(args)} entries")
        entries = inner[0][0] if inner else "any"
        allowed += [f"each {a}" for p in inner[:1] for a in p[1]]
        return f"list of {entries}", allowed
    if dataclasses.is_dataclass(hint):
        return "mapping", allowed
    return getattr(hint, "__name__", str(hint)), allowed


def field_comments(cls: Any) -> dict[str, str]:
    """The trailing ``# ...`` comment of each field line of a class's source."""
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    found = {}
    for line in source.splitlines():
        match = re.match(r"\s+(\w+)\s*:[^#]*#\s*(.+)$", line)
        if match:
            found.setdefault(match[1], match[2].strip())
    return found


def show(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    text = str(value)
    return text if len(text) <= 60 else text[:57] + "..."


def config_rows(node: Mapping[str, Any], cls: Any, prefix: str) -> Iterator[list[str]]:
    """Rows (key, type, default, unit, allowed, note) of ``node`` declared by ``cls``."""
    declared, _ = checks._declared(cls)  # the very table the validation reads
    comments = field_comments(cls)
    for name, value in node.items():
        if name in checks.HYDRA_KEYS:
            continue
        key = f"{prefix}{name}"
        hint = declared.get(name, Any)
        if isinstance(value, Mapping) and "_target_" in value:
            target = checks._target_class(key, value["_target_"])
            yield [f"`{key}._target_`", "class", f"`{value['_target_']}`", "", "", ""]
            yield from config_rows(value, target, f"{key}.")
            continue
        bare = typing.get_args(hint)[0] if typing.get_origin(hint) is typing.Annotated else hint
        options = [a for a in typing.get_args(bare) if dataclasses.is_dataclass(a)]
        if isinstance(value, Mapping) and value and (dataclasses.is_dataclass(bare) or options):
            yield from config_rows(value, bare if dataclasses.is_dataclass(bare) else options[0],
                                   f"{key}.")  # fmt: skip
            continue
        kind, allowed = describe_type(hint)
        note = comments.get(name, "").replace("|", "\\|")
        yield [f"`{key}`", kind, f"`{show(value)}`", unit_of(name), "; ".join(allowed), note]


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell.replace("\n", " ") for cell in row) + " |" for row in rows]
    return "\n".join(lines)


CONFIG_HEADER = ["key", "type", "default", "unit", "allowed", "note"]


def group_options(group: str) -> list[str]:
    return sorted(p.stem for p in (conf_dir() / group).glob("*.yaml"))


def config_page() -> str:
    cfg = compose_config([])
    container = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(container, dict)
    parts = [
        "# Configuration keys",
        "",
        "Generated from the code at build time: the composed default config, read against the "
        "annotations of the schema dataclasses (`slcli.config.schema`) and of the plugin "
        "classes each `_target_` names, the same declarations `slcli run` validates every value "
        "against before it starts (`slcli.rules`, `slcli.config.checks`). A value outside "
        "*allowed* is one line `slcli: error: KEY=VALUE: ...`, exit 2. Units follow from the "
        "key's last part (`_m`, `_s`, `_N`, `_deg`, `_radps`, ...). Checks that span several "
        "keys (a stable time step, distinct attachment points, a run that fits in memory) run "
        "after these. An empty *allowed* cell on a number or a string means the class "
        "declares no rule in its annotation: either any value goes (a height offset, a free "
        "name) or the plugin checks it in its own constructor (the look-ahead windows, the DEM "
        "reader's `origin_crs`), with the same one-line error.",
        "",
        "## Defaults (`slcli run` with no override)",
        "",
        table(CONFIG_HEADER, list(config_rows(container, Config, ""))),
        "",
        "## Options of each config group",
        "",
        "Choose an option with `GROUP=OPTION` (`+GROUP=OPTION` for "
        + ", ".join(f"`{g}`" for g in PLUS_GROUPS)
        + "); the table lists that group's keys with the option chosen.",
    ]
    for group in NODE_GROUPS:
        parts += ["", f"### `{group}`", ""]
        for option in group_options(group):
            plus = "+" if group in PLUS_GROUPS else ""
            chosen = compose_config([f"{plus}{group}={option}"])
            node = OmegaConf.to_container(chosen[group], resolve=True)
            parts += [f"#### `{plus}{group}={option}`", ""]
            if not isinstance(node, dict) or not node:
                parts += ["No keys.", ""]
                continue
            rows = list(config_rows({group: node}, Config, ""))
            parts += [table(CONFIG_HEADER, rows), ""]
    for group in ("design", "sweep", "experiment"):
        plus = "+" if group in PLUS_GROUPS else ""
        names = ", ".join(f"`{plus}{group}={o}`" for o in group_options(group))
        parts += ["", f"### `{group}`", "", f"Presets of other keys: {names} (`conf/{group}/`)."]
    return "\n".join(parts) + "\n"


# ---------------------------------------------------------------------------------------------
# Summary metrics
# ---------------------------------------------------------------------------------------------


def _function_keys(function: Any) -> list[tuple[str, ast.expr | None]]:
    """The string keys (with value expressions) of the dicts ``function`` returns."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(function)))
    found: list[tuple[str, ast.expr | None]] = []
    module = sys.modules[function.__module__]
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                if isinstance(key, ast.Constant) and isinstance(key.value, str):
                    found.append((key.value, value))
                elif key is None and isinstance(value, ast.Call):
                    callee = getattr(module, ast.unparse(value.func), None)
                    if callee is not None:
                        found += _function_keys(callee)
        elif (
            isinstance(node, ast.Call)
            and ast.unparse(node.func) == "dict.fromkeys"
            and isinstance(node.args[0], ast.Name)
        ):
            found += [(k, None) for k in getattr(module, node.args[0].id)]
    return found


#: Null meanings shared by many keys.
NEVER = "never"
DIVERGED = "not finite: the run diverged to NaN/inf (`status` is then `diverged`)"
NO_FAULT = "the run has no fault, or the fault comes after the run's end"

#: What each summary key means and when it is null. The key set must be the one
#: ``summarize`` writes (checked at build time, both ways), so a new metric cannot go
#: undocumented and a removed one cannot linger here.
METRICS: dict[str, tuple[str, str]] = {
    "status": ("`ok`, `diverged`, `infeasible` or `interrupted`", NEVER),
    "status_reason": ("why the run ended as it did", NEVER),
    "scenario": ("`scenario.name`", NEVER),
    "n_quadrotors": ("team size", NEVER),
    "sim_time_s": ("simulated time (less than `scenario.duration_s` if the run stopped)", NEVER),
    "wall_time_s": (
        "wall time of the loop and the log, from the bound kernel on (a first run's compile "
        "is not counted)",
        NEVER,
    ),
    "realtime_factor": ("`sim_time_s / wall_time_s`", NEVER),
    "pos_err_rms_m": ("RMS of the load position error \\|p - p_des\\| over the log", DIVERGED),
    "pos_err_max_m": ("largest load position error", DIVERGED),
    "pos_err_final_m": ("load position error at the last log sample", DIVERGED),
    "att_err_rms_deg": ("RMS of the load attitude error (rotation angle of R^T R_des)", DIVERGED),
    "att_err_max_deg": ("largest load attitude error", DIVERGED),
    "att_err_final_deg": ("load attitude error at the last log sample", DIVERGED),
    "settling_time_s": (
        "earliest time after which the position error stays within `scenario.settling_tolerance_m`",
        "the run ends outside the tolerance: it never settles (`settled` is false)",
    ),
    "settled": (
        "the position error ends, and stays from `settling_time_s` on, in tolerance",
        NEVER,
    ),
    "separation_min_m": ("smallest distance between two quadrotors", DIVERGED),
    "separation_violation_max_pct": (
        "largest 100 max(0, d_s - d) / d_s over time and pairs (d_s: "
        "`allocation.safety_distance_m`)",
        DIVERGED,
    ),
    "cable_tension_min_N": ("smallest cable tension (0: a cable went slack)", DIVERGED),
    "cable_tension_max_N": ("largest cable tension", DIVERGED),
    "cable_slack_time_s": ("time during which at least one cable was slack", DIVERGED),
    "thrust_max_N": ("largest thrust of any quadrotor", DIVERGED),
    "thrust_ratio_max": ("largest thrust over the rotors' maximum (1: saturated)", DIVERGED),
    "qp_solves": ("allocation QPs solved (one per allocation period)", NEVER),
    "qp_failures": ("allocation periods whose QP was infeasible or failed numerically", NEVER),
    "qp_relaxed": ("allocation periods solved by the elastic (relaxed) QP", NEVER),
    "qp_solve_time_median_us": ("median wall time of one allocation", NEVER),
    "control_time_median_us": (
        "median wall time of one control period: load controller and allocation (eq. 12-22)",
        NEVER,
    ),
    "mpc_solve_time_median_us": (
        "median wall time of the MPC's share of one control period (reference preview, QP "
        "update and solve; for `allocation=mpc_forces` the whole period)",
        "the design has no MPC (`load_controller=mpc` or `allocation=mpc_forces`)",
    ),
    "agl_err_rms_m": ("RMS of the load's height above ground minus its target", DIVERGED),
    "agl_err_max_m": ("largest \\|height above ground - target\\|", DIVERGED),
    "clearance_min_load_m": ("closest approach of the load's lowest point to the ground", DIVERGED),
    "clearance_min_quad_m": ("closest approach of a quadrotor's c.g. to the ground", DIVERGED),
    "clearance_binding_periods": ("allocation periods with a clearance row at its margin", NEVER),
    "wind_speed_rms_mps": ("RMS of the wind speed at the load (0 in still air)", DIVERGED),
    "fault_time_s": ("time of the first fault", "the run has no fault"),
    "reconfigured_time_s": (
        "time of the last allocation rebuild for a smaller team",
        NO_FAULT + "; or no fault removed a vehicle (motor degradation) or was detected in time",
    ),
    "post_fault_pos_err_max_m": ("largest load position error from the first fault on", NO_FAULT),
    "post_fault_att_err_max_deg": ("largest load attitude error from the first fault on", NO_FAULT),
    "post_fault_separation_min_m": (
        "closest pair of the vehicles that stay in the team, after the fault",
        NO_FAULT + "; or fewer than two vehicles stay",
    ),
    "post_fault_tension_max_N": (
        "largest tension of the cables still attached, after the fault",
        NO_FAULT + "; or no cable stays attached",
    ),
    "fault_clearance_min_m": (
        "closest approach of a vehicle that left the team to the load box and to the others",
        NO_FAULT + "; or no fault removed a vehicle",
    ),
    "cable_force_final_N": (
        "world-frame cable force on the load at the end, [x, y, z] per cable",
        "an entry is null when not finite",
    ),  # fmt: skip
    "lqr_gain": (
        "the 6 x 12 LQR gain the load controller used (nested lists)",
        "the load controller is not an LQR, or the allocation plans the forces itself "
        "(`allocation=mpc_forces`)",
    ),  # fmt: skip
    "config_hash": ("hash of the resolved config's physics (equal configs, equal hashes)", NEVER),
}


def metrics_page() -> str:
    found = [name for name, _ in _function_keys(metrics.summarize)]
    if not found:
        raise RuntimeError("no summary keys found in slcli.outputs.metrics.summarize")
    keys = list(dict.fromkeys(found))
    undocumented = [k for k in keys if k not in METRICS]
    stale = [k for k in METRICS if k not in keys]
    if undocumented or stale:
        raise RuntimeError(
            f"docs/hooks.py METRICS out of step with summarize: undocumented {undocumented}, "
            f"no longer written {stale}"
        )
    rows = [[f"`{k}`", unit_of(k), *METRICS[k]] for k in keys]
    return "\n".join(
        [
            "# Summary metrics (`summary.json`)",
            "",
            "The keys are read from the source of `slcli.outputs.metrics.summarize` at build "
            "time; the build fails when a key is written but not described here, or described "
            "but no longer written. Every run writes every key (a sweep's `sweep_summary.csv` "
            "has one column each; an empty cell is a null). JSON has no NaN: a non-finite value "
            "becomes `null`, and a run that would end `ok` with one ends `diverged`, its "
            "`status_reason` naming the keys. A run whose outputs could not all be written adds "
            "`output_error`. Errors are measured against the desired trajectory.",
            "",
            table(["key", "unit", "meaning", "null when"], rows),
            "",
        ]
    )


# ---------------------------------------------------------------------------------------------
# MCAP channels
# ---------------------------------------------------------------------------------------------


def _message_rows(spec: channels.MessageSpec, prefix: str) -> Iterator[list[str]]:
    for field in spec.fields:
        if field.message is not None:
            yield [f"`{prefix}{field.name}[i]`", "repeated message", "", "one per element"]
            yield from _message_rows(field.message, f"{prefix}{field.name}[i].")
        elif field.repeated:
            yield [f"`{prefix}{field.name}`", "repeated double", unit_of(field.name), ""]
        else:
            yield [f"`{prefix}{field.name}`", "double", unit_of(field.name), ""]


def mcap_page() -> str:
    source = inspect.getsource(channels.sample_channels)
    topics = re.findall(r'\("(/\w+)", (\w+),', source)
    if not topics:
        raise RuntimeError("no topics found in slcli.outputs.mcap.channels.sample_channels")
    parts = [
        "# MCAP channels (`log.mcap`)",
        "",
        "Generated from `slcli.outputs.mcap.channels` at build time. Every time-series channel "
        "is protobuf, schema `slcli.<Message>`, one message per log sample (`/allocation`: one "
        "per allocation period); `/wind` is there only in runs with wind. Beside them the 3D "
        "scene: `/scene` (`foxglove.SceneUpdate`) and `/tf` (`foxglove.FrameTransforms`), and "
        "the resolved config as metadata. Foxglove plot paths look like `/load.position_x_m` "
        "or `/quadrotors.quadrotors[0].cable_tension_N`.",
    ]
    for topic, spec_name in topics:
        spec = getattr(channels, spec_name)
        parts += ["", f"## `{topic}` (`{spec.full_name}`)", ""]
        parts.append(table(["field", "type", "unit", "note"], list(_message_rows(spec, ""))))
    return "\n".join(parts) + "\n"


# ---------------------------------------------------------------------------------------------
# CLI and exit codes
# ---------------------------------------------------------------------------------------------


def cli_output(*args: str) -> str:
    done = subprocess.run(
        [sys.executable, "-m", "slcli", *args], capture_output=True, text=True, timeout=300
    )
    if done.returncode != 0:
        raise RuntimeError(f"slcli {' '.join(args)} exited {done.returncode}: {done.stderr}")
    return done.stdout.rstrip()


def cli_page() -> str:
    parts = ["# Command line", "", "Generated at build time by running the CLI.", ""]
    for args in (("--help",), ("--version",), ("run", "--help")):
        parts += [f"## `slcli {' '.join(args)}`", "", "```text", cli_output(*args), "```", ""]
    return "\n".join(parts)


def exit_codes_page() -> str:
    codes = {n: v for n, v in vars(errors).items() if n.startswith("EXIT_")}
    missing = set(codes) - set(EXIT_MEANINGS)
    if missing:
        raise RuntimeError(f"exit codes without a meaning in docs/hooks.py: {sorted(missing)}")
    rows = [[f"`{v}`", f"`slcli.errors.{n}`", EXIT_MEANINGS[n]] for n, v in codes.items()]
    return "\n".join(
        [
            "# Exit codes",
            "",
            "Every command, from `slcli.errors`.",
            "",
            table(["code", "constant", "meaning"], rows),
            "",
        ]  # fmt: skip
    )


PAGES = {
    "reference/config.md": config_page,
    "reference/metrics.md": metrics_page,
    "reference/mcap.md": mcap_page,
    "reference/cli.md": cli_page,
    "reference/exit-codes.md": exit_codes_page,
}


def on_files(files: Files, config: Any) -> Files:
    """Add the generated reference pages to the site."""
    for uri, page in PAGES.items():
        files.append(File.generated(config, uri, content=page()))
    return files


if __name__ == "__main__":  # print one page: python docs/hooks.py reference/config.md
    print(PAGES[sys.argv[1]]())
