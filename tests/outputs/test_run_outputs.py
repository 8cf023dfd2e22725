"""A run's outputs as a user meets them: a write that fails half-way, resume after an edit, the
MCAP metadata against the resolved config, and the shipped Foxglove layout against the schemas.

These test the guarantees (a file is complete or absent; metadata is the config; every layout
path names a field that exists), not one writer's byte layout.
"""

from __future__ import annotations

import json
import re
import resource
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import imageio_ffmpeg
import pytest
import yaml
from google.protobuf.descriptor import Descriptor, FieldDescriptor
from mcap.reader import make_reader
from omegaconf import OmegaConf

from slcli.app.run import run_config
from slcli.config.hashing import config_hash
from slcli.outputs.mcap import read_topic_messages

LAYOUT = Path(__file__).resolve().parents[2] / "slcli/outputs/mcap/foxglove_layout.json"
HOVER = ["scenario=hover", "scenario.duration_s=0.5", "logging.table=false"]


@pytest.fixture(scope="module")
def logged_run(tmp_path_factory: pytest.TempPathFactory, compose: Any) -> tuple[Path, Any]:
    """A short hover run with its MCAP log (in-process), and its composed config."""
    cfg = compose(*HOVER, "logging.mcap=true")
    out = tmp_path_factory.mktemp("logged")
    assert run_config(cfg, out) == 0
    return out, cfg


def _metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        return {record.name: dict(record.metadata) for record in reader.iter_metadata()}


def test_mcap_metadata_is_the_resolved_config_and_the_run(logged_run: tuple[Path, Any]) -> None:
    """The "config" record parses back to exactly the resolved config of the run; the "run"
    record carries the summary's status, scenario and config hash."""
    out, cfg = logged_run
    metadata = _metadata(out / "log.mcap")
    assert yaml.safe_load(metadata["config"]["yaml"]) == OmegaConf.to_container(cfg, resolve=True)
    summary = json.loads((out / "summary.json").read_text())
    assert metadata["run"] == {
        "status": "ok", "status_reason": "", "scenario": "hover",
        "config_hash": summary["config_hash"],
    }  # fmt: skip
    assert summary["config_hash"] == config_hash(cfg)


def _layout_strings(node: Any) -> list[str]:
    """Every string (keys included) in the layout that names a topic (starts with '/')."""
    if isinstance(node, dict):
        return [s for k, v in node.items() for s in [k, *_layout_strings(v)] if s.startswith("/")]
    if isinstance(node, list):
        return [s for v in node for s in _layout_strings(v)]
    return [node] if isinstance(node, str) and node.startswith("/") else []


#: Topics the 3D panel publishes to when clicked (Foxglove's defaults), not ones it reads.
PANEL_PUBLISH = {"/clicked_point", "/initialpose", "/move_base_simple/goal"}
NUMERIC = {
    FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT, FieldDescriptor.TYPE_INT32,
    FieldDescriptor.TYPE_INT64, FieldDescriptor.TYPE_UINT32, FieldDescriptor.TYPE_UINT64,
}  # fmt: skip


def _resolve(descriptor: Descriptor, path: str) -> FieldDescriptor:
    """The field a Foxglove message path ``a.b[2].c`` names in ``descriptor`` (KeyError if
    none; ``[k]`` only after a repeated field)."""
    field: FieldDescriptor | None = None
    for part in path.split("."):
        name, index = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_]*)(\[\d+\])?", part).groups()  # type: ignore[union-attr]
        field = descriptor.fields_by_name[name]
        assert (index is not None) == field.is_repeated, path
        if field.message_type is not None:
            descriptor = field.message_type
    assert field is not None
    return field


