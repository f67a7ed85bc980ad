"""`portsim run` with the two fleets side by side (the second in a forked child, `terminal.run.
run_fleets`) writes the same bytes as one after the other (`--processes 1`); `util.forked` carries a
child's result, its exception and nothing of its callbacks back."""
from __future__ import annotations

import filecmp
import os
import subprocess
import sys
from pathlib import Path

import pytest

from portsim.util import forked
from portsim.util.errors import PortsimInputError

DURATION_S = "30"  # pairs dispatched, formed and on their way in both fleets: every output file has rows


def _run(out: Path, *extra: str) -> None:
    subprocess.run([sys.executable, "-m", "portsim", "run", "terminal_a", "--duration", DURATION_S, "--out", str(out),
                    "--quiet", *extra], check=True)


def _files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


@pytest.mark.skipif(not forked.available(), reason="no fork on this platform: run_fleets runs serially")
def test_side_by_side_and_serial_write_the_same_bytes(tmp_path):
    _run(tmp_path / "parallel", "--processes", "2")
    _run(tmp_path / "serial", "--processes", "1")
    names = _files(tmp_path / "serial")
    assert names == _files(tmp_path / "parallel")
    # fcd.xml of both fleets, every CSV, kpis.json, the figures and the report
    assert {"sumo_dual/fcd.xml", "sumo_single/fcd.xml", "kpis.json", "jobs.csv", "report.html"} <= set(names)
    _, mismatch, errors = filecmp.cmpfiles(tmp_path / "serial", tmp_path / "parallel", names, shallow=False)
    assert mismatch == [] and errors == []
    import pandas as pd

    jobs = pd.read_csv(tmp_path / "serial" / "jobs.csv")
    assert set(jobs.fleet) == {"dual", "single"} and jobs.carrier_ids.notna().groupby(jobs.fleet).sum().min() > 0


def _pid_and_closure(k: int):
    def inner():  # a callback into the child's state: comes back as None
        return k

    return {"pid": os.getpid(), "k": k * k, "callback": inner, "kept": [inner, len]}


def _bad_input(path: str):
    raise PortsimInputError(f"{path}: [fleets] small_agvs: must be even")


def test_forked_returns_the_childs_value_without_its_closures():
    with forked.Forked(_pid_and_closure, 7) as child:
        got = child.result()
    assert got["pid"] != os.getpid()
    assert got["k"] == 49
    assert got["callback"] is None and got["kept"] == [None, len]  # module-level functions stay


def test_forked_raises_the_childs_exception_in_the_parent():
    with forked.Forked(_bad_input, "scenarios/x.toml") as child:
        with pytest.raises(PortsimInputError, match=r"^scenarios/x.toml: \[fleets\] small_agvs: must be even$"):
            child.result()


def test_forked_child_killed_is_an_error_not_a_value():
    import signal

    with forked.Forked(lambda: os.kill(os.getpid(), signal.SIGKILL)) as child:
        with pytest.raises(forked.ChildFailed, match="exit code -9"):
            child.result()


@pytest.mark.parametrize("cores,load,spare", [(2, 0.2, True), (2, 1.4, True), (2, 1.5, False), (2, 3.9, False),
                                              (4, 3.4, True), (1, 0.0, False)])
def test_a_second_process_only_where_the_load_leaves_a_core(monkeypatch, cores, load, spare):
    monkeypatch.setattr(os, "cpu_count", lambda: cores)
    monkeypatch.setattr(os, "getloadavg", lambda: (load, 0.0, 0.0))
    assert forked.spare_core() is spare
