"""``slcli render``: an animation of a finished run, from its log.mcap alone.

    slcli render RUN_DIR [out=FILE.mp4|.gif] [speed=1] [fps=20]

writes ``RUN_DIR/video.mp4`` by default; ``speed`` is run seconds per video second, ``fps`` the
frame rate (docs/render.md).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TypeVar

from tqdm import tqdm

from slcli.app.arguments import key_values, positive_number, run_dir_arguments
from slcli.errors import EXIT_OUTPUT, ConfigError, OutputError, fail
from slcli.files import check_writable
from slcli.outputs.figures.animation import FORMATS, write_animation
from slcli.outputs.mcap.replay import read_replay
from slcli.outputs.run_data import log_path

USAGE = "render RUN_DIR [out=FILE.mp4|.gif] [speed=1] [fps=20]"
VIDEO_NAME = "video.mp4"
MAX_FPS = 120.0

T = TypeVar("T")


def _progress(frames: Iterator[T], total: int) -> Iterator[T]:
    yield from tqdm(frames, total=total, desc="render", unit="frame", leave=False)


def render_run(
    run_dir: Path, out: Path, *, fps: float = 20.0, speed: float = 1.0, progress: bool = True
) -> int:
    """Render ``run_dir/log.mcap`` into ``out`` (MP4 or GIF, written atomically), with a progress
    bar; returns the frame count. Raises :class:`~slcli.errors.OutputError` when ``out`` cannot
    be written."""
    check_writable(out.parent)
    return write_animation(
        read_replay(log_path(run_dir)),
        out,
        fps=fps,
        speed=speed,
        progress=_progress if progress else lambda frames, total: frames,
    )


def render_command(args: list[str]) -> int:
    out, fps, speed = None, 20.0, 1.0
    try:
        run_dir, rest = run_dir_arguments(args, USAGE)
        for _, key, value in key_values(rest, USAGE):
            if key == "out":
                out = Path(value)
                if out.suffix.lower() not in FORMATS:
                    raise ConfigError(f"out={value}: the file must end in {' or '.join(FORMATS)}")
            elif key == "fps":
                fps = positive_number(key, value, MAX_FPS)
            elif key == "speed":
                speed = positive_number(key, value)
            else:
                raise ConfigError(f"{key}={value}: unknown key; allowed: out, speed, fps")
        log_path(run_dir)
    except (ConfigError, FileNotFoundError) as error:
        return fail(str(error))
    out = run_dir / VIDEO_NAME if out is None else out
    try:
        frames = render_run(run_dir, out, fps=fps, speed=speed)
    except OutputError as error:
        return fail(str(error), EXIT_OUTPUT)
    print(f"slcli: wrote {out} ({frames} frames at {fps:g} fps)")
    return 0
