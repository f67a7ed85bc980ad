"""Packaging beyond pyproject.toml: the top-level data folders travel inside the wheel.

`networks/`, `scenarios/` and `sweeps/` stay at the checkout's top level (where users and the
tests look for them) and are installed as `portsim/_data/<folder>/` (found through
`portsim.util.resources`). Everything else is declared in pyproject.toml.
"""
from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).resolve().parent
DATA_FOLDERS = ("networks", "scenarios", "sweeps")
data_packages = {f"portsim._data.{name}": name for name in DATA_FOLDERS if (HERE / name).is_dir()}

setup(
    packages=find_packages(include=["portsim", "portsim.*"]) + list(data_packages),
    package_dir=data_packages,
    package_data={pkg: ["**/*"] for pkg in data_packages},
    include_package_data=False,
)
