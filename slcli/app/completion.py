"""Shell completion of ``slcli``: ``slcli completion bash|zsh`` prints a script; its function asks
``slcli completion query LINE WORD`` for the candidates of the word under the cursor.

Config groups (``scenario=``), their options (``scenario=hover``) and keys
(``scenario.duration_s=``) come from Hydra's own completion (its ``CompletionPlugin``) over the
composed config tree, so a user's ``--config-dir`` tree and the groups chosen earlier on the line
count; commands and the own keys of the commands come from :data:`slcli.app.usage.USAGE`.
"""

from __future__ import annotations

import contextlib
import re
from typing import TYPE_CHECKING

from slcli.app.completion_scripts import SCRIPTS, SHELLS
from slcli.app.usage import COMMANDS, USAGE
from slcli.errors import ConfigError, fail
from slcli.files import conf_dir

if TYPE_CHECKING:
    from hydra.core.config_loader import ConfigLoader


#: Commands whose further arguments are config overrides (Hydra's completion applies).
COMPOSING = ("run", "analyze", "report", "bench", "feasibility")


def own_keys(command: str) -> dict[str, list[str]]:
    """The ``key=`` arguments :data:`USAGE` shows for ``command``, each with its values when
    USAGE lists them as words (``format=csv|parquet|npz``), not placeholders or defaults."""
    keys: dict[str, list[str]] = {}
    for line in USAGE.splitlines():
        if not line.startswith(f"  {command} "):
            continue
        for key, value in re.findall(r"\[(\w+)=([^\]\s]*)", line):
            if key != "key":  # the [key=value ...] of the overrides
                words = value.split("|")
                keys[key] = words if all(re.fullmatch(r"[a-z][a-z_]*", w) for w in words) else []
    return keys


def _run_flags() -> list[str]:
    """The long flags of ``slcli run`` and ``analyze``: Hydra's own, and ``--config-dir``."""
    from hydra._internal.utils import get_args_parser  # lazy: a command completes without Hydra

    flags = [
        flag
        for action in get_args_parser()._actions
        for flag in action.option_strings
        if flag.startswith("--") and flag not in ("--config-path", "--config-name")
    ]
    return [*flags, "--config-dir"]


def _config_candidates(overrides: list[str], word: str) -> list[str]:
    """Hydra's completion of ``word`` after ``overrides``: groups, options and keys."""
    from hydra._internal.core_plugins.bash_completion import BashCompletion  # lazy: as above
    from hydra._internal.hydra import Hydra  # lazy: as above
    from hydra._internal.utils import create_automatic_config_search_path  # lazy: as above
    from hydra.core.global_hydra import GlobalHydra  # lazy: as above

    from slcli.app.hydra_app import TASK_NAME, split_config_dir  # lazy: as above
    from slcli.config.compose import user_config_dir  # lazy: as above
    from slcli.config.registration import register_configs  # lazy: as above

    try:
        overrides, user_dir = split_config_dir(overrides)
    except ConfigError:  # a --config-dir still being typed
        return []
    register_configs()
    with user_config_dir(user_dir):
        search_path = create_automatic_config_search_path(None, None, str(conf_dir()))
        app = Hydra.create_main_hydra2(task_name=TASK_NAME, config_search_path=search_path)
        try:
            line = " ".join([*overrides, word])
            found = BashCompletion(app.config_loader)._query(config_name="config", line=line)
            return [_group_suffix(app.config_loader, c) for c in found]
        finally:
            GlobalHydra.instance().clear()


def _group_suffix(loader: ConfigLoader, candidate: str) -> str:
    """``terrain=`` for a group Hydra names bare (it has configs and a sub-folder, here
    ``terrain/maps``), ``hydra/`` for one that holds groups only."""
    from hydra.core.object_type import ObjectType  # lazy: as above

    if any(mark in candidate for mark in "=./"):
        return candidate
    group = candidate.lstrip("+~")
    configs = loader.get_group_options(group, results_filter=ObjectType.CONFIG)
    return f"{candidate}=" if configs else f"{candidate}/"


def candidates(line: str) -> list[str]:
    """Every completion of the last word of ``line`` (the command line up to the cursor)."""
    words = line.split()
    word = "" if not line or line[-1].isspace() else words.pop()
    args = words[1:]  # after the program's name
    if not args:
        return [c for c in [*COMMANDS, "--help", "--version"] if c.startswith(word)]
    command, rest = args[0], args[1:]
    if command == "completion":
        return [s for s in SHELLS if s.startswith(word)] if not rest else []
    if word.startswith("-"):
        flags = _run_flags() if command in ("run", "analyze") else ["--help"]
        if command == "report":
            flags.append("--config-dir")
        return [f for f in flags if f.startswith(word)]
    if not rest and f"  {command} RUN_DIR" in USAGE:
        return []  # the shell completes the RUN_DIR's name
    found = []
    for key, values in own_keys(command).items():
        found += [f"{key}={v}" for v in values] if word.startswith(f"{key}=") else [f"{key}="]
    if command in COMPOSING:
        found += _config_candidates(rest, word)
    return sorted({c for c in found if c.startswith(word)})


def shell_reply(line: str, shell_word: str | None = None) -> list[str]:
    """The candidates as the shell takes them: trimmed to the word the shell splits off (bash
    splits at ``=``; None: the whole word), a finished one followed by a space."""
    words = line.split()
    word = "" if not line or line[-1].isspace() else words[-1]
    cut = 0 if shell_word is None or not word.endswith(shell_word) else len(word) - len(shell_word)
    return [c[cut:] if c.endswith(("=", ".", "/")) else f"{c[cut:]} " for c in candidates(line)]


def completion_command(args: list[str]) -> int:
    """``slcli completion bash|zsh`` (the script) or ``completion query LINE [WORD]``."""
    if len(args) == 1 and args[0] in SCRIPTS:
        print(SCRIPTS[args[0]], end="")
        return 0
    if args and args[0] == "query" and len(args) in (2, 3):
        line = args[1]
        shell_word = args[2] if len(args) == 3 else None
        with contextlib.suppress(Exception, SystemExit):  # a line Hydra cannot read: none
            print("\n".join(shell_reply(line, shell_word)))
        return 0
    shown = " ".join(args) or "nothing"
    return fail(
        f'completion {shown}: allowed: {" | ".join(SHELLS)} (eval "$(slcli completion bash)")'
    )
