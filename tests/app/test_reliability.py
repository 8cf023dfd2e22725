"""Reliability of ``slcli run``: bad input, unstable runs, reproducibility, sweeps and resume.

Validation is property-tested in-process (``prevalidate`` is what the CLI calls before Hydra
starts); the remaining checks drive real subprocesses and read their files back.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from omegaconf import OmegaConf

from slcli.app.hydra_app import compose_config, prevalidate
from slcli.app.run import run_config
from slcli.config.hashing import config_hash, config_yaml, resolved_yaml
from slcli.outputs.mcap import read_topic_messages

QUIET = ["logging.figures=false", "logging.table=false", "sim.progress=false"]


# ---------------------------------------------------------------------------------------------
# 1. Invalid values: one line naming the key, never a traceback
# ---------------------------------------------------------------------------------------------

SCALAR_KEYS = (
    "plant.load.mass_kg",
    "plant.quadrotor.mass_kg",
    "plant.cable.stiffness_Npm",
    "sim.dt_s",
    "scenario.duration_s",
    "logging.rate_hz",
)
VECTOR3_KEYS = ("plant.quadrotor.inertia_kgm2", "plant.load.inertia_kgm2")

_non_positive = st.floats(max_value=0.0, allow_nan=False, allow_infinity=False).map(repr)
_bad_scalar = st.one_of(
    _non_positive,
    st.sampled_from(["0", "-1", "nan", "inf", "-inf", "abc", "[1,2]", "null"]),
)


def _list(items: list[str]) -> str:
    return "[" + ",".join(items) + "]"


_entry = st.floats(min_value=0.01, max_value=10.0).map(repr)
_bad_entry = st.one_of(_non_positive, st.sampled_from(["nan", "inf", "-inf"]))


@st.composite
def _bad_vector(draw: st.DrawFn, length: int) -> str:
    """A list with the wrong length, or the right length with one bad entry, or not a list."""
    kind = draw(st.sampled_from(["length", "entry", "type"]))
    if kind == "length":
        n = draw(st.integers(0, 6).filter(lambda k: k != length))
        return _list(draw(st.lists(_entry, min_size=n, max_size=n)))
    if kind == "entry":
        items = draw(st.lists(_entry, min_size=length, max_size=length))
        items[draw(st.integers(0, length - 1))] = draw(_bad_entry)
        return _list(items)
    return draw(st.sampled_from(["abc", "1.0", "[a,b,c]"]))


_point = st.lists(st.floats(-1.0, 1.0).map(repr), min_size=3, max_size=3)


@st.composite
def _bad_attachments(draw: st.DrawFn) -> str:
    """Too few points, a point with the wrong length, a non-finite coordinate, or not a list."""
    kind = draw(st.sampled_from(["few", "short", "nonfinite", "type"]))
    if kind == "few":
        points = draw(st.lists(_point, min_size=0, max_size=2))
    elif kind in ("short", "nonfinite"):
        points = draw(st.lists(_point, min_size=3, max_size=3))
        i = draw(st.integers(0, 2))
        if kind == "short":
            points[i] = points[i][: draw(st.integers(0, 2))]
        else:
            points[i][draw(st.integers(0, 2))] = draw(st.sampled_from(["nan", "inf", "-inf"]))
    else:
        return draw(st.sampled_from(["abc", "[1,2,3]", "1.0"]))
    return _list([_list(p) for p in points])


def assert_one_line_naming(message: str | None, key: str) -> None:
    assert message is not None, f"{key}: an invalid value was accepted"
    assert "\n" not in message.strip(), message
    assert "Traceback" not in message, message
    assert key in message or key.rsplit(".", 1)[-1] in message, message


@settings(max_examples=15, deadline=None)
@given(key=st.sampled_from(SCALAR_KEYS), value=_bad_scalar)
def test_invalid_scalar_is_rejected_in_one_line(key: str, value: str) -> None:
    assert_one_line_naming(prevalidate([f"{key}={value}"]), key)


@settings(max_examples=15, deadline=None)
@given(key=st.sampled_from(VECTOR3_KEYS), value=_bad_vector(3))
def test_invalid_vector_is_rejected_in_one_line(key: str, value: str) -> None:
    assert_one_line_naming(prevalidate([f"{key}={value}"]), key)


@settings(max_examples=15, deadline=None)
@given(value=_bad_vector(3))
def test_invalid_cable_lengths_are_rejected_in_one_line(value: str) -> None:
    assert_one_line_naming(
        prevalidate([f"plant.team.cable_length_m={value}"]), "plant.team.cable_length_m"
    )


@settings(max_examples=15, deadline=None)
@given(value=_bad_attachments())
def test_invalid_load_attachments_are_rejected_in_one_line(value: str) -> None:
    assert_one_line_naming(
        prevalidate([f"plant.team.load_attachment_m={value}"]), "plant.team.load_attachment_m"
    )


def test_valid_overrides_pass_prevalidation() -> None:
    """The properties above mean something only if valid values are accepted."""
    assert prevalidate(["plant.load.mass_kg=0.5", "plant.team.cable_length_m=[2.5,3,3.5]"]) is None
    assert prevalidate(["plant.load.inertia_kgm2=[0.002,0.006,0.007]"]) is None


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("plant.load.mass_kg=nan", "plant.load.mass_kg"),
        ("logging.rate_hz=abc", "logging.rate_hz"),
    ],
)
def test_invalid_value_on_command_line_exits_2(
    slcli: Any, tmp_path: Path, override: str, key: str
) -> None:
    out = tmp_path / "run"
    result = slcli("run", "scenario=hover", override, f"hydra.run.dir={out}")
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0], result.stderr
    assert lines[0].startswith("slcli: error: ")
    assert "Traceback" not in result.stderr + result.stdout
    assert not out.exists()


# ---------------------------------------------------------------------------------------------
# 2. An unstable controller ends "diverged" with a complete log
# ---------------------------------------------------------------------------------------------


def test_unstable_controller_diverges_with_readable_log(slcli: Any, tmp_path: Path) -> None:
    out = tmp_path / "unstable"
    result = slcli(
        "run", "scenario=hover", "scenario.duration_s=5", "quad_controller.rate_gain=1e-9",
        "quad_controller.attitude_gain=30", *QUIET, f"hydra.run.dir={out}",
    )  # fmt: skip
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "diverged"
    assert 0 < summary["sim_time_s"] < 5
    reason = summary["status_reason"]
    assert "tilt" in reason and "quadrotor" in reason, reason
    stated = re.search(r"at t=([0-9.]+) s", reason)
    assert stated is not None, reason
    assert float(stated.group(1)) == pytest.approx(summary["sim_time_s"], abs=1e-3)
    load = read_topic_messages(out / "log.mcap", "/load")  # CRCs checked
    assert load[-1][0] == pytest.approx(summary["sim_time_s"] * 1e9, abs=1e6)
    assert all(math.isfinite(message.position_z_m) for _, message in load)
    assert len(read_topic_messages(out / "log.mcap", "/quadrotors")) == len(load)


# ---------------------------------------------------------------------------------------------
# 3. Reproducibility: the same config gives the same numbers, bit for bit
# ---------------------------------------------------------------------------------------------

TIMING_KEYS = (
    "wall_time_s",
    "realtime_factor",
    "qp_solve_time_median_us",
    "control_time_median_us",
)
EXACT_TOPICS = ("/load", "/quadrotors", "/control", "/separation", "/scene", "/tf")


def raw_payloads(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    by_topic: dict[str, list[tuple[int, bytes]]] = {t: [] for t in EXACT_TOPICS}
    with open(path, "rb") as stream:
        reader = make_reader(stream, validate_crcs=True)
        for _, channel, message in reader.iter_messages(topics=list(EXACT_TOPICS)):
            by_topic[channel.topic].append((message.log_time, bytes(message.data)))
    return by_topic


def allocation_without_timing(path: Path) -> list[tuple[object, ...]]:
    return [
        (t, m.timestamp_s, m.status, m.iterations, m.failed)
        for t, m in read_topic_messages(path, "/allocation")
    ]


def test_same_config_reproduces_summary_and_log(slcli: Any, tmp_path: Path) -> None:
    """One run in this process, one through the CLI in a fresh process: identical results.

    ``/allocation`` carries each QP's measured solve time (wall clock), so only its other
    fields are compared; every other topic must match byte for byte.
    """
    overrides = ["scenario=nominal", "scenario.duration_s=3", *QUIET]
    first, second = tmp_path / "first", tmp_path / "second"
    assert run_config(compose_config(overrides), first) == 0
    result = slcli("run", *overrides, f"hydra.run.dir={second}")
    assert result.returncode == 0, result.stderr

    summaries = [json.loads((d / "summary.json").read_text()) for d in (first, second)]
    assert summaries[0]["status"] == "ok"
    assert summaries[0]["config_hash"] == summaries[1]["config_hash"]
    for summary in summaries:
        for key in TIMING_KEYS:
            assert key in summary
            del summary[key]
    assert summaries[0] == summaries[1]

    logs = [raw_payloads(d / "log.mcap") for d in (first, second)]
    for topic in EXACT_TOPICS:
        assert logs[0][topic], f"{topic} is empty"
        assert logs[0][topic] == logs[1][topic], f"{topic} differs between identical runs"
    alloc = [allocation_without_timing(d / "log.mcap") for d in (first, second)]
    assert alloc[0] and alloc[0] == alloc[1]


def test_config_hash_tracks_physics_not_presentation() -> None:
    base = ["scenario=nominal", "scenario.duration_s=3"]
    reference = config_hash(compose_config(base))
    assert config_hash(compose_config([*base, *QUIET])) == reference
    assert config_hash(compose_config([*base, "plant.load.mass_kg=0.41"])) != reference
    assert config_hash(compose_config([*base, "scenario.duration_s=3.05"])) != reference


@pytest.mark.parametrize("scenario", ["nominal", "terrain_following"])
def test_logged_config_is_omegaconf_yaml(scenario: str) -> None:
    """The log's config text (libyaml) is OmegaConf's own YAML of the resolved config."""
    cfg = compose_config([f"scenario={scenario}"])
    assert resolved_yaml(cfg) == OmegaConf.to_yaml(cfg, resolve=True)


@pytest.mark.parametrize("scenario", ["nominal", "terrain_following"])
def test_hydra_files_are_omegaconf_yaml(scenario: str) -> None:
    """The .hydra/ files' text (libyaml) is OmegaConf's own YAML of the unresolved config, of
    Hydra's node and of the overrides, as Hydra writes them (quoted number-like strings too)."""
    from hydra import compose, initialize_config_dir

    from slcli.config.registration import register_configs
    from slcli.files import conf_dir

    register_configs()
    overrides = [f"scenario={scenario}", "logging.figures=false", "+note='1e-3'"]
    with initialize_config_dir(str(conf_dir()), version_base=None):
        cfg = compose("config", overrides, return_hydra_config=True)
    task = OmegaConf.masked_copy(cfg, [key for key in cfg if key != "hydra"])
    nodes = (task, OmegaConf.masked_copy(cfg, "hydra"), cfg.hydra.overrides.task)
    for node in nodes:
        assert config_yaml(node) == OmegaConf.to_yaml(node)
    assert "note: '1e-3'" in config_yaml(task)


