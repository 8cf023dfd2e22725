"""``slcli render`` of a real ``quad_failure`` run (20 s: the vehicle is lost at 10 s), end to end
with real subprocesses: the MP4 reads back with one frame per 1/20 s of the run, and the run dir
is otherwise unchanged."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import imageio_ffmpeg
import pytest


@pytest.mark.slow
def test_render_of_a_quad_failure_run(slcli: Any, tmp_path: Path) -> None:
    run_dir = tmp_path / "qf"
    run = slcli(
        "run", "scenario=quad_failure", "scenario.duration_s=20", "logging.figures=false",
        "logging.table=false",
        "sim.progress=false", f"hydra.run.dir={run_dir}",
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    before = sorted(p.name for p in run_dir.iterdir())
    assert "foxglove_layout.json" in before
    result = slcli("render", str(run_dir), timeout=600)
    assert result.returncode == 0, result.stderr
    assert f"wrote {run_dir / 'video.mp4'} (401 frames at 20 fps)" in result.stdout
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(run_dir / "video.mp4"))
    assert frames == 401 and seconds == pytest.approx(20.05, abs=0.01)
    assert sorted(p.name for p in run_dir.iterdir()) == sorted([*before, "video.mp4"])
