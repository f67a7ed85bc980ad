"""Issue 18's hostile run, defect by defect (D1-D19 and the last bullet): each bad input exits 2
with one line naming the file and key (or the option), writes nothing and prints no traceback.
Everything here is refused before a simulation runs, except the two Ctrl-C cases (D10, D11)."""
from __future__ import annotations

import errno
import io
import math
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fixture_paths import FIXTURE_NETWORKS_DIR, FIXTURE_SCENARIOS_DIR, ROOT
from hostile import LOOP, LOOP_OPS, assert_one_line, leftovers, run_main, scenario_copy
from portsim.cli import main
from portsim.paper.scenario import PAPER_SCENARIO_DIR
from portsim.util.output import MARKER_NAME

SWEEPS = FIXTURE_SCENARIOS_DIR.parent / "sweeps"


def truncated_loop(tmp_path: Path) -> Path:
    d = tmp_path / "nets" / "loop"
    shutil.copytree(LOOP, d)
    net = d / "loop.net.xml"
    net.write_bytes(net.read_bytes()[:2000])
    return d


# ---- D1: a truncated .net.xml ---------------------------------------------------------------------
@pytest.mark.parametrize("command", ["check", "map", "run"])
def test_d1_truncated_net_is_one_line_naming_the_file(tmp_path, capsys, command):
    d = truncated_loop(tmp_path)
    out = tmp_path / "out"
    if command == "run":
        p = scenario_copy(tmp_path, network=d)
        rc, err = run_main(capsys, "run", p, "--duration", "30", "--out", out)
        line = assert_one_line(err, str(p))
        assert f"{p}: network: " in line
    else:
        argv = ["net", command, d] + (["--out", out / "m.png"] if command == "map" else [])
        rc, err = run_main(capsys, *argv)
        line = assert_one_line(err)
    assert rc == 2
    assert f"{d / 'loop.net.xml'}: not a readable SUMO network (SAXParseException" in line
    assert not out.exists() and leftovers(tmp_path) == []
    assert not (d / "loop.png").exists()


# ---- D2: net check's options ----------------------------------------------------------------------
@pytest.mark.parametrize("option,value", [
    ("--single-length", "-15"), ("--single-length", "0"), ("--small-length", "inf"), ("--steer-max-deg", "0"),
    ("--steer-max-deg", "90"), ("--steer-max-deg", "-35"), ("--small-agvs", "-1"), ("--small-agvs", "0"),
    ("--small-agvs", "1"), ("--single-agvs", "0"), ("--single-agvs", "1e3"), ("--wheelbase", "0"),
    ("--wheelbase", "nan"), ("--wheelbase", "1e400"), ("--small-length", "six"),
])
def test_d2_net_check_option_out_of_bounds(capsys, option, value):
    rc = main(["net", "check", str(LOOP), option, value])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    line = assert_one_line(err, f"argument {option}:")
    assert line.startswith("portsim net check: error: ") and (f"(got {value})" in line or "expected" in line), line


def test_d2_wheelbase_not_shorter_than_the_agv(capsys):
    rc, err = run_main(capsys, "net", "check", LOOP, "--wheelbase", "7", "--small-length", "6.2")
    assert rc == 2
    assert assert_one_line(err) == "portsim: error: --wheelbase 7: must be shorter than --small-length (6.2 m)"


@pytest.mark.parametrize("pitch,length", [(-13.0, -15.0), (0.0, 6.2), (math.nan, 6.2), (8.2, math.inf)])
def test_d2_buffer_spots_refuse_a_pitch_that_would_never_end(pitch, length):
    from portsim.network.net import BufferStretch

    stretch = BufferStretch("quay", 0, 10.0, 100.0)
    assert len(stretch.spots(8.2, 6.2)) > 0
    with pytest.raises(ValueError, match="bay pitch and vehicle length must be finite and > 0"):
        stretch.spots(pitch, length)