# ---------------------------------------------------------------------------------------------
# 4. A sweep survives one poisoned job
# ---------------------------------------------------------------------------------------------


def test_sweep_with_one_invalid_job_reports_it_in_its_row(hover_sweep: Any) -> None:
    result, rows, _ = hover_sweep("plant.load.mass_kg=0.4,-1,0.5")
    assert len(rows) == 3
    by_mass = {float(r["plant.load.mass_kg"]): r for r in rows}
    assert set(by_mass) == {0.4, -1.0, 0.5}
    assert by_mass[0.4]["status"] == "ok" and by_mass[0.5]["status"] == "ok"
    poisoned = by_mass[-1.0]
    assert poisoned["status"] == "invalid"
    assert "plant.load.mass_kg" in poisoned["status_reason"], poisoned
    assert "Traceback" not in result.stderr


# ---------------------------------------------------------------------------------------------
# 5. resume=true skips finished jobs and reruns only what is missing
# ---------------------------------------------------------------------------------------------


def skipped(job_dir: Path) -> str:
    return f"slcli: resume: {job_dir} already done (ok), skipped"


def test_resume_skips_finished_jobs_and_reruns_missing_ones(
    slcli: Any, hover_sweep_args: Any, read_sweep_rows: Any, tmp_path: Path
) -> None:
    sweep_dir = tmp_path / "sweep"
    # resume is the job's own check (slcli.app.run): the basic launcher serves, no worker pool
    args = hover_sweep_args(sweep_dir, "plant.load.mass_kg=0.4,0.5", "hydra/launcher=basic")
    summaries = [sweep_dir / str(job) / "summary.json" for job in (0, 1)]

    first = slcli(*args)
    assert first.returncode == 0, first.stderr
    assert all(p.exists() for p in summaries)
    assert "skipped" not in first.stdout
    mtimes = [p.stat().st_mtime_ns for p in summaries]
    contents = [p.read_text() for p in summaries]

    again = slcli(*args, "resume=true")
    assert again.returncode == 0, again.stderr
    for job in (0, 1):
        assert skipped(sweep_dir / str(job)) in again.stdout, again.stdout
    assert [p.stat().st_mtime_ns for p in summaries] == mtimes  # nothing was simulated
    assert [p.read_text() for p in summaries] == contents
    assert [r["status"] for r in read_sweep_rows(sweep_dir)] == ["ok", "ok"]

    summaries[1].unlink()
    partial = slcli(*args, "resume=true")
    assert partial.returncode == 0, partial.stderr
    assert skipped(sweep_dir / "0") in partial.stdout, partial.stdout
    assert skipped(sweep_dir / "1") not in partial.stdout
    assert summaries[0].stat().st_mtime_ns == mtimes[0]  # job 0 did not run again ...
    assert summaries[1].exists()  # ... job 1 did
    rerun = json.loads(summaries[1].read_text())
    assert rerun["status"] == "ok"
    assert rerun["config_hash"] == json.loads(contents[1])["config_hash"]
    assert [r["status"] for r in read_sweep_rows(sweep_dir)] == ["ok", "ok"]
