"""An animation of a run (``slcli render``): load box, quadrotors, cables, the reference path, the
terrain where there is one, a vehicle that left the team in red, and a time and status overlay.

Drawn from the run's log.mcap alone (:mod:`slcli.outputs.mcap.replay`) on the Agg backend and
written frame by frame: MP4 through the ffmpeg binary of imageio-ffmpeg, GIF through Pillow.
The camera, the axes, the terrain and the reference path do not change between frames, so they are
drawn once into a background that each frame restores before it draws the moving artists (blit);
a run that travels farther than ``FIXED_VIEW_M`` is followed by a window of ``TRACK_VIEW_M`` that
moves in steps, each step drawing a new background.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.colors  # noqa: E402
import matplotlib.font_manager  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402
from numpy.typing import NDArray  # noqa: E402
from PIL import Image, ImageDraw, ImageFont  # noqa: E402 (matplotlib's own dependency)

from slcli.files import atomic_path  # noqa: E402
from slcli.model.frames import BOX_FACES, box_corners, cable_ends  # noqa: E402
from slcli.model.rotation import quaternions_to_matrices  # noqa: E402
from slcli.outputs.mcap.replay import Replay  # noqa: E402

FloatArray = NDArray[np.float64]

#: Frame size: 1024 x 576 px (16:9; both multiples of ffmpeg's 16-px macro block). GIFs are
#: drawn at half the size (a GIF holds every frame as an indexed image until it is written).
SIZE_IN, DPI = (10.24, 5.76), 100
GIF_DPI = 50
FORMATS = (".mp4", ".gif")
#: A run whose horizontal extent fits in this [m] is seen whole by a fixed camera ...
FIXED_VIEW_M = 30.0
#: ... else a window this wide [m] follows the load, re-centred (ahead of the load, along its
#: velocity) when the load gets within a quarter of the window from its edge.
TRACK_VIEW_M = 20.0
MIN_WIDTH_TO_HEIGHT = 0.8  # horizontal half-extent of a fixed view >= this x the vertical
TRAIL_S = 5.0  # quadrotor trails [s]
ELEVATION_DEG, AZIMUTH_DEG = 22.0, -60.0
LOST_COLOR = "#d62728"  # tab:red
#: The quadrotors' colours: tab10 without the load's orange and the lost vehicle's red.
QUAD_PALETTE = ("C0", "C2", "C4", "C5", "C6", "C8", "C9", "C7")
LOST_RGBA = matplotlib.colors.to_rgba(LOST_COLOR)
LOAD_RGBA = matplotlib.colors.to_rgba("tab:orange")
CABLE_RGBA, SLACK_RGBA = (0.25, 0.25, 0.25, 1.0), (0.65, 0.65, 0.65, 1.0)
TARGET_RGBA = (0.0, 0.0, 0.0, 1.0)
LOAD_FACE_RGBA = (*matplotlib.colors.to_rgb("tan"), 0.95)
LOAD_EDGE_RGBA = (*matplotlib.colors.to_rgb("saddlebrown"), 1.0)
_ROTOR_POINTS = 12  # vertices of a rotor disc


@dataclass(frozen=True)
class Frames:
    """The sample drawn in each video frame: video time k / fps shows run time k * speed / fps."""

    samples: NDArray[np.intp]  # (F,) log sample of each frame
    t_s: FloatArray  # (F,) run time of each frame

    @classmethod
    def of(cls, t_s: FloatArray, fps: float, speed: float) -> Frames:
        count = frame_count(float(t_s[-1] - t_s[0]), fps, speed)
        times = t_s[0] + np.arange(count) * speed / fps
        samples = np.clip(np.searchsorted(t_s, times - 1e-9), 0, t_s.size - 1)
        return cls(samples.astype(np.intp), times)


def frame_count(duration_s: float, fps: float, speed: float) -> int:
    """Frames of a run of ``duration_s``: one at its start, then one per ``speed / fps``."""
    return int(np.floor(duration_s * fps / speed + 1e-9)) + 1


def views(replay: Replay, frames: Frames) -> list[tuple[int, FloatArray, FloatArray]]:
    """(first frame, lower and upper corner) of each camera view: one for a run that fits in
    ``FIXED_VIEW_M``, else a ``TRACK_VIEW_M`` window stepping along with the load."""
    points = np.concatenate(
        [
            replay.load_position_m,
            replay.desired_position_m,
            replay.quad_position_m.reshape(-1, 3),
        ]
    )
    points = points[np.all(np.isfinite(points), axis=1)]  # a diverged run's last samples
    lo, hi = points.min(axis=0), points.max(axis=0)
    lo[2] = min(lo[2], 0.0)  # the ground (z = 0, or the terrain below) stays in view
    if replay.terrain is not None:
        lo[2] = min(lo[2], float(replay.terrain.vertices_m[:, 2].min()))
    margin = 0.5 + 0.05 * (hi - lo)
    if float(np.max(hi[:2] - lo[:2])) <= FIXED_VIEW_M:
        lo, hi = lo - margin * [1, 1, 0], hi + margin
        # a tall scene is widened (true scale kept) to use more of the 16:9 frame
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        half[:2] = np.maximum(half[:2], MIN_WIDTH_TO_HEIGHT * half[2])
        return [
            (0, np.append(centre[:2] - half[:2], lo[2]), np.append(centre[:2] + half[:2], hi[2]))
        ]
    half_m = 0.5 * TRACK_VIEW_M
    load = replay.load_position_m[frames.samples]
    velocity = np.gradient(load, axis=0)
    out: list[tuple[int, FloatArray, FloatArray]] = []
    centre = np.zeros(2)
    for k, position in enumerate(load):
        inside = np.all(np.abs(position[:2] - centre) <= 0.5 * half_m)
        if out and (inside or not np.all(np.isfinite(position))):
            continue
        heading = velocity[k, :2] / max(float(np.linalg.norm(velocity[k, :2])), 1e-12)
        centre = position[:2] + 0.4 * half_m * heading
        out.append(
            (
                k,
                np.array([centre[0] - half_m, centre[1] - half_m, lo[2]]),
                np.array([centre[0] + half_m, centre[1] + half_m, hi[2] + margin[2]]),
            )
        )
    return out


def _rotor_discs(replay: Replay, samples: NDArray[np.intp]) -> FloatArray:
    """(F, n, 4, P, 3) world-frame rotor discs of the X-configuration quadrotors."""
    arm = replay.rotor_arm_m
    diagonal = np.sqrt(0.5) * arm
    angles = np.linspace(0.0, 2.0 * np.pi, _ROTOR_POINTS, endpoint=False)
    circle = 0.45 * arm * np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], 1)
    hubs = np.array([[sx * diagonal, sy * diagonal, 0.0] for sx, sy in
                     ((1, 1), (-1, 1), (-1, -1), (1, -1))])  # fmt: skip
    body = hubs[:, None, :] + circle[None, :, :]  # (4, P, 3)
    rotation = quaternions_to_matrices(replay.quad_quaternion_wxyz[samples])  # (F, n, 3, 3)
    world = np.einsum("fnij,rpj->fnrpi", rotation, body)
    return world + replay.quad_position_m[samples][:, :, None, None, :]


class Animator:
    """The figure, its static background per view and the moving parts of every frame: one line
    collection (load path, quadrotor trails, cables, arms, the reference point) and one polygon
    collection (load box faces and rotor discs, depth-sorted together), drawn over the restored
    background; the changing text is drawn by Pillow onto the finished frame."""

    def __init__(self, replay: Replay, frames: Frames, dpi: float, speed: float) -> None:
        self.replay, self.frames, self.speed = replay, frames, speed
        s = frames.samples
        n = replay.n_quadrotors
        self.fig = Figure(figsize=SIZE_IN, dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax: Any = self.fig.add_axes((0.0, 0.03, 1.0, 0.86), projection="3d")
        self.ax = ax
        self.ax.view_init(elev=ELEVATION_DEG, azim=AZIMUTH_DEG)
        self.ax.set_xlabel("x [m]")
        self.ax.set_ylabel("y [m]")
        self.ax.set_zlabel("z [m]")
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):  # 3-D tick labels crowd at the default
            axis.set_major_locator(MaxNLocator(nbins=5))
        (self.reference,) = self.ax.plot([], [], [], color="k", lw=0.9, ls="--")
        title = f"{replay.scenario}: " if replay.scenario else ""
        reason = f" ({replay.status_reason})" if replay.status_reason else ""
        self.fig.text(
            0.01, 0.965, f"{title}end status {replay.status or '?'}{reason};  dashed: reference",
            fontsize=11, va="center",
        )  # fmt: skip

        # every moving part, for all frames at once
        corners = box_corners(
            replay.load_position_m[s], replay.load_quaternion_wxyz[s], replay.load_size_m
        )
        self.box_faces = corners[:, np.asarray(BOX_FACES)]  # (F, 6, 4, 3)
        self.cables = cable_ends(
            replay.load_position_m[s],
            replay.load_quaternion_wxyz[s],
            replay.quad_position_m[s],
            replay.quad_quaternion_wxyz[s],
            replay.load_attachment_m,
            replay.quad_attachment_m,
        )  # (F, n, 2, 3)
        self.cable_gone = frames.t_s[:, None] >= replay.cable_gone_s[None, :] - 1e-9  # (F, n)
        # a vehicle that left the team is red from its cable's release (from the start if the
        # log shows no release: a quadrotor lost with its cable kept)
        self.fault_s = np.where(replay.lost, replay.cable_gone_s, np.inf)
        self.fault_s[replay.lost & ~np.isfinite(self.fault_s)] = replay.t_s[0]
        self.discs = _rotor_discs(replay, s)  # (F, n, 4, P, 3)
        self.rotor_hubs = self.discs.mean(axis=3)  # (F, n, 4, 3)
        self.colors = [
            matplotlib.colors.to_rgba(QUAD_PALETTE[i % len(QUAD_PALETTE)]) for i in range(n)
        ]
        span = max(float(frames.t_s[-1] - frames.t_s[0]), 1e-9)
        self.trail = max(2, int(round(TRAIL_S * (frames.t_s.size - 1) / span)))
        self.cross = 0.3 * float(np.max(replay.load_size_m)) * np.eye(3)

        self.lines = Line3DCollection([], animated=True)
        self.solids = Poly3DCollection([], animated=True)
        self.ax.add_collection(self.lines)
        self.ax.add_collection(self.solids)
        self.terrain: Poly3DCollection | None = None
        self.background: Any = None
        self.view = (np.full(3, -np.inf), np.full(3, np.inf))
        font = matplotlib.font_manager.findfont("DejaVu Sans Mono")
        self.font = ImageFont.truetype(font, int(round(11 * dpi / 72)))
        self.small_font = ImageFont.truetype(font, int(round(9 * dpi / 72)))

    def set_view(self, lo: FloatArray, hi: FloatArray) -> None:
        """Axes limits (true scale), the terrain inside them, and the background drawn anew."""
        ax = self.ax
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.set_box_aspect(tuple(np.maximum(hi - lo, 1e-3)), zoom=1.0)
        self.view = (lo, hi)
        self.reference.set_data_3d(*self._clipped(self.replay.desired_position_m).T)
        mesh = self.replay.terrain
        if mesh is not None:
            if self.terrain is not None:
                self.terrain.remove()
            corners = mesh.vertices_m[mesh.triangles]  # (T, 3, 3)
            near = (corners[..., :2] >= lo[:2]) & (corners[..., :2] <= hi[:2])
            inside = np.all(near, axis=(1, 2))
            colors = mesh.rgba[mesh.triangles[inside]].mean(axis=1)
            self.terrain = Poly3DCollection(corners[inside], facecolors=colors, edgecolor="none")
            ax.add_collection3d(self.terrain)
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    def _clipped(self, points: FloatArray) -> FloatArray:
        """``points`` (..., 3) with those outside the view's x-y window set to NaN (a line
        breaks there): a followed run's paths stay inside the axes."""
        lo, hi = self.view
        outside = np.any((points[..., :2] < lo[:2]) | (points[..., :2] > hi[:2]), axis=-1)
        return np.where(outside[..., None], np.nan, points)

    def _update(self, k: int) -> None:
        """The line and polygon collections at frame ``k``."""
        r, s, n = self.replay, int(self.frames.samples[k]), self.replay.n_quadrotors
        lost_now = float(self.frames.t_s[k]) >= self.fault_s - 1e-9  # (n,)
        quad_colors = [LOST_RGBA if lost_now[i] else self.colors[i] for i in range(n)]
        shown = self.frames.samples[: k + 1]
        trail = self.frames.samples[max(0, k - self.trail) : k + 1]
        attached = np.flatnonzero(~self.cable_gone[k])
        hubs = self.rotor_hubs[k]  # (n, 4, 3): arms from rotor 1 to 3 and 2 to 4
        target = r.desired_position_m[s]
        lines = [
            (self._clipped(r.load_position_m[shown]), LOAD_RGBA, 1.4),
            *(
                (self._clipped(r.quad_position_m[trail, i]), (*quad_colors[i][:3], 0.7), 0.8)
                for i in range(n)
            ),
            *(
                (self.cables[k, i], CABLE_RGBA if r.cable_tension_N[s, i] > 0 else SLACK_RGBA, 1.2)
                for i in attached
            ),
            *((hubs[i, [0, 2]], quad_colors[i], 2.0) for i in range(n)),
            *((hubs[i, [1, 3]], quad_colors[i], 2.0) for i in range(n)),
            *((np.stack([target - d, target + d]), TARGET_RGBA, 1.0) for d in self.cross),
        ]
        self.lines.set_segments([points for points, _, _ in lines])
        self.lines.set_color([color for _, color, _ in lines])
        self.lines.set_linewidth([width for _, _, width in lines])
        discs = self.discs[k].reshape(-1, _ROTOR_POINTS, 3)
        self.solids.set_verts([*self.box_faces[k], *discs])
        rotor_rgba = [(*quad_colors[i][:3], 0.55) for i in range(n) for _ in range(4)]
        self.solids.set_facecolor([LOAD_FACE_RGBA] * 6 + rotor_rgba)
        self.solids.set_edgecolor([LOAD_EDGE_RGBA] * 6 + [(0, 0, 0, 0)] * len(rotor_rgba))

    def _overlay(self, image: Image.Image, k: int) -> None:
        """Time, speed, live errors and the lost vehicles, in the top rows of the frame."""
        r, s = self.replay, int(self.frames.samples[k])
        t = float(self.frames.t_s[k])
        width = image.width
        draw = ImageDraw.Draw(image)
        clock = f"t = {t:6.2f} s / {r.t_s[-1]:g} s   x{self.speed:g}"
        row1, row2 = 0.035 * image.height, 0.075 * image.height
        draw.text((width - 0.01 * width, row1), clock, font=self.font, fill="black", anchor="rm")
        readout = (
            f"position error {r.position_error_m[s]:.3f} m   "
            f"min separation {r.min_separation_m[s]:.2f} m"
        )
        draw.text((0.01 * width, row2), readout, font=self.small_font, fill="black", anchor="lm")
        lost = np.flatnonzero(t >= self.fault_s - 1e-9)
        if lost.size:
            text = "   ".join(f"quadrotor {i} lost at {self.fault_s[i]:.2f} s" for i in lost)
            draw.text((width - 0.01 * width, row2), text, font=self.small_font,
                      fill=LOST_COLOR, anchor="rm")  # fmt: skip

    def draw(self, k: int) -> Image.Image:
        """Frame ``k`` as an RGBA image."""
        self._update(k)
        self.canvas.restore_region(self.background)
        self.lines.do_3d_projection()
        self.ax.draw_artist(self.lines)
        self.solids.do_3d_projection()
        self.ax.draw_artist(self.solids)
        image = Image.frombuffer(
            "RGBA", self.canvas.get_width_height(), self.canvas.buffer_rgba(), "raw", "RGBA", 0, 1
        ).copy()
        self._overlay(image, k)
        return image