# ---- D3: --out at a mount point -------------------------------------------------------------------
def test_d3_out_at_a_mount_point_refused_before_the_run(tmp_path, capsys, monkeypatch):
    import portsim.util.output as output

    mount = tmp_path / "mnt"
    mount.mkdir()
    real = os.path.ismount
    monkeypatch.setattr(output.os.path, "ismount", lambda p: Path(p) == mount or real(p))
    rc, err = run_main(capsys, "run", LOOP_OPS, "--duration", "30", "--out", mount)
    assert rc == 2
    assert assert_one_line(err) == f"portsim: error: --out {mount}: is a mount point; give a folder inside it (e.g. {mount / 'run'})"
    assert os.listdir(mount) == [] and sorted(os.listdir(tmp_path)) == ["mnt"]


def test_d3_a_failed_rename_is_one_line_and_nothing_written(tmp_path, monkeypatch):
    from portsim.util.errors import PortsimInputError
    from portsim.util.output import atomic_output_dir

    out = tmp_path / "out"
    real_rename = Path.rename

    def busy(self, target):
        if Path(target) == out:
            raise OSError(errno.EBUSY, "Device or resource busy")
        return real_rename(self, target)

    monkeypatch.setattr(Path, "rename", busy)
    with pytest.raises(PortsimInputError) as exc:
        with atomic_output_dir(out) as tmp:
            (tmp / "kpis.json").write_text("{}")
    assert str(exc.value) == f"--out {out}: cannot put the output folder in place (Device or resource busy); nothing written"
    assert os.listdir(tmp_path) == []


# ---- D4 / D5: paper --------------------------------------------------------------------------------
def paper_copy(tmp_path: Path, old: str, new: str) -> Path:
    text = (PAPER_SCENARIO_DIR / "S1-feedback.toml").read_text()
    assert text.count(old) == 1, old
    scen = tmp_path / "scen"
    scen.mkdir(exist_ok=True)
    (scen / "S1.toml").write_text(text.replace(old, new))
    return scen


@pytest.mark.parametrize("pose,word", [("[nan, 0.0, 0.0]", "element 0"), ("[0.0, inf, 0.0]", "element 1"),
                                       ("[0.0, 0.0, nan]", "angle must be finite"), ('[0.0, 0.0, "-pi/0"]', "angle"),
                                       ("[1e300, 0.0, 0.0]", "element 0")])
def test_d4_paper_pose_not_finite(tmp_path, capsys, pose, word):
    scen = paper_copy(tmp_path, "[leader]\npose = [0.0, 0.0, 0.0]", f"[leader]\npose = {pose}")
    out = tmp_path / "out"
    rc, err = run_main(capsys, "paper", "--scenarios", scen, "--out", out, "--quiet")
    assert rc == 2
    line = assert_one_line(err, f"{scen / 'S1.toml'}: [leader] pose: ")
    assert word in line
    assert not out.exists() and capsys.readouterr().out == ""


