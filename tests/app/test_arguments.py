"""The key=value arguments of ``slcli report`` and ``slcli feasibility`` (in-process: a bad
argument is refused before any config is composed or any run starts; each case puts an argument
that is no valid override beside it, so a parser that let it through fails at composition
instead of starting a report)."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from slcli.app.feasibility import feasibility_command
from slcli.app.report import report_command


@pytest.mark.parametrize(
    ("command", "args", "message"),
    [
        (report_command, ["foo", "out=x"], "'foo': slcli report takes out=DIR and key=value"),
        (report_command, ["out=", "bar"], "'out=': slcli report takes out=DIR and key=value"),
        (feasibility_command, ["bar"], "'bar': slcli feasibility takes key=value arguments"),
        (feasibility_command, ["step_deg=-1", "bar"], "step_deg=-1: must be a finite number > 0"),
        (feasibility_command, ["bar", "step_deg=-1"], "'bar': slcli feasibility takes key=value"),
    ],
)
def test_an_argument_without_a_value_is_refused_with_exit_2_in_order(
    command: Callable[[list[str]], int],
    args: list[str],
    message: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert command(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"slcli: error: {message}"), err