def render_frames(
    replay: Replay, frames: Frames, dpi: float, speed: float
) -> Iterator[Image.Image]:
    """Every frame of the animation, in order."""
    animator = Animator(replay, frames, dpi, speed)
    steps = views(replay, frames)
    starts = {first: (lo, hi) for first, lo, hi in steps}
    for k in range(frames.t_s.size):
        if k in starts:
            animator.set_view(*starts[k])
        yield animator.draw(k)


@contextmanager
def _mp4_writer(
    path: Path, size: tuple[int, int], fps: float
) -> Iterator[Callable[[Image.Image], None]]:
    import imageio_ffmpeg  # lazy: only MP4 needs it

    writer = imageio_ffmpeg.write_frames(
        str(path),
        size,
        fps=fps,
        codec="libx264",
        pix_fmt_in="rgba",
        quality=7,
        ffmpeg_log_level="error",
        output_params=["-preset", "veryfast", "-f", "mp4"],  # the .part name has no suffix
    )
    writer.send(None)  # starts ffmpeg
    try:
        yield lambda frame: writer.send(frame.tobytes())
    finally:
        writer.close()


@contextmanager
def _gif_writer(path: Path, fps: float) -> Iterator[Callable[[Image.Image], None]]:
    images: list[Image.Image] = []
    yield lambda frame: images.append(frame.quantize(64, method=Image.Quantize.FASTOCTREE))
    if images:
        images[0].save(
            path, format="GIF", save_all=True, append_images=images[1:],
            duration=1000.0 / fps, loop=0,
        )  # fmt: skip


def write_animation(
    replay: Replay,
    out_path: Path,
    *,
    fps: float = 20.0,
    speed: float = 1.0,
    progress: Callable[[Iterator[Image.Image], int], Iterator[Image.Image]] = lambda it, n: it,
) -> int:
    """Write the animation of ``replay`` to ``out_path`` (``.mp4`` or ``.gif``) atomically; returns
    the frame count. ``progress`` wraps the frame iterator (a progress bar)."""
    frames = Frames.of(replay.t_s, fps, speed)
    gif = out_path.suffix.lower() == ".gif"
    dpi = GIF_DPI if gif else DPI
    size = (int(round(SIZE_IN[0] * dpi)), int(round(SIZE_IN[1] * dpi)))
    with atomic_path(out_path) as tmp:
        writer = _gif_writer(tmp, fps) if gif else _mp4_writer(tmp, size, fps)
        with writer as write:
            for frame in progress(render_frames(replay, frames, dpi, speed), frames.t_s.size):
                write(frame)
    return int(frames.t_s.size)