def test_d5_paper_scenarios_of_an_empty_folder(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    out = tmp_path / "out"
    rc, err = run_main(capsys, "paper", "--scenarios", empty, "--out", out)
    assert rc == 2
    assert assert_one_line(err) == f"portsim: error: {empty}: no scenario files (*.toml) in the folder"
    assert not out.exists()


# ---- D6: cross-section bounds ------------------------------------------------------------------
@pytest.mark.parametrize("old,new,message", [
    ("cruise_speed_mps = 6.0", "cruise_speed_mps = 6.0\ndecel_mps2 = 9.0",
     "[driving] decel_mps2: 9 exceeds -[limits] accel_min_mps2 (6)"),
    ("cruise_speed_mps = 6.0", "cruise_speed_mps = 25.0", "[driving] cruise_speed_mps: 25 exceeds [limits] speed_max_mps (10)"),
    ("cruise_speed_mps = 6.0", "cruise_speed_mps = 6.0\naccel_mps2 = 2.0",
     "[driving] accel_mps2: 2 exceeds [limits] accel_max_mps2 (1)"),
    ("cruise_speed_mps = 6.0", "cruise_speed_mps = 6.0\nyaw_accel_radps2 = 6.0",
     "[driving] yaw_accel_radps2: 6 exceeds [limits] ang_accel_max_radps2 (5)"),
    ("[docking]\n", "[docking]\nsettle_speed_mps = 11.0\n", "[docking] settle_speed_mps: 11 exceeds [limits] speed_max_mps (10)"),
    ("[driving]\n", "[yielding]\nbrake_mps2 = 7.0\n\n[driving]\n", "[yielding] brake_mps2: 7 exceeds -[limits] accel_min_mps2 (6)"),
    ("spacing_m = 12.2", "spacing_m = 6.0", "[formation] spacing_m: 6 does not exceed the AGV's length"),
])
def test_d6_cross_section_bound_names_both_keys(tmp_path, capsys, old, new, message):
    p = scenario_copy(tmp_path, old, new)
    out = tmp_path / "out"
    rc, err = run_main(capsys, "run", p, "--duration", "30", "--out", out)
    assert rc == 2
    assert assert_one_line(err).startswith(f"portsim: error: {p}: {message}")
    assert not out.exists()


def test_d6_paper_plan_beyond_the_limits(tmp_path, capsys):
    text = (PAPER_SCENARIO_DIR / "S1-feedback.toml").read_text()
    i = text.index("[[plan]]")
    j = text.index("accel_mps2", i)
    k = text.index("\n", j)
    scen = tmp_path / "scen"
    scen.mkdir()
    (scen / "S1.toml").write_text(text[:j] + "accel_mps2 = 3.0" + text[k:])
    rc, err = run_main(capsys, "paper", "--scenarios", scen, "--out", tmp_path / "out")
    assert rc == 2
    assert "[plan.0] accel_mps2: 3 exceeds [limits] accel_max_mps2 (1)" in assert_one_line(err, str(scen / "S1.toml"))
    assert not (tmp_path / "out").exists()


# ---- D7: sweep --out of someone else's --------------------------------------------------------------
def tiny_sweep(tmp_path: Path) -> Path:
    text = (SWEEPS / "loop_single.toml").read_text().replace('"../scenarios/loop_ops.toml"',
                                                               f'"{FIXTURE_SCENARIOS_DIR / "loop_ops.toml"}"')
    p = tmp_path / "sw.toml"
    p.write_text(text)
    return p


def test_d7_sweep_out_a_foreign_folder(tmp_path, capsys):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("mine\n")
    rc, err = run_main(capsys, "sweep", tiny_sweep(tmp_path), "--out", foreign, "--duration", "5", "--seeds", "1")
    assert rc == 2
    assert assert_one_line(err) == (f"portsim: error: --out {foreign}: folder exists and was not written by portsim "
                                    f"(no {MARKER_NAME}); remove it or choose another")
    assert os.listdir(foreign) == ["thesis.tex"]


def test_d7_a_sweep_folder_is_marked_from_its_first_stored_run(tmp_path):
    from portsim.sweep.store import RunStore

    out = tmp_path / "sweep"
    RunStore(out).write("single-s1-x", {"status": "ok"}, None, {})
    assert (out / MARKER_NAME).is_file()
    # so the next sweep into it is not refused as someone else's
    from portsim.util.output import check_store_dir

    assert check_store_dir(out) == out


# ---- D8: --scheduler not an address --------------------------------------------------------------------
@pytest.mark.parametrize("address", ["notaurl", "tcp://", "tcp://host", "tcp://host:99999", "http://x:1", ":::", ""])
def test_d8_scheduler_not_an_address(tmp_path, capsys, address):
    out = tmp_path / "out"
    t0 = time.monotonic()
    rc, err = run_main(capsys, "sweep", tiny_sweep(tmp_path), "--scheduler", address, "--out", out)
    assert rc == 2 and time.monotonic() - t0 < 10  # no wait for a cluster that cannot exist
    line = assert_one_line(err, "argument --scheduler: not a Dask scheduler address like tcp://host:8786")
    assert line.startswith("portsim sweep: error: ")
    assert not out.exists()


def test_d8_a_client_is_never_made_on_a_malformed_address(monkeypatch):
    from portsim.sweep import execute
    from portsim.util.errors import PortsimInputError

    import distributed

    monkeypatch.setattr(distributed, "Client", lambda *a, **k: pytest.fail("a Client was made"))
    with pytest.raises(PortsimInputError, match=r"^--scheduler notaurl: not a Dask scheduler address"):
        with execute.dask_client(None, "notaurl"):
            pass


# ---- D9: --workers beyond the machine ---------------------------------------------------------------
class _Stop(Exception):
    pass


@pytest.mark.parametrize("asked", [None, "1000", "1024"])
def test_d9_workers_capped_at_the_cores_with_one_warning(tmp_path, capsys, monkeypatch, asked):
    import contextlib

    from portsim.cli import sweep as sweep_cli
    from portsim.sweep import execute

    seen = {}

    @contextlib.contextmanager
    def fake_client(workers, scheduler):
        seen["workers"] = workers
        raise _Stop()
        yield

    monkeypatch.setattr(execute, "dask_client", fake_client)
    cores = sweep_cli.machine_cores()
    argv = ["sweep", str(tiny_sweep(tmp_path)), "--out", str(tmp_path / "out"), "--duration", "5"]
    with pytest.raises(_Stop):
        main(argv + (["--workers", asked] if asked else []))
    assert seen["workers"] == cores
    err = capsys.readouterr().err
    if asked and int(asked) > cores:
        assert assert_one_line(err) == (f"portsim: warning: --workers {asked}: more than the {cores} cores here "
                                        f"(each run takes one); using {cores}")
    else:
        assert err == ""


@pytest.mark.parametrize("value", ["0", "-1", "1025", "1e9", "two"])
def test_d9_workers_out_of_range(tmp_path, capsys, value):
    out = tmp_path / "out"
    rc, err = run_main(capsys, "sweep", tiny_sweep(tmp_path), "--workers", value, "--out", out)
    assert rc == 2
    assert_one_line(err, "argument --workers:")
    assert not out.exists()


# ---- D10: Ctrl-C mid-sweep ------------------------------------------------------------------------------
def _stored_runs(out: Path) -> int:
    runs = out / "runs"
    return len([d for d in runs.iterdir() if not d.name.startswith(".")]) if runs.is_dir() else 0


@pytest.mark.parametrize("when", ["starting", "running"])
def test_d10_ctrl_c_mid_sweep(tmp_path, when):
    """SIGINT to the whole process group, as a terminal sends it: one line, exit 130, no worker
    traceback, and the message says what stays (the stored runs, or nothing). Runs of an hour (about
    5 s each on a quiet machine; the 8 of 60 s took 4.4 s in all, so the signal could land after
    the last run) keep the sweep going when the signal comes."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "portsim", "sweep", str(tiny_sweep(tmp_path)), "--out", str(out),
                             "--seeds", "2", "--duration", "3600", "--workers", "2", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, start_new_session=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        deadline = time.monotonic() + 120
        if when == "starting":  # the workers are importing: the cluster is not up yet
            time.sleep(4.0)
        else:
            while time.monotonic() < deadline and _stored_runs(out) < 1:
                assert proc.poll() is None, proc.communicate()
                time.sleep(0.2)
            time.sleep(0.5)
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "leaked" not in stderr, stderr
    line = assert_one_line(stderr)
    n = _stored_runs(out)
    if n:
        assert line == (f"portsim: interrupted; {n} of 8 runs stored in {out / 'runs'} are kept (the same command resumes "
                        "and rebuilds runs.csv and summary.csv)")
        assert (out / MARKER_NAME).is_file() and not (out / "runs.csv").exists()
    else:
        assert line in ("portsim: interrupted; no run finished, nothing written", "portsim: interrupted; nothing written")
        assert not out.exists()


# ---- D11: Ctrl-C while SUMO is spoken to over traci -------------------------------------------------
class _HalfSentConnection:
    """A traci connection a Ctrl-C cut in mid-message: its close fails as traci's did."""

    def __init__(self, error):
        self.error = error
        self._socket = io.BytesIO()
        self._socket.settimeout = lambda s: None
        self._label = "portsim-test"
        self._process = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])

    def close(self, wait=False):
        raise self.error


