"""Figures drawn by the forked helpers of a single run: the same PNGs as drawn
in-process, errors reported as the run's own, nothing left behind when the run stops them."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import pytest

from slcli.errors import OutputError
from slcli.outputs.figures.workers import FIGURES, SHARES, FigureWorkers, draw_figures

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the helpers are Linux-only")


def test_shares_cover_every_figure_once() -> None:
    assert sorted(name for share in SHARES for name in share) == sorted(FIGURES)


def test_helpers_write_the_same_pngs_as_the_run(make_runlog: Any, tmp_path: Path) -> None:
    log = make_runlog(3, 3.0)
    draw_figures(log, tmp_path / "here")
    with FigureWorkers() as workers:
        assert workers.draw(log, tmp_path / "helpers")
        workers.wait()
    here = sorted(p.name for p in (tmp_path / "here").iterdir())
    assert here == sorted(p.name for p in (tmp_path / "helpers").iterdir())
    assert len(here) == 4  # no terrain in this log
    for name in here:  # same code, same fonts: byte for byte
        assert (tmp_path / "here" / name).read_bytes() == (tmp_path / "helpers" / name).read_bytes()


def test_a_figure_that_cannot_be_written_is_the_run_s_output_error(
    make_runlog: Any, tmp_path: Path
) -> None:
    blocked = tmp_path / "figures"
    blocked.write_text("a file where the folder should be")
    with FigureWorkers() as workers, pytest.raises(OutputError) as caught:
        workers.draw(make_runlog(3, 1.0), blocked)
        workers.wait()
    assert str(blocked) in str(caught.value)


def test_a_run_that_draws_nothing_stops_its_helper(alive: Any) -> None:
    with FigureWorkers() as workers:
        pid = workers._pid
    assert not alive(pid)


def test_an_error_while_drawing_stops_both_drawers_and_drops_their_parts(
    make_runlog: Any, alive: Any, tmp_path: Path
) -> None:
    out = tmp_path / "figures"
    with pytest.raises(KeyboardInterrupt), FigureWorkers() as workers:
        pid = workers._pid
        workers.draw(make_runlog(3, 30.0), out)
        while not list(out.glob(".*.part")):  # a PNG is being written
            pass
        raise KeyboardInterrupt  # what a signal in the run raises while it writes
    assert not alive(pid)
    # the second drawer (same group) is stopped too: left running it would go on writing its
    # share of the figures (SIGKILL lands within ms, even on a loaded machine: 1 s is ample)
    written = sorted(out.glob("*.png"))
    time.sleep(1.0)
    assert sorted(out.glob("*.png")) == written
    assert _running_in_group(pid) == []
    assert not list(out.glob(".*.part"))


def _running_in_group(pgid: int) -> list[int]:
    """Processes of group ``pgid`` that are not zombies (Linux /proc)."""
    running = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            running.append(int(stat.parent.name))
    return running
