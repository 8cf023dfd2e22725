"""``slcli render``: the replay read back from log.mcap alone, and the MP4/GIF files read back
(frame count, size, the load where the camera's projection puts it, a lost vehicle in red)."""

from __future__ import annotations

import signal
from dataclasses import replace
from pathlib import Path
from typing import Any

import imageio_ffmpeg
import numpy as np
import pytest
from mpl_toolkits.mplot3d import proj3d
from PIL import Image

from slcli.outputs.figures.animation import (
    DPI,
    GIF_DPI,
    SIZE_IN,
    TRACK_VIEW_M,
    Animator,
    Frames,
    views,
)
from slcli.outputs.figures.animation import frame_count as expected_frames
from slcli.outputs.mcap import write_run_mcap
from slcli.outputs.mcap.replay import Replay, read_replay
from slcli.scenario.faults import FaultEvent
from slcli.scenario.terrain.surfaces import AnalyticTerrain
from slcli.sim.runlog import RunLog
from slcli.sim.terrain_guard import TerrainSetup

FAULT_S = 1.0
LOST = 1
RUN = {"status": "ok", "status_reason": "", "scenario": "synthetic", "config_hash": "0" * 16}


def _faulty_log(make_runlog: Any) -> RunLog:
    """The synthetic 2-s run of 3 quadrotors with offset quadrotor attachment points; quadrotor 1
    lets its cable go at FAULT_S and falls to the ground."""
    log = make_runlog(n=3, duration_s=2.0, rate_hz=100.0)
    log.quad_attachment_m = np.array([[0.02, -0.01, -0.05], [0.0, 0.03, -0.04], [0.0, 0.0, 0.0]])
    after = log.t_s >= FAULT_S
    log.cable_tension_N[after, LOST] = 0.0
    fall = np.clip(log.t_s[after] - FAULT_S, 0.0, None)
    log.quad_position_m[after, LOST, 2] = np.maximum(
        log.quad_position_m[after, LOST, 2] - 4.9 * fall**2, 0.0
    )
    log.faults = (FaultEvent("quad_loss", LOST, FAULT_S),)
    return log


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory, make_runlog: Any) -> tuple[Path, RunLog]:
    log = _faulty_log(make_runlog)
    folder = tmp_path_factory.mktemp("run")
    write_run_mcap(folder / "log.mcap", log, config_yaml="{}\n", run_metadata=RUN)
    return folder, log


def test_replay_recovers_the_geometry_and_the_fault(run: tuple[Path, RunLog]) -> None:
    """From the log alone: the load box and attachment points, the quadrotor attachment points
    (from the scene's cable ends), the rotor arm, the exact release time, the lost vehicle."""
    folder, log = run
    replay = read_replay(folder / "log.mcap")
    np.testing.assert_array_equal(replay.t_s, log.t_s)
    np.testing.assert_array_equal(replay.load_position_m, log.load_position_m)
    np.testing.assert_array_equal(replay.quad_position_m, log.quad_position_m)
    np.testing.assert_array_equal(replay.load_size_m, log.load_size_m)
    np.testing.assert_array_equal(replay.load_attachment_m, log.load_attachment_m)
    np.testing.assert_allclose(replay.quad_attachment_m, log.quad_attachment_m, atol=1e-12)
    assert replay.rotor_arm_m == log.rotor_arm_m
    assert replay.cable_gone_s.tolist() == [np.inf, FAULT_S, np.inf]
    assert replay.lost.tolist() == [False, True, False]
    assert (replay.scenario, replay.status) == ("synthetic", "ok")
    assert replay.terrain is None


def test_replay_reads_the_terrain_mesh_on_the_surface(make_runlog: Any, tmp_path: Path) -> None:
    """A terrain run's replay has the /terrain mesh: vertices on the surface (z = h(x, y)),
    triangles indexing them; a followed view clips the mesh to its window."""
    log = make_runlog(n=3, duration_s=2.0, rate_hz=100.0)
    surface = AnalyticTerrain(hills=[{"center_m": [1.0, 0.5], "height_m": 0.6, "width_m": [2, 3]}])
    log.terrain = TerrainSetup(surface, 1.0, 0.3, 0.05, log.load_size_m)
    write_run_mcap(tmp_path / "log.mcap", log, config_yaml="{}\n", run_metadata=RUN)
    mesh = read_replay(tmp_path / "log.mcap").terrain
    assert mesh is not None and mesh.triangles.shape[1] == 3 and len(mesh.triangles) > 100
    x, y, z = mesh.vertices_m.T
    np.testing.assert_allclose(z, surface.height(x, y), atol=1e-12)
    assert mesh.triangles.min() == 0 and mesh.triangles.max() == len(x) - 1