@pytest.mark.parametrize("error", [struct.error("unpack requires a buffer of 4 bytes"), BrokenPipeError(32, "Broken pipe"),
                                   ConnectionResetError(104, "reset")])
def test_d11_closing_a_cut_traci_connection_raises_nothing_and_ends_sumo(error, monkeypatch):
    from portsim.sumo import bridge

    monkeypatch.setattr(bridge, "TRACI_CLOSE_TIMEOUT_S", 0.2)
    conn = _HalfSentConnection(error)
    bridge._close_traci(conn)  # no exception out of the cleanup
    assert conn._socket is None and conn._process.poll() is not None  # socket dropped, the process ended


# ---- D12 / D19: replay of a damaged run folder -------------------------------------------------------
def fake_run(tmp_path: Path) -> Path:
    """A run folder of the loop, hand-written: two FCD timesteps per fleet, the logs replay reads."""
    d = tmp_path / "run"
    for fleet, vid, vtype in (("dual", "A01", "small_agv"), ("single", "S01", "single_agv")):
        s = d / f"sumo_{fleet}"
        s.mkdir(parents=True)
        shutil.copy(LOOP / "loop.net.xml", s / "loop.net.xml")
        (s / "portsim.sumocfg").write_text('<configuration>\n    <net-file value="loop.net.xml" />\n</configuration>\n')
        (s / "fcd.xml").write_text('<fcd-export>\n' + "".join(
            f'  <timestep time="{t:.2f}">\n    <vehicle id="{vid}" type="{vtype}" x="{50 + t}" y="0.00" angle="90.00"/>\n'
            '  </timestep>\n' for t in (0.0, 1.0)) + '</fcd-export>\n')
    (d / "carriers.csv").write_text("fleet,carrier_id,state,start_s,end_s\ndual,A01,empty,0,1\nsingle,S01,idle,0,1\n")
    (d / "jobs.csv").write_text("fleet,job_id,size_ft,pickup_done_s,dropoff_done_s,carrier_ids\ndual,J1,20,,,\n")
    (d / "handover_points.csv").write_text("point_id,kind,x_m,y_m\ncrane_0,crane,150,0\nblock_0,block,150,120\n")
    return d


