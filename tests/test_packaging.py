"""portsim as a user installs it: a wheel in a fresh venv, run from outside the checkout.

The wheel must carry the networks and scenarios (`portsim/_data/`); the run must find them
without the source tree. Dependencies come from the test environment's site-packages (a
`.pth` line), so nothing is downloaded; the editable install there is not processed (a `.pth`
file inside a path added by another `.pth` is not read), so `portsim` can only come from the wheel.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    src = tmp_path_factory.mktemp("src")  # a copy: the build writes build/ and *.egg-info next to its sources
    for name in ("pyproject.toml", "setup.py", "README.md", "portsim", "networks", "scenarios", "sweeps"):
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        elif (ROOT / name).is_file():
            shutil.copy2(ROOT / name, src / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(src)],
                   check=True, capture_output=True)
    (whl,) = out.glob("portsim-*.whl")
    return whl


def test_the_wheel_carries_the_data_folders(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for rel in ("networks/terminal_a/terminal_a.net.xml", "networks/terminal_a/handover_points.toml",
                "scenarios/terminal_a.toml", "scenarios/paper/S3.toml"):
        assert f"portsim/_data/{rel}" in names, rel
    assert not any(n.startswith("tests/") or "/tests/" in n for n in names)  # fixtures stay out


def test_installed_wheel_runs_terminal_a_outside_the_checkout(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    new_site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                   check=True, capture_output=True, text=True).stdout.strip())
    (new_site / "_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SUMO_HOME")}
    # without PYTHONPATH for pip too: a checkout on it (its portsim.egg-info) reads as installed
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q", str(wheel)],
                   check=True, capture_output=True, env=env)
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = subprocess.run([str(py), "-c", "import portsim; print(portsim.__file__)"], cwd=work, env=env,
                           check=True, capture_output=True, text=True).stdout.strip()
    assert Path(where).is_relative_to(env_dir), where
    run = subprocess.run([str(py), "-m", "portsim", "run", "terminal_a", "--duration", "60", "--out", "D", "--quiet"],
                         cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    kpis = json.loads((work / "D" / "kpis.json").read_text())
    assert set(kpis) >= {"dual", "single"}
    assert (work / "D" / "comparison.csv").is_file()
