"""Record a fixed set of runs into a folder, or compare two such folders bit for bit.

    python tools/compare_runs.py record DIR     # the reference runs and a 20-sample study
    python tools/compare_runs.py compare A B    # exit 0 when A and B agree, 1 with the differences

A refactoring that must not change behaviour records a folder before and one after and compares
them: every summary.json (and the study's table) must be identical except the keys that hold
measured times (wall clock, QP solve times), and every channel of every log.mcap must carry the
same messages, byte for byte, except the measured QP solve time of the allocation status.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

#: (folder name, slcli run overrides)
RUNS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("nominal", ("scenario=nominal",)),
    ("offset_attachment", ("scenario=offset_attachment",)),
    ("constant_velocity_disturbance", ("scenario=constant_velocity_disturbance",)),
    ("quad_failure", ("scenario=quad_failure",)),
    ("terrain_following", ("scenario=terrain_following",)),
    ("study20", ("+study=monte_carlo", "study.samples=20")),
)

#: Summary keys that hold measured times, not results.
TIMED_KEYS = (
    "wall", "cpu", "realtime", "qp_solve_time", "mpc_solve_time", "control_time", "time_us",
    "per_sample",
)  # fmt: skip

#: The allocation status message's measured QP solve time: field 4 (a double), skipped.
ALLOCATION_SCHEMA, SOLVE_TIME_FIELD = "AllocationStatus", 4


def record(out: Path) -> int:
    out.mkdir(parents=True, exist_ok=True)
    for name, overrides in RUNS:
        command = ["slcli", "run", *overrides, f"hydra.run.dir={out / name}", "sim.progress=false"]
        code = subprocess.run(command, check=False).returncode
        print(f"{name}: exit {code}", flush=True)
        if code not in (0, 1):
            return code
    return 0


def timed(key: str) -> bool:
    return any(part in key for part in TIMED_KEYS)


def untimed(value: Any) -> Any:
    """``value`` with every timed key of every nested dict dropped."""
    if isinstance(value, dict):
        return {k: untimed(v) for k, v in value.items() if not timed(k)}
    if isinstance(value, list):
        return [untimed(v) for v in value]
    return value


def _varint(data: bytes, at: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[at]
        at += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return value, at


def without_field(data: bytes, number: int) -> bytes:
    """A protobuf message's bytes with its top-level field ``number`` dropped."""
    kept, at = bytearray(), 0
    while at < len(data):
        start = at
        key, at = _varint(data, at)
        wire = key & 7
        if wire == 0:
            _, at = _varint(data, at)
        elif wire == 1:
            at += 8
        elif wire == 5:
            at += 4
        elif wire == 2:
            length, at = _varint(data, at)
            at += length
        else:
            raise ValueError(f"unsupported protobuf wire type {wire}")
        if key >> 3 != number:
            kept += data[start:at]
    return bytes(kept)


def channel_messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    """topic -> [(log time ns, message bytes)], the measured QP time dropped."""
    out: dict[str, list[tuple[int, bytes]]] = {}
    with path.open("rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            data = bytes(message.data)
            if schema is not None and schema.name.endswith(ALLOCATION_SCHEMA):
                data = without_field(data, SOLVE_TIME_FIELD)
            out.setdefault(channel.topic, []).append((message.log_time, data))
    return out


def compare(a: Path, b: Path) -> int:
    problems: list[str] = []
    checked = 0
    for name, _ in RUNS:
        for path_a in sorted((a / name).rglob("*")):
            relative = path_a.relative_to(a)
            path_b = b / relative
            if path_a.suffix not in (".json", ".mcap", ".csv") or path_a.parent.name == ".hydra":
                continue
            if not path_b.exists():
                problems.append(f"{relative}: missing in {b}")
                continue
            checked += 1
            if path_a.suffix == ".json":
                left, right = (untimed(json.loads(p.read_text())) for p in (path_a, path_b))
                if left != right:
                    keys = sorted(k for k in left if left.get(k) != right.get(k))
                    problems.append(f"{relative}: differs in {keys or 'structure'}")
            elif path_a.suffix == ".mcap":
                left_m, right_m = channel_messages(path_a), channel_messages(path_b)
                for topic in sorted(set(left_m) | set(right_m)):
                    if left_m.get(topic) != right_m.get(topic):
                        problems.append(f"{relative}: channel {topic} differs")
            elif _csv_untimed(path_a) != _csv_untimed(path_b):
                problems.append(f"{relative}: differs")
    for line in problems:
        print(line)
    print(f"{checked} files compared, {len(problems)} differences")
    return 1 if problems or checked == 0 else 0


def _csv_untimed(path: Path) -> list[list[str]]:
    rows = [line.split(",") for line in path.read_text().splitlines()]
    keep = [k for k, column in enumerate(rows[0]) if not timed(column)] if rows else []
    return [[row[k] for k in keep if k < len(row)] for row in rows]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("record").add_argument("dir", type=Path)
    both = commands.add_parser("compare")
    both.add_argument("a", type=Path)
    both.add_argument("b", type=Path)
    args = parser.parse_args()
    return record(args.dir) if args.command == "record" else compare(args.a, args.b)


if __name__ == "__main__":
    sys.exit(main())