def test_the_hand_written_run_folder_replays(tmp_path, capsys):
    run = fake_run(tmp_path)
    assert main(["replay", str(run), "--out", str(tmp_path / "r.gif"), "--quiet"]) == 0
    assert (tmp_path / "r.gif").stat().st_size > 1000


@pytest.mark.parametrize("name,content,message", [
    ("carriers.csv", "fleet,carrier,state,start_s,end_s\ndual,A01,empty,0,1\n",
     "carriers.csv: column 'carrier_id' missing (expected carrier_id, state, start_s, end_s)"),
    ("carriers.csv", "fleet,carrier_id,state,start_s,end_s\ndual,A01,empty,zero,1\n",
     "carriers.csv: column 'start_s', row 2: not a number ('zero')"),
    ("carriers.csv", "fleet,carrier_id,state,start_s,end_s\ndual,A01,empty,,1\n", "carriers.csv: column 'start_s', row 2: empty"),
    ("carriers.csv", "fleet,carrier_id,state,start_s,end_s\nsingle,S01,idle,0,1\ndual,A01,flying,0,1\n",
     "carriers.csv: column 'state', row 3: unknown state 'flying' (known: idle, empty, loaded, docking, waiting, handover)"),
    ("carriers.csv", "fleet,carrier_id,sta", "carriers.csv: column 'state' missing"),
    ("carriers.csv", "", "carriers.csv: not a readable CSV (No columns to parse from file)"),
    ("carriers.csv", b"\xff\xfe\x00", "carriers.csv: not a readable CSV ('utf-8' codec can't decode byte 0xff"),
    ("jobs.csv", "garbage\n", "jobs.csv: column 'pickup_done_s' missing"),
    ("jobs.csv", "fleet,pickup_done_s,dropoff_done_s,carrier_ids,size_ft\ndual,5,6,A01,\n",
     "jobs.csv: column 'size_ft': empty for a picked-up job"),
    ("handover_points.csv", "point_id,kind,x_m,y_m\ncrane_0,crane,x,0\n", "handover_points.csv: column 'x_m', row 2: not a number ('x')"),
    ("sumo_dual/fcd.xml", '<fcd-export>\n  <timestep time="0.00">\n    <vehic', "sumo_dual/fcd.xml: not a readable SUMO FCD file"),
    ("sumo_dual/portsim.sumocfg", "<configuration>", "sumo_dual/portsim.sumocfg: missing or unreadable (it names the network)"),
    ("sumo_dual/loop.net.xml", (LOOP / "loop.net.xml").read_bytes()[:2000],
     "sumo_dual/loop.net.xml: not a readable SUMO network (SAXParseException"),
])
def test_d12_replay_of_a_malformed_run_file(tmp_path, capsys, name, content, message):
    run = fake_run(tmp_path)
    f = run / name
    f.write_bytes(content if isinstance(content, bytes) else content.encode())
    out = tmp_path / "r.gif"
    rc, err = run_main(capsys, "replay", run, "--out", out, "--quiet")
    assert rc == 2
    assert assert_one_line(err).startswith(f"portsim: error: {run / message.split(':')[0]}:{message.split(':', 1)[1]}")
    assert not out.exists() and leftovers(tmp_path) == []