def test_foxglove_layout_paths_exist_in_the_logged_schemas(logged_run: tuple[Path, Any]) -> None:
    """Every topic the layout reads is a channel of a run's log (``/terrain`` of terrain runs
    only), and every plot path names a numeric field of that channel's schema."""
    out, _ = logged_run
    strings = set(_layout_strings(json.loads(LAYOUT.read_text()))) - PANEL_PUBLISH
    with open(out / "log.mcap", "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    channels = {c.topic for c in summary.channels.values()}
    paths = [s for s in strings if "." in s]
    assert len(paths) >= 15  # the three plots
    for topic in {s.split(".")[0] for s in strings}:
        assert topic in channels | {"/terrain"}, topic
    descriptors = {
        topic: read_topic_messages(out / "log.mcap", topic)[0][1].DESCRIPTOR
        for topic in {p.split(".")[0] for p in paths}
    }
    for path in paths:
        topic, field_path = path.split(".", 1)
        field = _resolve(descriptors[topic], field_path)
        assert field.type in NUMERIC, path


def test_every_logged_run_dir_has_the_foxglove_layout(logged_run: tuple[Path, Any]) -> None:
    """The layout ships beside the log (a pip user need not find it in site-packages)."""
    out, _ = logged_run
    assert (out / "foxglove_layout.json").read_text() == LAYOUT.read_text()


def test_logging_video_renders_the_run_at_its_end(compose: Any, tmp_path: Path) -> None:
    """logging.video=true: video.mp4 of the run (20 fps of run time) beside log.mcap; the video
    does not change the config hash; without the log it is refused (exit 2, nothing run)."""
    out = tmp_path / "video"
    cfg = compose(*HOVER, "logging.mcap=true", "logging.video=true")
    assert run_config(cfg, out) == 0
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out / "video.mp4"))
    assert frames == 11  # 0.5 s at 20 fps, both ends
    assert config_hash(cfg) == config_hash(compose(*HOVER, "logging.mcap=true"))
    refused = tmp_path / "refused"
    assert run_config(compose(*HOVER, "logging.video=true", "logging.mcap=false"), refused) == 2
    summary = json.loads((refused / "summary.json").read_text())
    assert summary["status"] == "invalid" and "logging.video" in summary["status_reason"]
    assert not (refused / "video.mp4").exists()


def test_resume_reruns_a_job_whose_physics_changed(
    compose: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """resume=true keeps a finished job only if its config hash is the same: a changed step or
    mass reruns it (new hash in its summary), a changed presentation key does not, and an
    interrupted job is never kept."""
    out = tmp_path / "job"
    assert run_config(compose(*HOVER), out) == 0
    summary_path = out / "summary.json"
    done = summary_path.stat().st_mtime_ns

    assert run_config(compose(*HOVER, "resume=true", "logging.figures=true"), out) == 0
    assert "already done (ok), skipped" in capsys.readouterr().out
    assert summary_path.stat().st_mtime_ns == done

    for changed in ("sim.dt_s=0.0005", "plant.load.mass_kg=0.41"):
        cfg = compose(*HOVER, "resume=true", changed)
        assert run_config(cfg, out) == 0
        assert "skipped" not in capsys.readouterr().out, changed
        assert json.loads(summary_path.read_text())["config_hash"] == config_hash(cfg)

    cfg = compose(*HOVER, "resume=true", "plant.load.mass_kg=0.41")
    interrupted = json.loads(summary_path.read_text()) | {"status": "interrupted"}
    summary_path.write_text(json.dumps(interrupted))
    assert run_config(cfg, out) == 0
    assert "skipped" not in capsys.readouterr().out
    assert json.loads(summary_path.read_text())["status"] == "ok"


def _file_size_limit(limit_bytes: int) -> Callable[[], None]:
    """In the child: files may not grow past ``limit_bytes`` (writes beyond fail with EFBIG)."""

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return limit


def test_a_write_failing_mid_file_leaves_no_file_under_its_name(tmp_path: Path) -> None:
    """A real run whose log write fails half-way (the process may not write files beyond half
    the size the same run's log has when nothing limits it): no log.mcap and no temporary file
    is left, the failure is exit 4 with one line naming the path and the OS error, and
    summary.json (small enough to be written) keeps the run's real status with the output error
    beside it."""
    command = [
        sys.executable, "-m", "slcli", "run", "scenario=hover", "scenario.duration_s=3",
        "logging.figures=false", "sim.progress=false",
    ]  # fmt: skip
    unlimited = tmp_path / "unlimited"  # also compiles the kernels into numba's cache
    first = subprocess.run(
        [*command, f"hydra.run.dir={unlimited}"], capture_output=True, text=True, timeout=300
    )
    assert first.returncode == 0, first.stderr[-2000:]
    log_bytes = (unlimited / "log.mcap").stat().st_size
    summary_bytes = (unlimited / "summary.json").stat().st_size
    limit_bytes = log_bytes // 2
    assert summary_bytes < limit_bytes  # what the run must still be able to write
    out = tmp_path / "full"
    result = subprocess.run(
        [*command, f"hydra.run.dir={out}"], capture_output=True, text=True, timeout=300,
        preexec_fn=_file_size_limit(limit_bytes),
    )  # fmt: skip
    assert result.returncode == 4, result.stderr[-2000:]
    assert result.stderr.strip().splitlines() == [
        f"slcli: error: cannot write {out / 'log.mcap'}: File too large"
    ]
    assert not (out / "log.mcap").exists()
    assert [p.name for p in out.iterdir() if p.name.endswith(".part")] == []
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and "File too large" in summary["output_error"]
