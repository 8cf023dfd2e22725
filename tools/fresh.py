"""Run the README's two quick-start blocks literally on a fresh clone, as a new user would.

Clones the committed tree (HEAD of this checkout, or ``--repo``) into a temporary folder, makes a
new venv there, and runs each ``bash`` block under "## Quick start" in order with the venv
active, printing each block's exit code and wall time. ``--cold`` also gives uv an empty cache
(the download a machine that never installed slcli makes). Exits non-zero when a block fails.

    python tools/fresh.py [--repo DIR] [--cold] [--keep]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BLOCK = re.compile(r"^```(?:bash|sh)\n(.*?)^```", re.MULTILINE | re.DOTALL)


def quick_start_blocks(readme: str) -> list[str]:
    """The code blocks of the README's "## Quick start" section, in order."""
    start = readme.index("\n## Quick start")
    end = readme.find("\n## ", start + 1)
    section = readme[start : end if end >= 0 else len(readme)]
    return [match.group(1) for match in BLOCK.finditer(section)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repo", type=Path, default=Path(__file__).resolve().parents[1])
    parser.add_argument("--cold", action="store_true", help="an empty uv cache")
    parser.add_argument("--keep", action="store_true", help="keep the clone")
    args = parser.parse_args()

    work = Path(tempfile.mkdtemp(prefix="slcli-fresh-"))
    clone = work / "slcli"
    subprocess.run(["git", "clone", "--quiet", str(args.repo), str(clone)], check=True)
    commit = subprocess.run(
        ["git", "-C", str(clone), "rev-parse", "--short", "HEAD"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    venv = work / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)

    env = {
        key: value
        for key, value in os.environ.items()
        if not key.startswith(("VIRTUAL_ENV", "UV_", "NUMBA_", "CONDA"))
    }
    env["VIRTUAL_ENV"] = str(venv)
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env['PATH']}"
    if args.cold:
        env["UV_CACHE_DIR"] = str(work / "uv-cache")

    blocks = quick_start_blocks((clone / "README.md").read_text())
    print(f"fresh clone of {commit} in {clone}, new venv {venv}, {len(blocks)} blocks")
    failed = 0
    for number, block in enumerate(blocks, start=1):
        print(f"--- block {number}:\n{block.rstrip()}", flush=True)
        began = time.monotonic()
        result = subprocess.run(["bash", "-e", "-c", block], cwd=clone, env=env)
        elapsed = time.monotonic() - began
        print(f"--- block {number}: exit {result.returncode} in {elapsed:.0f} s", flush=True)
        failed += result.returncode != 0
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 1 if failed or len(blocks) != 2 else 0


if __name__ == "__main__":
    sys.exit(main())
