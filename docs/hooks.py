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
        "after these.",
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
    for group in ("sweep", "experiment"):
        names = ", ".join(f"`+{group}={o}`" for o in group_options(group))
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


def null_when(value: ast.expr) -> str:
    """When a summary value is null: the ``None`` branches its expression has, else only when
    it is not finite (a diverged run)."""
    conditions = []
    for node in ast.walk(value):
        if isinstance(node, ast.IfExp):
            test = ast.unparse(node.test)
            if isinstance(node.body, ast.Constant) and node.body.value is None:
                conditions.append(f"`{test}`")
            elif isinstance(node.orelse, ast.Constant) and node.orelse.value is None:
                conditions.append(f"not `{test}`")
    return " or ".join(conditions) or "not finite"


def metrics_page() -> str:
    found = _function_keys(metrics.summarize)
    without_fault = {name for name, value in found if value is None}
    seen: dict[str, list[str]] = {}
    for name, value in found:
        if name in seen or value is None:
            continue
        when = null_when(value)
        if name in without_fault:
            when = f"the run has no fault; {when}"
        seen[name] = [f"`{name}`", unit_of(name), when]
    if not seen:
        raise RuntimeError("no summary keys found in slcli.outputs.metrics.summarize")
    return "\n".join(
        [
            "# Summary metrics (`summary.json`)",
            "",
            "Generated from the source of `slcli.outputs.metrics.summarize` at build time. "
            "Every run writes these keys (a sweep's `sweep_summary.csv` has one column each). "
            "JSON has no NaN: a non-finite value becomes `null`, and a run that would end `ok` "
            "with one ends `diverged`, its `status_reason` naming the keys. A run whose outputs "
            "could not all be written adds `output_error`.",
            "",
            table(["key", "unit", "null when"], list(seen.values())),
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
    for args in (("--help",), ("run", "--help")):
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