def _travelling(replay: Replay, distance_m: float) -> Replay:
    """The replay with everything shifted along +x by up to ``distance_m`` over the run."""
    shift = np.zeros((replay.t_s.size, 3))
    shift[:, 0] = distance_m * replay.t_s / replay.t_s[-1]
    return replace(
        replay,
        load_position_m=replay.load_position_m + shift,
        desired_position_m=replay.desired_position_m + shift,
        quad_position_m=replay.quad_position_m + shift[:, None, :],
    )


def test_a_long_run_is_followed_by_a_window_in_steps(run: tuple[Path, RunLog]) -> None:
    """A run that fits FIXED_VIEW_M is one view holding every body at every sample; a 100-m run
    is followed by TRACK_VIEW_M windows, each holding the load from its first frame until the
    next window starts."""
    replay = read_replay(run[0] / "log.mcap")
    frames = Frames.of(replay.t_s, 20.0, 1.0)
    ((first, lo, hi),) = views(replay, frames)
    points = np.concatenate([replay.load_position_m, replay.quad_position_m.reshape(-1, 3)])
    assert first == 0 and np.all(points >= lo) and np.all(points <= hi)
    far = _travelling(replay, 100.0)
    steps = views(far, frames)
    assert 5 <= len(steps) <= 20
    starts = [k for k, _, _ in steps] + [frames.t_s.size]
    for (k, lo, hi), stop in zip(steps, starts[1:], strict=True):
        np.testing.assert_allclose(hi[:2] - lo[:2], TRACK_VIEW_M)
        load = far.load_position_m[frames.samples[k:stop]]
        assert np.all((load >= lo) & (load <= hi)), k


def test_frames_sample_the_run_at_speed_over_fps() -> None:
    t_s = np.arange(201) / 100.0
    frames = Frames.of(t_s, fps=5.0, speed=2.0)
    assert frames.t_s.tolist() == pytest.approx([0.0, 0.4, 0.8, 1.2, 1.6, 2.0])
    np.testing.assert_array_equal(frames.samples, [0, 40, 80, 120, 160, 200])
    assert expected_frames(2.0, 20.0, 1.0) == 41 and expected_frames(60.0, 20.0, 1.0) == 1201


def _mp4_frames(path: Path) -> tuple[dict[str, Any], list[np.ndarray]]:
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader]
    return meta, frames


#: The load box's face colour (tan at alpha 0.95 on white), with room for the video's coding.
TAN = np.array([212, 184, 146])
RED = np.array([214, 39, 40])


def _pixels_like(frame: np.ndarray, rgb: np.ndarray, tolerance: int = 28) -> np.ndarray:
    """(rows, cols) of the pixels within ``tolerance`` of ``rgb`` in every channel."""
    close = np.all(np.abs(frame.astype(int) - rgb) <= tolerance, axis=2)
    return np.argwhere(close)


def _load_pixel(replay: Replay, k: int, fps: float, speed: float) -> np.ndarray:
    """(row, col) where the camera of the animation projects the load centre at frame k."""
    frames = Frames.of(replay.t_s, fps, speed)
    animator = Animator(replay, frames, DPI, speed)
    animator.set_view(*views(replay, frames)[0][1:])
    x, y, z = replay.load_position_m[frames.samples[k]]
    px, py, _ = proj3d.proj_transform(x, y, z, animator.ax.M)
    col, row_from_bottom = animator.ax.transData.transform((px, py))
    return np.array([animator.fig.bbox.height - row_from_bottom, col])


