"""Packaging: the wheel holds every package and the config tree (``conf/`` as ``slcli.conf``).

The fast test reads pyproject.toml's explicit ``[tool.setuptools] packages`` list against the
folders under ``slcli/``; the slow one builds and installs the project non-editable into a fresh
venv and runs a height-map terrain run from another directory, so the map ``valley.csv`` must be
found inside the installed package.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _pyproject() -> dict:
    with open(ROOT / "pyproject.toml", "rb") as handle:
        return tomllib.load(handle)


def test_every_package_under_slcli_is_listed() -> None:
    setuptools = _pyproject()["tool"]["setuptools"]
    listed = set(setuptools["packages"])
    on_disk = {
        ".".join(folder.relative_to(ROOT).parts)
        for top in ("slcli", "hydra_plugins")  # hydra_plugins: slcli's Hydra plugins
        for folder in (ROOT / top).rglob("*")
        if folder.is_dir() and folder.name != "__pycache__" and any(folder.glob("*.py"))
    } | {"slcli"}
    assert on_disk - listed == set(), "packages missing from [tool.setuptools] packages"
    assert listed - on_disk == {"slcli.conf"}, "listed packages that are not folders of slcli/"
    for package in on_disk:
        assert (ROOT / package.replace(".", "/") / "__init__.py").is_file(), package
    # conf/ ships as slcli.conf, with every kind of file a config names
    assert setuptools["package-dir"] == {"slcli.conf": "conf"}
    patterns = setuptools["package-data"]["slcli.conf"]
    suffixes = {path.suffix for path in (ROOT / "conf").rglob("*") if path.is_file()}
    assert {f"**/*{suffix}" for suffix in suffixes} <= set(patterns), suffixes
    assert (ROOT / "conf" / "terrain" / "maps" / "valley.csv").is_file()


@pytest.mark.slow
def test_wheel_installed_into_a_fresh_venv_runs_a_heightmap_run(tmp_path: Path) -> None:
    """``pip install .`` (not editable) into a new venv, then ``slcli run`` from elsewhere.

    The venv sees this environment's dependencies through a path file (so nothing is
    downloaded), not its editable slcli: slcli itself comes from the built wheel.
    """
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(site, "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    install = subprocess.run(
        [str(python), "-m", "pip", "install", "--no-deps", "--quiet", str(ROOT)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert install.returncode == 0, install.stderr[-2000:]

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    where = subprocess.run(
        [
            str(python),
            "-c",
            "import importlib.resources as r, slcli; print(slcli.__file__); "
            "print(r.files('slcli.conf') / 'terrain' / 'maps' / 'valley.csv')",
        ],
        cwd=elsewhere,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    assert all(Path(p).resolve().is_relative_to(venv.resolve()) for p in where), where
    assert Path(where[1]).is_file()

    out = tmp_path / "run"
    run = subprocess.run(
        [
            str(venv / "bin" / "slcli"),
            "run",
            "scenario=terrain_following",
            "terrain=heightmap",
            "scenario.duration_s=2",
            "logging.figures=false",
            f"hydra.run.dir={out}",
        ],
        cwd=elsewhere,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert (out / "summary.json").is_file() and (out / "log.mcap").is_file()
    assert "valley.csv" in (out / ".hydra" / "config.yaml").read_text()
