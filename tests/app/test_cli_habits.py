"""The CLI habits a user expects, end to end with real ``slcli`` processes: shell completion
(run in a real bash), help generated from the config tree, the nearest known name for a typo,
and ``--cfg`` checked as a run is checked."""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from slcli.files import conf_dir
from tests.conftest import run_slcli

BIN = Path(sys.executable).parent  # the environment's ``slcli`` console script


def slcli_in(cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """``slcli ARGS`` as a process started in ``cwd`` (a run or sweep dir lands there)."""
    with contextlib.chdir(cwd):
        return run_slcli(*args)


def one_error_line(result: subprocess.CompletedProcess[str]) -> str:
    """The one ``slcli: error:`` line of a run that exits 2, checked to be all of stderr."""
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, result.stderr
    assert lines[0].startswith("slcli: error: ")
    return lines[0].removeprefix("slcli: error: ")


def bash_words(line: str) -> list[str]:
    """COMP_WORDS as bash splits ``line`` with its default COMP_WORDBREAKS (``=`` is a word of
    its own), the word under the cursor last (empty after a space)."""
    words = [w for token in line.split() for w in re.split(r"(=)", token) if w]
    return [*words, ""] if line.endswith(" ") else words


def complete_in_bash(lines: list[str], *, split_at_equals: bool = True) -> list[list[str]]:
    """COMPREPLY of ``slcli completion bash``'s function for each command line (the cursor at
    its end), in one real bash: the script sourced, COMP_LINE, COMP_POINT, COMP_WORDS and
    COMP_CWORD set as bash sets them (zsh's bashcompinit splits at spaces only)."""
    calls = []
    for line in lines:
        words = bash_words(line) if split_at_equals else [*line.split(), *[""][: line[-1:] == " "]]
        quoted = " ".join(f"'{w}'" for w in words)
        calls.append(
            f"COMP_LINE='{line}'; COMP_POINT=${{#COMP_LINE}}; COMP_WORDS=({quoted});"
            f" COMP_CWORD={len(words) - 1}; _slcli_complete;"
            ' (( ${#COMPREPLY[@]} )) && printf "<%s>" "${COMPREPLY[@]}"; echo'
        )
    script = 'eval "$(slcli completion bash)"\n' + "\n".join(calls)
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}"}
    result = subprocess.run(
        ["bash", "-c", script], capture_output=True, text=True, env=env, timeout=600
    )
    assert result.returncode == 0, result.stderr
    replies = result.stdout.splitlines()
    assert len(replies) == len(lines), result.stdout
    return [re.findall(r"<([^>]*)>", reply) for reply in replies]


def options(group: str) -> list[str]:
    """The options of a config group: its files in the shipped config tree."""
    return sorted(path.stem for path in (conf_dir() / group).glob("*.yaml"))


SCENARIOS = options("scenario")


def test_bash_completes_commands_groups_options_and_keys() -> None:
    lines = [
        "slcli ",
        "slcli run scenario=nom",
        "slcli run scenario=",
        "slcli run scenario.dur",
        "slcli run pla",
        "slcli run -m plant=",
        "slcli run scenario=hover plant.quadrotor.ma",
        "slcli run +sw",
        "slcli run --hydra-h",
        "slcli export results/x format=",
        "slcli render ",
    ]
    replies = dict(zip(lines, complete_in_bash(lines), strict=True))
    assert {"run ", "analyze ", "render ", "export ", "completion "} <= set(replies["slcli "])
    assert replies["slcli run scenario=nom"] == ["nominal "]  # bash's word: after the "="
    assert replies["slcli run scenario="] == [f"={name} " for name in SCENARIOS]
    assert replies["slcli run scenario.dur"] == ["scenario.duration_s="]  # a key: no space
    assert replies["slcli run pla"] == ["plant.", "plant="]
    assert replies["slcli run -m plant="] == [f"={name} " for name in options("plant")]
    assert replies["slcli run scenario=hover plant.quadrotor.ma"] == ["plant.quadrotor.mass_kg="]
    assert replies["slcli run +sw"] == ["+sweep="]
    assert replies["slcli run --hydra-h"] == ["--hydra-help "]
    assert replies["slcli export results/x format="] == ["=csv ", "=npz ", "=parquet "]
    assert replies["slcli render "] == []  # none: bash completes the RUN_DIR's file name