def test_render_mp4_reads_back_with_the_load_where_it_must_be(
    run: tuple[Path, RunLog], tmp_path: Path, slcli: Any
) -> None:
    """An MP4 of 1024 x 576 px with one frame per 1/fps of video (speed run seconds each):
    the load box's colour is drawn around the load's projected centre at the first and the
    last frame (and the load moved between them); the lost vehicle is red after its release
    only."""
    folder, _ = run
    out = tmp_path / "clip.mp4"
    result = slcli("render", str(folder), f"out={out}", "fps=10", "speed=0.5")
    assert result.returncode == 0, result.stderr
    meta, frames = _mp4_frames(out)
    assert meta["size"] == (int(SIZE_IN[0] * DPI), int(SIZE_IN[1] * DPI)) == (1024, 576)
    assert meta["fps"] == 10.0
    assert len(frames) == expected_frames(2.0, 10.0, 0.5) == 41
    replay = read_replay(folder / "log.mcap")
    centroids = []
    for k in (0, len(frames) - 1):
        expected = _load_pixel(replay, k, 10.0, 0.5)
        tan = _pixels_like(frames[k], TAN)
        assert len(tan) > 30, k  # the box covers a patch of pixels
        near = tan[np.linalg.norm(tan - expected, axis=1) < 25]
        assert len(near) > 0.8 * len(tan), (k, expected, tan.mean(axis=0))
        centroids.append(tan.mean(axis=0))
    assert np.linalg.norm(centroids[1] - centroids[0]) > 40  # it moved 2.3 m on screen
    fault_frame = int(FAULT_S / 0.5 * 10.0)
    below_title = (slice(60, None), slice(None))  # the overlay's red text stays above
    assert len(_pixels_like(frames[fault_frame - 2][below_title], RED, 40)) == 0
    assert len(_pixels_like(frames[fault_frame + 4][below_title], RED, 40)) > 10


def test_render_gif_at_half_size(run: tuple[Path, RunLog], tmp_path: Path, slcli: Any) -> None:
    folder, _ = run
    out = tmp_path / "clip.gif"
    result = slcli("render", str(folder), f"out={out}", "fps=5")
    assert result.returncode == 0, result.stderr
    with Image.open(out) as gif:
        assert gif.size == (int(SIZE_IN[0] * GIF_DPI), int(SIZE_IN[1] * GIF_DPI)) == (512, 288)
        assert gif.n_frames == expected_frames(2.0, 5.0, 1.0) == 11
        assert gif.info["duration"] == 200


def test_render_defaults_to_video_mp4_in_the_run_dir(
    run: tuple[Path, RunLog], tmp_path: Path, slcli: Any
) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "log.mcap").write_bytes((run[0] / "log.mcap").read_bytes())
    result = slcli("render", str(folder), "speed=4")
    assert result.returncode == 0, result.stderr
    assert imageio_ffmpeg.count_frames_and_secs(str(folder / "video.mp4"))[0] == 11


def test_render_bad_input_is_one_line_exit_2(
    run: Any, tmp_path: Path, slcli: Any, one_line_error: Any
) -> None:
    folder, _ = run
    one_line_error(slcli("render"), 2, "RUN_DIR")
    one_line_error(slcli("render", str(tmp_path / "nope")), 2, "not a run directory")
    one_line_error(slcli("render", str(tmp_path)), 2, "no log.mcap")
    one_line_error(slcli("render", str(folder), "out=x.avi"), 2, "out=x.avi", ".mp4 or .gif")
    one_line_error(slcli("render", str(folder), "fps=0"), 2, "fps=0", "> 0")
    one_line_error(slcli("render", str(folder), "speed=fast"), 2, "speed=fast")
    one_line_error(slcli("render", str(folder), "size=4k"), 2, "size=4k", "out, speed, fps")
    assert not (folder / "video.mp4").exists()


def test_render_into_an_unwritable_place_is_exit_4(
    run: Any, tmp_path: Path, slcli: Any, one_line_error: Any
) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    one_line_error(slcli("render", str(run[0]), f"out={blocker}/v.mp4"), 4, str(blocker))


def test_render_interrupted_is_130_and_leaves_no_file(
    run: Any, tmp_path: Path, background: Any
) -> None:
    """SIGINT while frames are drawn: exit 130, neither the video nor a .part file remains."""
    out = tmp_path / "out" / "clip.mp4"
    render = background("render", str(run[0]), f"out={out}", "fps=100", "speed=0.01")
    render.pause_when(lambda: "frame" in render.stderr, "the progress bar")
    assert any(out.parent.glob(".clip.mp4.*.part"))
    render.signal_and_wait(signal.SIGINT)
    assert render.popen.returncode == 130, render.stderr
    assert list(out.parent.iterdir()) == []