def test_d19_replay_with_the_dual_fcd_missing(tmp_path, capsys):
    run = fake_run(tmp_path)
    (run / "sumo_dual" / "fcd.xml").unlink()
    rc, err = run_main(capsys, "replay", run, "--out", tmp_path / "r.gif", "--quiet")
    assert rc == 2
    assert assert_one_line(err) == (f"portsim: error: {run / 'sumo_dual' / 'fcd.xml'}: missing (the dual fleet's positions); "
                                    "--fleet single replays the single fleet")
    assert not (tmp_path / "r.gif").exists()
    # asked for by name, the single fleet still replays
    assert main(["replay", str(run), "--fleet", "single", "--out", str(tmp_path / "s.gif"), "--quiet"]) == 0


# ---- D13: net map --out ----------------------------------------------------------------------------
def test_d13_net_map_out(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x\n")
    (tmp_path / "SOMEDIR").mkdir()
    for out, message in [("m.txt", "--out m.txt: expected a file name ending in .png, .svg, .pdf"),
                         ("noext", "--out noext: expected a file name ending in .png, .svg, .pdf"),
                         ("afile/m.png", f"--out afile/m.png: {tmp_path / 'afile'} is a file, not a folder"),
                         ("SOMEDIR", "--out SOMEDIR: is a folder, expected a file name ending in .png, .svg, .pdf")]:
        rc, err = run_main(capsys, "net", "map", LOOP, "--out", out)
        assert rc == 2 and assert_one_line(err) == f"portsim: error: {message}", out
    assert sorted(os.listdir(tmp_path)) == ["SOMEDIR", "afile"] and os.listdir("SOMEDIR") == []
    assert not (LOOP / "loop.png").exists()
    # a good name: written in one piece, the path printed resolved
    assert main(["net", "map", str(LOOP), "--out", "m.PNG"]) == 0
    assert capsys.readouterr().out == f"{tmp_path / 'm.PNG'}\n"
    assert sorted(os.listdir(tmp_path)) == ["SOMEDIR", "afile", "m.PNG"]


# ---- D14: a handover point no lane reaches ----------------------------------------------------------
def test_d14_unreachable_handover_point_refused_before_the_run(tmp_path, capsys):
    island = FIXTURE_NETWORKS_DIR / "loop_island"
    p = scenario_copy(tmp_path, network=island)
    out = tmp_path / "out"
    t0 = time.monotonic()
    rc, err = run_main(capsys, "run", p, "--duration", "30", "--out", out)
    assert rc == 2 and time.monotonic() - t0 < 20
    assert assert_one_line(err) == (f"portsim: error: {p}: network: {island / 'handover_points.toml'}: crane_0 cannot reach "
                                    f"block_island along the network's lanes (4 unreachable pairs; `portsim net check {island}` "
                                    "lists them)")
    assert not out.exists()


# ---- D16: a fault that starts outside the run -------------------------------------------------------
@pytest.mark.parametrize("extra,start", [(["--duration", "60"], "100"), ([], "500"), (["--duration", "60"], "-1")])
def test_d16_fault_start_outside_the_run(tmp_path, capsys, extra, start):
    p = scenario_copy(tmp_path)
    p.write_text(p.read_text() + f'\n[[faults]]\nagv = "random"\nstart_s = {start}\nduration_s = 10\n')
    out = tmp_path / "out"
    rc, err = run_main(capsys, "run", p, *extra, "--out", out)
    assert rc == 2
    bound = "--duration 60" if extra else "[simulation] duration_s = 120"
    assert assert_one_line(err) == (f"portsim: error: {p}: [faults.0] start_s: must be in [0, {bound}) (a start outside the run) "
                                    f"(got {float(start)})")
    assert not out.exists()


# ---- D17: sweep --help and the progress bar ----------------------------------------------------------
def test_d17_sweep_help_has_no_doubled_percent(capsys):
    assert main(["sweep", "--help"]) == 0
    text = capsys.readouterr().out
    assert "95% CI" in text and "%%" not in text


def test_d17_progress_in_simulated_seconds_is_rounded(monkeypatch):
    from portsim.util import progress as progress_mod

    buf = io.StringIO()
    buf.isatty = lambda: True
    monkeypatch.setattr(progress_mod.sys, "stderr", buf)
    with progress_mod.progress(60.0, "run", unit="s") as bar:
        for _ in range(18):
            bar.update(0.1)
        bar.refresh()
    text = buf.getvalue()
    assert "1.8/60.0 s" in text and "0000000" not in text, text
    buf.truncate(0)
    with progress_mod.progress(4, "sweep (runs)", unit="run") as bar:  # a count stays a count
        bar.update(1)
        bar.refresh()
    assert "1/4" in buf.getvalue()


# ---- D18: a run shorter than one SUMO step ------------------------------------------------------------
@pytest.mark.parametrize("duration", ["0.05", "0.099"])
def test_d18_duration_under_one_sumo_step(tmp_path, capsys, duration):
    p = scenario_copy(tmp_path)
    out = tmp_path / "out"
    rc, err = run_main(capsys, "run", p, "--duration", duration, "--out", out)
    assert rc == 2
    assert assert_one_line(err) == (f"portsim: error: --duration {duration}: shorter than one SUMO step ({p}: [simulation] "
                                    "sumo_step_s = 0.1); the run would simulate nothing")
    assert not out.exists()


def test_d18_sweep_duration_under_one_sumo_step(tmp_path, capsys):
    out = tmp_path / "out"
    rc, err = run_main(capsys, "sweep", tiny_sweep(tmp_path), "--duration", "0.05", "--out", out)
    assert rc == 2
    assert "shorter than one SUMO step" in assert_one_line(err)
    assert not out.exists()


# ---- the last bullet -------------------------------------------------------------------------------
def test_docking_study_seed_bounded_as_for_run(tmp_path, capsys):
    out = tmp_path / "ds"
    rc, err = run_main(capsys, "docking-study", "--seed", "2147483648", "--out", out)
    assert rc == 2
    assert assert_one_line(err) == ("portsim docking-study: error: argument --seed: must be in 0..2147483647 (got 2147483648) "
                                    "(see portsim docking-study --help)")
    assert not out.exists()
    assert main(["docking-study", "--help"]) == 0
    assert "--quiet" in capsys.readouterr().out


def test_a_network_folder_under_another_name_says_what_is_required(tmp_path, capsys):
    d = tmp_path / "my_copy"
    shutil.copytree(LOOP, d)
    for argv in (["net", "check", d], ["net", "map", d, "--out", tmp_path / "m.png"]):
        rc, err = run_main(capsys, *argv)
        assert rc == 2
        assert assert_one_line(err) == (f"portsim: error: {d / 'my_copy.net.xml'}: network file not found; found loop.net.xml: "
                                        "the net file must be named after its folder (rename it to my_copy.net.xml, or "
                                        "the folder to loop)")
    p = scenario_copy(tmp_path, network=d)
    rc, err = run_main(capsys, "run", p, "--duration", "30", "--out", tmp_path / "out")
    assert rc == 2 and "the net file must be named after its folder" in assert_one_line(err, f"{p}: network: ")
    assert sorted(os.listdir(tmp_path)) == ["my_copy", "s.toml"]


def test_net_build_of_a_shipped_network_refuses_to_write_into_the_package(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no networks/ here: terminal_a is found only among the shipped ones
    shipped = ROOT / "networks" / "terminal_a"
    before = sorted(os.listdir(shipped))
    rc, err = run_main(capsys, "net", "build", "terminal_a")
    assert rc == 2
    assert assert_one_line(err).startswith(f"portsim: error: network 'terminal_a': only the shipped copy {shipped} exists")
    assert sorted(os.listdir(shipped)) == before and os.listdir(tmp_path) == []
