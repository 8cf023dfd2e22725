"""The scripts ``slcli completion bash|zsh`` prints, and Hydra's spelling of that command
(``slcli run --shell-completion install=bash``); the candidates come from
:mod:`slcli.app.completion`."""

from __future__ import annotations

from slcli.errors import fail

SHELLS = ("bash", "zsh")

# The word bash hands the function ends at the last COMP_WORDBREAKS character (``=`` and ``:``
# among them); the query gets it to trim the candidates to it, and the line up to the cursor to
# see the whole word. The user's COMP_WORDBREAKS stay as they are.
_BASH = r"""_slcli_complete() {
    local IFS=$'\n'
    COMPREPLY=($(slcli completion query \
        "${COMP_LINE:0:COMP_POINT}" "${COMP_WORDS[COMP_CWORD]}" 2>/dev/null))
}
complete -o nospace -o default -F _slcli_complete slcli
"""

# A candidate still being typed (a group ``scenario=``, a node ``scenario.``) gets no space after
# it; the query marks the finished ones with a trailing space. No candidate: file names (RUN_DIR,
# out=FILE).
_ZSH = r"""#compdef slcli
_slcli() {
    local -a candidates finished open
    candidates=(${(f)"$(slcli completion query \
        "${(j: :)words[1,CURRENT]}" "${words[CURRENT]}" 2>/dev/null)"})
    finished=(${${(M)candidates:#* }% })
    open=(${candidates:#* })
    (( ${#finished} )) && compadd -Q -- $finished
    (( ${#open} )) && compadd -Q -S '' -- $open
    (( ${#candidates} )) || { compset -P '*='; _files }
}
compdef _slcli slcli
"""

SCRIPTS = {"bash": _BASH, "zsh": _ZSH}
UNINSTALL = {"bash": "complete -r slcli\n", "zsh": "compdef -d slcli\n"}


def shell_completion_flag(args: list[str]) -> int:
    """``slcli run --shell-completion install=bash|zsh`` (Hydra's spelling, which its
    ``--hydra-help`` shows): the script of ``slcli completion``; ``uninstall=`` removes it."""
    for arg in args:
        action, _, shell = arg.partition("=")
        if action in ("install", "uninstall") and shell in SCRIPTS:
            print((SCRIPTS if action == "install" else UNINSTALL)[shell], end="")
            return 0
    given = " ".join(a for a in args if not a.startswith("-")) or "nothing"
    return fail(
        f"--shell-completion {given}: allowed: install=bash, install=zsh, uninstall=bash,"
        ' uninstall=zsh (or eval "$(slcli completion bash)")'
    )