def test_whole_words_as_zsh_hands_them_and_the_zsh_script() -> None:
    """The suite does not need zsh: the zsh script is checked as text, and the query it makes
    (whole words, ``=`` included) is run through the bash function with zsh's words."""
    lines = ["slcli run scenario=nom", "slcli analyze load_controller="]
    replies = complete_in_bash(lines, split_at_equals=False)
    controllers = [f"load_controller={name} " for name in options("load_controller")]
    assert replies == [["scenario=nominal "], controllers]
    script = slcli_in(Path.cwd(), "completion", "zsh")
    assert script.returncode == 0 and script.stdout.startswith("#compdef slcli\n")
    assert 'slcli completion query \\\n        "${(j: :)words[1,CURRENT]}"' in script.stdout
    assert script.stdout.rstrip().endswith("compdef _slcli slcli")


def test_run_shell_completion_flag_prints_the_script(tmp_path: Path) -> None:
    bash = slcli_in(tmp_path, "completion", "bash")
    assert (
        bash.returncode == 0 and "complete -o nospace -o default -F _slcli_complete" in bash.stdout
    )
    hydra_spelling = slcli_in(tmp_path, "run", "--shell-completion", "install=bash")
    assert hydra_spelling.returncode == 0 and hydra_spelling.stdout == bash.stdout
    assert one_error_line(slcli_in(tmp_path, "run", "-sc", "install=fish")).startswith(
        "--shell-completion install=fish: allowed: install=bash, install=zsh"
    )
    assert one_error_line(slcli_in(tmp_path, "completion", "fish")).startswith(
        "completion fish: allowed: bash | zsh"
    )


def test_help_speaks_slcli_and_lists_every_scenario(tmp_path: Path) -> None:
    top = slcli_in(tmp_path, "--help")
    listed = re.search(r"^scenarios: (.*)$", top.stdout, re.MULTILINE)
    assert top.returncode == 0 and listed is not None
    assert listed.group(1).split(", ") == SCENARIOS
    assert "completion bash|zsh" in top.stdout
    run_help = slcli_in(tmp_path, "run", "--help")
    assert run_help.returncode == 0 and run_help.stdout.startswith("slcli run|analyze [-m] ")
    assert "hydra_app" not in run_help.stdout and "powered by Hydra" not in run_help.stdout
    assert "scenario: " + ", ".join(SCENARIOS) in run_help.stdout  # Hydra's group list
    hydra_help = slcli_in(tmp_path, "run", "--hydra-help")
    assert hydra_help.returncode == 0 and hydra_help.stderr == ""
    assert "slcli-run" not in hydra_help.stdout and "fish" not in hydra_help.stdout.lower()
    assert 'eval "$(slcli completion bash)"' in hydra_help.stdout


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            "scenario.duraton_s=10",
            "scenario.duraton_s: Key 'duraton_s' not in 'ScenarioConfig'; did you mean"
            " scenario.duration_s?",
        ),
        (
            "+scenario.duraton_s=10",
            "scenario.duraton_s=10: unknown key of ScenarioConfig; did you mean"
            " scenario.duration_s?",
        ),
        (
            "plant.quadrotor.mas_kg=1",
            "plant.quadrotor.mas_kg: Key 'mas_kg' not in 'QuadrotorConfig'; did you mean"
            " plant.quadrotor.mass_kg?",
        ),
        ("scenari=hover", "scenari: Key 'scenari' not in 'Config'; did you mean scenario?"),
        (
            "scenario=nomnal",
            "scenario=nomnal: no such config in group scenario; did you mean scenario=nominal?",
        ),
        (
            "+sweep=attitude_limit",
            "sweep=attitude_limit: no such config in group sweep; did you mean"
            " sweep=attitude_limits?",
        ),
    ],
)
def test_a_wrong_name_answers_with_the_nearest_known(
    tmp_path: Path, override: str, message: str
) -> None:
    assert one_error_line(slcli_in(tmp_path, "run", override)) == message
    assert not (tmp_path / "results").exists()


def test_cfg_job_is_checked_as_the_run_is(tmp_path: Path) -> None:
    run = one_error_line(slcli_in(tmp_path, "run", "sim.dt_s=0.01"))
    assert run.startswith("sim.dt_s=0.01: must be <= ")
    assert one_error_line(slcli_in(tmp_path, "run", "sim.dt_s=0.01", "--cfg", "job")) == run
    shown = slcli_in(tmp_path, "run", "scenario=hover", "--cfg", "job")
    assert shown.returncode == 0 and "name: hover" in shown.stdout, shown.stderr


@pytest.mark.parametrize("swept", [("-m", "a=1,2"), ("scenario.duration_s=1,2",)])
def test_a_sweep_with_cfg_is_a_clear_exit_2(tmp_path: Path, swept: tuple[str, ...]) -> None:
    message = one_error_line(slcli_in(tmp_path, "run", *swept, "--cfg", "job"))
    assert message.startswith("--cfg and --info show one run's config and a sweep has many")
    assert not (tmp_path / "results").exists()
