"""The version is written in pyproject.toml and in slcli.version (the MCAP header's): one value."""

import tomllib
from pathlib import Path

import slcli
from slcli.version import __version__


def test_the_package_version_is_pyprojects() -> None:
    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]
    assert __version__ == slcli.__version__ == project["version"]
