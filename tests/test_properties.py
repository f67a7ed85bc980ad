"""Property-based hostile-input tests (hypothesis, issue 9 item 2).

Scenario files (paper and terminal), job CSVs and command lines are mutated at random: keys
dropped, unknown keys, wrong types, signs flipped, NaN and inf, huge numbers, emptied tables,
truncated files, non-UTF-8 bytes. The outcome must always be a clean result or one line naming
the file (or option) and exit 2: never a traceback, never a partial output folder.

Example counts (derandomized, so every run tries the same inputs):
- loaders, in-process: paper scenarios 150, terminal scenarios 150, job CSVs 120, sweep files 100
  (`portsim.sweep.spec.load_sweep`, every point's scenario loaded too; sweeps are not run here:
  each point is a terminal run, covered above);
- whole runs through `portsim.cli.main`: terminal scenarios 10 (`--duration 3`), paper
  scenarios 6 (2 s runs), job CSVs 6, command lines 40.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fixture_paths import FIXTURE_NETWORKS_DIR, FIXTURE_SCENARIOS_DIR
from hostile import assert_one_line, damaged_bytes, leftovers, mutated_document
from portsim.sweep.overrides import dumps as dumps_toml  # the project's TOML writer (round trip tested)
from portsim.cli import main
from portsim.paper.scenario import PAPER_SCENARIO_DIR, load_paper_scenario
from portsim.terminal.scenario import load_terminal_scenario
from portsim.util.errors import PortsimInputError
from portsim.util.output import MARKER_NAME

FAST = dict(deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def _paper_base() -> dict:
    doc = tomllib.loads((PAPER_SCENARIO_DIR / "S1-feedback.toml").read_text())
    doc["simulation"]["duration_s"] = 2.0  # 200 steps: a whole run in well under a second
    doc["controllers"] = {"smc": doc["controllers"]["smc"]}
    doc["paper"] = {"smc": doc["paper"]["smc"]} if "smc" in doc.get("paper", {}) else {}
    return doc


def _terminal_base() -> dict:
    doc = tomllib.loads((FIXTURE_SCENARIOS_DIR / "loop_small_ops.toml").read_text())
    doc["network"] = str(FIXTURE_NETWORKS_DIR / "loop")
    return doc


PAPER_BASE = _paper_base()
TERMINAL_BASE = _terminal_base()
JOBS_CSV = ("job_id,kind,size_ft,crane_id,block_id\nJ1,discharge,40,crane_0,block_0\nJ2,load,20,crane_0,block_0\n"
            "J3,discharge,20,crane_0,block_0\n")


@st.composite
def scenario_bytes(draw, base: dict) -> bytes:
    doc = draw(mutated_document(base))
    text = dumps_toml(doc)
    return draw(damaged_bytes(text)) if draw(st.integers(0, 4)) == 0 else text.encode()


@st.composite
def csv_bytes(draw) -> bytes:
    rows = [r.split(",") for r in JOBS_CSV.strip().split("\n")]
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["cell", "drop_col", "extra_col", "drop_rows", "dup", "blank"]))
        r = draw(st.integers(0, len(rows) - 1))
        if kind == "cell" and rows[r]:
            c = draw(st.integers(0, len(rows[r]) - 1))
            rows[r][c] = draw(st.sampled_from(["", "x", "-1", "40.0", "nan", "inf", "99", "crane_9", "J1", "load ", "\u00e9"]))
        elif kind == "drop_col" and rows[r]:
            rows[r].pop(draw(st.integers(0, len(rows[r]) - 1)))
        elif kind == "extra_col":
            rows[r].append("extra")
        elif kind == "drop_rows":
            rows = rows[: draw(st.integers(0, len(rows)))] or [[]]
        elif kind == "dup" and len(rows) > 1:
            rows.append(list(rows[-1]))
        else:
            rows.insert(r, [])
    text = "\n".join(",".join(r) for r in rows) + "\n"
    return draw(damaged_bytes(text)) if draw(st.booleans()) else text.encode()


def _check_load(load, path: Path, *names: str):
    """load(path) returns, or raises PortsimInputError: one line naming the file."""
    try:
        load(path)
    except PortsimInputError as exc:
        msg = str(exc)
        assert any(n in msg for n in (str(path),) + names), msg
        return msg
    return None


@settings(max_examples=150, **FAST)
@given(data=scenario_bytes(PAPER_BASE))
def test_paper_loader_survives_mutations(data):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.toml"
        path.write_bytes(data)
        _check_load(load_paper_scenario, path)


@settings(max_examples=150, **FAST)
@given(data=scenario_bytes(TERMINAL_BASE))
def test_terminal_loader_survives_mutations(data):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.toml"
        path.write_bytes(data)
        _check_load(load_terminal_scenario, path)


def _with_jobs_csv(d: Path, csv: bytes) -> Path:
    doc = dict(TERMINAL_BASE)
    doc["workload"] = {"jobs_csv": "jobs.csv"}
    (d / "jobs.csv").write_bytes(csv)
    path = d / "s.toml"
    path.write_text(dumps_toml(doc))
    return path


def _sweep_base() -> dict:
    doc = tomllib.loads((FIXTURE_SCENARIOS_DIR.parent / "sweeps" / "loop_sizes.toml").read_text())
    doc["scenario"] = str(FIXTURE_SCENARIOS_DIR / "loop_ops.toml")
    return doc


SWEEP_BASE = _sweep_base()


@settings(max_examples=100, **FAST)
@given(data=scenario_bytes(SWEEP_BASE))
def test_sweep_loader_survives_mutations(data):
    from portsim.sweep.spec import load_sweep

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "sweep.toml"
        path.write_bytes(data)
        _check_load(load_sweep, path, str(FIXTURE_SCENARIOS_DIR / "loop_ops.toml"))


@settings(max_examples=120, **FAST)
@given(csv=csv_bytes())
def test_jobs_csv_loader_survives_mutations(csv):
    with tempfile.TemporaryDirectory() as d:
        path = _with_jobs_csv(Path(d), csv)
        msg = _check_load(load_terminal_scenario, path, str(Path(d) / "jobs.csv"))
        if msg is not None and "jobs" in msg.lower() and str(path) in msg:
            # a bad job list is blamed on the CSV, not the scenario naming it
            assert str(Path(d) / "jobs.csv") in msg or "[workload]" in msg, msg


def _run_checked(argv: list[str], out: Path, capsys, *names: str) -> int:
    """main(argv): 0 with a complete output folder, or 2 with one line and nothing written."""
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc in (0, 2), (rc, err)
    parent = out.parent
    assert leftovers(parent) == [], leftovers(parent)
    if rc == 0:
        assert (out / MARKER_NAME).is_file()
    else:
        assert_one_line(err, *names)
        assert not out.exists()
    return rc


@settings(max_examples=10, **FAST)
@given(data=scenario_bytes(TERMINAL_BASE), fleet=st.sampled_from(["dual", "single"]))
def test_terminal_runs_survive_mutations(data, fleet, capsys):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.toml"
        path.write_bytes(data)
        out = Path(d) / "out"
        _run_checked(["run", str(path), "--duration", "3", "--fleet", fleet, "--out", str(out), "--quiet"], out, capsys,
                     str(path), "--fleet")


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # a gain made 1e6 times larger is valid and diverges
@settings(max_examples=6, **FAST)
@given(data=scenario_bytes(PAPER_BASE))
def test_paper_runs_survive_mutations(data, capsys):
    with tempfile.TemporaryDirectory() as d:
        scen = Path(d) / "scenarios"
        scen.mkdir()
        path = scen / "s.toml"
        path.write_bytes(data)
        out = Path(d) / "out"
        _run_checked(["paper", "--scenarios", str(scen), "--out", str(out), "--quiet"], out, capsys, str(path))


@settings(max_examples=6, **FAST)
@given(csv=csv_bytes())
def test_jobs_csv_runs_survive_mutations(csv, capsys):
    with tempfile.TemporaryDirectory() as d:
        path = _with_jobs_csv(Path(d), csv)
        out = Path(d) / "out"
        _run_checked(["run", str(path), "--duration", "3", "--fleet", "single", "--out", str(out), "--quiet"], out, capsys,
                     str(path), "jobs.csv")


# ---- command lines -----------------------------------------------------------------------------
NUMBERS = ["2", "0", "-1", "inf", "-inf", "nan", "1e300", "x", "", "4294967296", "2147483647", "1.5", "0x10"]


@st.composite
def command_line(draw, where: Path, run_dir: Path) -> list[str]:
    cmd = draw(st.sampled_from(["run", "paper", "replay", "net", "bogus", "--version", "--help"]))
    outs = [str(where / "fresh"), str(where / "a_file"), str(where / "a_file" / "sub"), str(where / "foreign"), ""]
    argv = [cmd]
    if cmd == "run":
        argv += [draw(st.sampled_from([str(FIXTURE_SCENARIOS_DIR / "loop_small_ops.toml"), "no_such_scenario", "x.toml", ""]))]
        argv += ["--duration", draw(st.sampled_from(NUMBERS))]  # always given: a valid run stays seconds long
        if draw(st.booleans()):
            argv += ["--seed", draw(st.sampled_from(NUMBERS))]
        if draw(st.booleans()):
            argv += ["--fleet", draw(st.sampled_from(["dual", "single", "both", "x"]))]
    elif cmd == "paper":
        argv += ["--scenarios", draw(st.sampled_from([str(where / "tiny_paper"), str(where / "a_file"), str(where / "none")]))]
        if draw(st.booleans()):
            argv += ["--only", draw(st.sampled_from(["S1-feedback", "nope", ""]))]
    elif cmd == "replay":
        argv += [draw(st.sampled_from([str(run_dir), str(where / "a_file"), str(where / "none")]))]
        for opt in ("--start", "--end", "--fps", "--fleet"):
            if draw(st.booleans()):
                argv += [opt, draw(st.sampled_from(NUMBERS + ["dual", "single"]))]
        argv += ["--out", draw(st.sampled_from([str(where / "r.gif"), str(where / "r.txt"), str(where / "a_file" / "r.gif"),
                                               str(where / "foreign")]))]
    elif cmd == "net":
        argv += [draw(st.sampled_from(["map", "build", "x"])), draw(st.sampled_from(["no_such_net", ""]))]
    if cmd in ("run", "paper"):  # always an --out: the default (out/NAME) is inside the working directory
        argv += ["--out", draw(st.sampled_from(outs))]
    argv += ["--quiet"] if cmd in ("run", "paper", "replay") else []
    if draw(st.integers(0, 5)) == 0:
        argv.insert(draw(st.integers(1, len(argv))), draw(st.sampled_from(["--bogus", "-x", "--duration", "--", "\u00e9"])))
    return argv


@pytest.fixture(scope="module")
def cli_world(tmp_path_factory):
    where = tmp_path_factory.mktemp("cli")
    (where / "a_file").write_text("precious\n")
    (where / "foreign").mkdir()
    (where / "foreign" / "notes.txt").write_text("mine\n")
    tiny = where / "tiny_paper"
    tiny.mkdir()
    (tiny / "S1-feedback.toml").write_text(dumps_toml(PAPER_BASE))
    run_dir = where / "run"
    assert main(["run", str(FIXTURE_SCENARIOS_DIR / "loop_small_ops.toml"), "--duration", "4", "--out", str(run_dir), "--quiet"]) == 0
    return where, run_dir


def test_command_lines_survive_mutations(cli_world, capsys):
    where, run_dir = cli_world

    @settings(max_examples=40, **FAST)
    @given(argv=command_line(where, run_dir))
    def check(argv):
        for p in (where / "fresh", where / "r.gif", where / "r.txt"):
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
        rc = main(argv)
        cap = capsys.readouterr()
        assert rc in (0, 2), (argv, rc, cap.err)
        if rc == 2:
            assert_one_line(cap.err)
        assert "Traceback" not in cap.err
        # what must survive every command line
        assert (where / "a_file").read_text() == "precious\n"
        assert (where / "foreign" / "notes.txt").read_text() == "mine\n" and os.listdir(where / "foreign") == ["notes.txt"]
        assert leftovers(where) == [] and leftovers(run_dir) == []

    check()
