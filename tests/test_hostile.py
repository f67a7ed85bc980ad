"""Issue 9's table, case by case: one line naming the file or option, exit 2, nothing written and
nothing left behind; SIGTERM / SIGINT clean up; output folders carry a marker; SUMO's outputs
have reproducible bytes; output folders run in SUMO wherever they are moved; --version / --help."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fixture_paths import FIXTURE_NETWORKS_DIR, ROOT
from hostile import LOOP, LOOP_OPS, assert_one_line, leftovers, run_main, scenario_copy
from portsim.cli import main
from portsim.paper.scenario import PAPER_SCENARIO_DIR
from portsim.util import signals
from portsim.util.output import MARKER_NAME



# ---- --out ---------------------------------------------------------------------------------------
def test_out_naming_an_existing_file_is_refused_paper(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("x\n")
    rc, err = run_main(capsys, "paper", "--only", "S1-feedback", "--out", f, "--quiet")
    assert rc == 2
    assert assert_one_line(err) == f"portsim: error: --out {f}: is an existing file, not an output folder (refusing to replace it)"
    assert f.read_text() == "x\n" and sorted(os.listdir(tmp_path)) == ["f"]


def test_out_naming_an_existing_file_is_refused_run(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("x\n")
    rc, err = run_main(capsys, "run", LOOP_OPS, "--duration", "10", "--out", f)
    assert rc == 2 and "is an existing file" in assert_one_line(err, f"--out {f}")
    assert f.read_text() == "x\n" and sorted(os.listdir(tmp_path)) == ["f"]


def test_out_below_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "f"
    f.write_text("x\n")
    rc, err = run_main(capsys, "run", LOOP_OPS, "--duration", "10", "--out", f / "sub")
    assert rc == 2
    assert assert_one_line(err) == f"portsim: error: --out {f / 'sub'}: {f} is a file, not a folder"
    assert sorted(os.listdir(tmp_path)) == ["f"]


def test_foreign_folder_refused_portsim_folder_replaced(tmp_path, capsys):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("mine\n")
    rc, err = run_main(capsys, "run", LOOP_OPS, "--duration", "2", "--out", foreign, "--quiet")
    assert rc == 2 and f"--out {foreign}: folder exists and was not written by portsim (no {MARKER_NAME})" in assert_one_line(err)
    assert os.listdir(foreign) == ["thesis.tex"]
    # an empty folder is taken; a folder portsim wrote is replaced as a whole
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["run", str(LOOP_OPS), "--duration", "2", "--out", str(empty), "--quiet", "--fleet", "single"]) == 0
    assert (empty / MARKER_NAME).is_file() and (empty / "jobs.csv").is_file()
    (empty / "stale.txt").write_text("from an old run\n")
    assert main(["run", str(LOOP_OPS), "--duration", "2", "--out", str(empty), "--quiet", "--fleet", "single"]) == 0
    assert not (empty / "stale.txt").exists() and (empty / "jobs.csv").is_file()
    assert leftovers(tmp_path) == []


# ---- options -------------------------------------------------------------------------------------
@pytest.mark.parametrize("option,value,message", [
    ("--duration", "inf", "argument --duration: must be in (0, 1e+06] s (got inf)"),
    ("--duration", "nan", "argument --duration: must be in (0, 1e+06] s (got nan)"),
    ("--duration", "-5", "argument --duration: must be in (0, 1e+06] s (got -5)"),
    ("--duration", "1e300", "argument --duration: must be in (0, 1e+06] s (got 1e300)"),
    ("--duration", "ten", "argument --duration: expected seconds, got 'ten'"),
    ("--seed", "4294967296", "argument --seed: must be in 0..2147483647 (got 4294967296)"),
    ("--seed", "-1", "argument --seed: must be in 0..2147483647 (got -1)"),
])
def test_bad_option_values(tmp_path, capsys, option, value, message):
    out = tmp_path / "out"
    rc, err = run_main(capsys, "run", LOOP_OPS, option, value, "--out", out)
    assert rc == 2
    assert assert_one_line(err) == f"portsim run: error: {message} (see portsim run --help)"
    assert os.listdir(tmp_path) == []


def test_a_bad_option_as_a_process_exits_2_with_one_line(tmp_path):
    """The same through `python -m portsim`, as the issue ran it."""
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "portsim", "run", str(LOOP_OPS), "--duration", "inf", "--out", str(out)],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2 and proc.stdout == ""
    assert assert_one_line(proc.stderr) == ("portsim run: error: argument --duration: must be in (0, 1e+06] s (got inf) "
                                            "(see portsim run --help)")
    assert os.listdir(tmp_path) == []


# ---- scenario files: one schema --------------------------------------------------------------
def test_terminal_speed_min_above_max(tmp_path, capsys):
    p = scenario_copy(tmp_path, "speed_max_mps = 10.0", "speed_max_mps = 10.0\nspeed_min_mps = 11.0")
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2
    assert assert_one_line(err) == f"portsim: error: {p}: [limits] speed_min_mps: must be <= speed_max_mps (10.0)"
    assert sorted(os.listdir(tmp_path)) == ["s.toml"]


RAC = '[controller]\nname = "rac"\n[controller.gains]\n'
SMC_GAINS = 'name = "smc"\n[controller.gains]\neps1 = 0.01\neps2 = 0.01\nxi1 = 0.001\nxi2 = 0.01\nk1 = 1.5\nk2 = 1.5\n'


def test_terminal_rac_with_a_pid_gain(tmp_path, capsys):
    p = scenario_copy(tmp_path, "[controller]\n" + SMC_GAINS, RAC + "lookahead_m = 4.0\nkp_long = 1.0\n")
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2
    assert assert_one_line(err) == (f"portsim: error: {p}: [controller.gains] kp_long: unknown key (gains of 'rac': lookahead_m, "
                                    "heading_m, long_gain, brake_frac, accel_frac, ang_accel_frac, filter_s, delay_s, "
                                    "drift_std_rad, drift_tau_s, position_std_m, heading_std_rad, load_lookahead_m)")
    assert sorted(os.listdir(tmp_path)) == ["s.toml"]


def test_terminal_rac_with_its_own_gains_loads_and_checks_them(tmp_path, capsys):
    from portsim.terminal.scenario import load_terminal_scenario

    p = scenario_copy(tmp_path, "[controller]\n" + SMC_GAINS, RAC + "lookahead_m = 3.0\nbrake_frac = 0.5\n")
    config, _, _ = load_terminal_scenario(p)
    assert config.fleet.controller == "rac"
    assert config.fleet.gains == (("lookahead_m", 3.0), ("brake_frac", 0.5))
    p = scenario_copy(tmp_path, "[controller]\n" + SMC_GAINS, RAC + "brake_frac = 1.5\n")
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2
    assert assert_one_line(err) == f"portsim: error: {p}: [controller.gains] brake_frac: must be in (0, 1] (got 1.5)"


def test_single_agv_twin_carry_is_a_checked_setting(tmp_path):
    from portsim.terminal.scenario import load_terminal_scenario
    from portsim.util.errors import PortsimInputError

    base = scenario_copy(tmp_path).read_text()
    p = tmp_path / "twin.toml"
    p.write_text(base + "\n[single_agv]\ntwin_20ft = false\n")
    config, _, _ = load_terminal_scenario(p)
    assert config.of_fleet("single").vehicle.twin_20ft is False and config.vehicle.twin_20ft is False
    p.write_text(base + '\n[single_agv]\ntwin_20ft = "yes"\n')
    with pytest.raises(PortsimInputError) as exc:
        load_terminal_scenario(p)
    assert str(exc.value) == f"{p}: [single_agv] twin_20ft: expected bool, got str 'yes'"


SHARED_EDITS = [  # (section, key, bad value, the message after "<file>: ")
    ("limits", "speed_min_mps", "11.0", "[limits] speed_min_mps: must be <= speed_max_mps (10.0)"),
    ("limits", "steer_max_deg", "95.0", "[limits] steer_max_deg: must be in (0, 90) (got 95.0)"),
    ("limits", "accel_min_mps2", "1.0", "[limits] accel_min_mps2: must be < 0 (got 1.0)"),
    ("limits", "ang_accel_max_radps2", "-1.0", "[limits] ang_accel_max_radps2: must be a finite number > 0"),  # paper: + ' or "implied"' 
    ("limits", "jerk_max", "3.0", "[limits] jerk_max: unknown key"),
    ("vehicle", "width_m", "0.0", "[vehicle] width_m: must be in (0, 100] (got 0.0)"),
    ("vehicle", "front_overhang_m", '"0.6"', "[vehicle] front_overhang_m: expected a number, got str '0.6'"),
    ("supervisor", "feedback_accel_mps2", "-0.7", "[supervisor] feedback_accel_mps2: must be > 0 (got -0.7)"),
    ("supervisor", "posture_omega_scale", "2.0", "[supervisor] posture_omega_scale: must be in [0, 1] (got 2.0)"),
    ("supervisor", "x_e_lower_m", "5.0", "[supervisor] x_e_lower_m: must be < x_e_upper_m"),
    ("supervisor", "colour", '"red"', "[supervisor] colour: unknown key"),
]


@pytest.mark.parametrize("section,key,value,message", SHARED_EDITS, ids=[f"{s}.{k}" for s, k, *_ in SHARED_EDITS])
def test_same_section_same_check_in_paper_and_terminal(tmp_path, section, key, value, message):
    """One reader per section: the same edit gives the same message in both kinds of scenario."""
    from portsim.paper.scenario import load_paper_scenario
    from portsim.terminal.scenario import load_terminal_scenario
    from portsim.util.errors import PortsimInputError

    for name, text, load in [("paper.toml", (PAPER_SCENARIO_DIR / "S1-feedback.toml").read_text(), load_paper_scenario),
                             ("terminal.toml", scenario_copy(tmp_path).read_text(), load_terminal_scenario)]:
        assert f"\n[{section}]" in text, name
        text = text.replace(f"\n[{section}]", f"\n[{section}]\n{key} = {value}", 1)
        # a key written twice is a TOML error; drop the file's own line for it
        lines = text.split("\n")
        first = lines.index(f"{key} = {value}")
        lines = lines[: first + 1] + [ln for ln in lines[first + 1:] if not ln.startswith(f"{key} =")]
        p = tmp_path / name
        p.write_text("\n".join(lines))
        with pytest.raises(PortsimInputError) as exc:
            load(p)
        assert str(exc.value).startswith(f"{p}: {message}"), (name, str(exc.value))


def test_missing_supervisor_means_no_feedback_in_both(tmp_path):
    from portsim.paper.scenario import load_paper_scenario
    from portsim.terminal.scenario import load_terminal_scenario

    paper = load_paper_scenario(PAPER_SCENARIO_DIR / "S3.toml")  # has no [supervisor]
    text = scenario_copy(tmp_path).read_text()
    a, b = text.index("[supervisor]"), text.index("[driving]")
    p = tmp_path / "nosup.toml"
    p.write_text(text[:a] + text[b:])
    terminal, _, _ = load_terminal_scenario(p)
    for sup in (paper.config.supervisor, terminal.fleet.supervisor):
        assert sup.feedback is False and sup.x_e_upper_m == float("inf") and sup.x_e_lower_m == float("-inf")
        assert sup.feedback_accel_mps2 == 0.7 and sup.stop_decel_mps2 == 1.0 and sup.posture_omega_scale == 0.5


def test_implied_limit_is_for_paper_scenarios_only(tmp_path, capsys):
    p = scenario_copy(tmp_path, "ang_accel_max_radps2 = 5.0", 'ang_accel_max_radps2 = "implied"')
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2
    assert assert_one_line(err) == (f"portsim: error: {p}: [limits] ang_accel_max_radps2: \"implied\" is for paper "
                                    "scenarios only: give a number > 0")


def test_terminal_seed_out_of_sumo_range_in_the_file(tmp_path, capsys):
    p = scenario_copy(tmp_path, "seed = 1\n", "seed = 4294967296\n")
    rc, err = run_main(capsys, "run", p, "--out", tmp_path / "out")
    assert rc == 2
    assert assert_one_line(err) == f"portsim: error: {p}: [simulation] seed: must be in 0..2147483647 (got 4294967296)"


def test_jobs_csv_with_only_a_header_names_the_csv(tmp_path, capsys):
    jobs = tmp_path / "jobs.csv"
    jobs.write_text("job_id,kind,size_ft,crane_id,block_id\n")
    text = scenario_copy(tmp_path).read_text()
    a, b = text.index("[workload]"), text.index("[[cranes]]")
    p = tmp_path / "s.toml"
    p.write_text(text[:a] + '[workload]\njobs_csv = "jobs.csv"\n\n' + text[b:])
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2
    assert assert_one_line(err) == f"portsim: error: {jobs}: no jobs (only a header row)"
    assert sorted(os.listdir(tmp_path)) == ["jobs.csv", "s.toml"]


def test_paper_without_a_paper_table_prints_no_none(tmp_path, capsys):
    text = (PAPER_SCENARIO_DIR / "S1-feedback.toml").read_text()
    scen = tmp_path / "scen"
    scen.mkdir()
    (scen / "S1.toml").write_text(text[: text.index("[paper")])
    assert main(["paper", "--scenarios", str(scen), "--out", str(tmp_path / "out")]) == 0
    table = capsys.readouterr().out
    assert "None" not in table
    header = table.splitlines()[0].split()
    assert header == ["scenario", "controller", "metric", "unit", "paper", "ours"]


# ---- interrupts ----------------------------------------------------------------------------------
@pytest.mark.parametrize("cold", [False, True], ids=["cached-kernel", "cold-kernel"])
@pytest.mark.parametrize("sig,code,word", [(signal.SIGTERM, 143, "terminated (SIGTERM)"), (signal.SIGINT, 130, "interrupted")])
def test_signal_during_run_cleans_up(tmp_path, tmp_path_factory, sig, code, word, cold):
    """`cold`: an empty numba cache, so the signal arrives while the kernels compile (LLVM's ctypes
    callbacks used to swallow it: the run went on, or Python later killed itself with SIGINT)."""
    out = tmp_path / "out"
    env = dict(os.environ)
    if cold:
        env["NUMBA_CACHE_DIR"] = str(tmp_path_factory.mktemp("numba_cache"))
    proc = subprocess.Popen([sys.executable, "-m", "portsim", "run", str(LOOP_OPS), "--duration", "3000", "--out", str(out),
                             "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env)
    deadline = time.monotonic() + 60
    # wait until SUMO writes into the temp folder: the run is under way
    while time.monotonic() < deadline and not any((tmp_path / n / "sumo_dual" / "fcd.xml").is_file()
                                                   for n in os.listdir(tmp_path) if ".tmp-" in n):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    time.sleep(0.5)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    assert assert_one_line(stderr) == f"portsim: {word}; nothing written"
    assert os.listdir(tmp_path) == []


# numba boxes a kernel's arrays through this Python function, called from C on every kernel call
# (36 621 calls in 300 s of the loop fixture's run); the signal is raised inside its Nth call
SIGNAL_IN_C_CALLBACK = """
import runpy, signal, sys
import portsim
import numba.core.serialize as serialize
unpickle, calls = serialize._numba_unpickle, [0]
def signalling_unpickle(*args):
    calls[0] += 1
    if calls[0] == {nth_call}:
        signal.raise_signal({signum})
    return unpickle(*args)
serialize._numba_unpickle = signalling_unpickle
runpy.run_module("portsim", run_name="__main__")
"""


@pytest.mark.parametrize("processes", ["1", "2"])
@pytest.mark.parametrize("sig,code,word", [(signal.SIGTERM, 143, "terminated (SIGTERM)"), (signal.SIGINT, 130, "interrupted")])
def test_signal_inside_a_kernels_python_callback_ends_as_that_signal(tmp_path, sig, code, word, processes):
    """Raised there, the signal's exception leaves the kernel as a SystemError caused by it (CI once
    saw exit 1 and a traceback); it must still end the run as that signal, with nothing written.
    With 2 processes the forked child (the single fleet) counts the same calls and may take it."""
    out = tmp_path / "out"
    script = SIGNAL_IN_C_CALLBACK.format(nth_call=5000, signum=int(sig))
    proc = subprocess.run([sys.executable, "-c", script, "run", str(LOOP_OPS), "--duration", "3000", "--out", str(out),
                           "--quiet", "--processes", processes], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == code, proc.stderr
    assert assert_one_line(proc.stderr) == f"portsim: {word}; nothing written"
    assert os.listdir(tmp_path) == []


# the signal is raised inside a finaliser (which Python can only print and drop), run at the Nth
# call of the same callback
SIGNAL_IN_A_FINALISER = SIGNAL_IN_C_CALLBACK.replace("""        signal.raise_signal({signum})
""", """        class Finalised:
            def __del__(self):
                signal.raise_signal({signum})
        Finalised()
""")


@pytest.mark.parametrize("sig,code,word", [(signal.SIGTERM, 143, "terminated (SIGTERM)"), (signal.SIGINT, 130, "interrupted")])
def test_signal_dropped_in_a_finaliser_still_ends_the_run(tmp_path, sig, code, word):
    """The whole program's path (the hook `main` installs, exit code, cleanup). Here a kernel
    loaded later in the run may raise it first, at its `release()`; the next test pins the loop's
    own `signals.check()`."""
    out = tmp_path / "out"
    script = SIGNAL_IN_A_FINALISER.format(nth_call=5000, signum=int(sig))
    proc = subprocess.run([sys.executable, "-c", script, "run", str(LOOP_OPS), "--duration", "3000", "--out", str(out),
                           "--quiet", "--processes", "1"], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == code, proc.stderr
    assert assert_one_line(proc.stderr) == f"portsim: {word}; nothing written"
    assert os.listdir(tmp_path) == []


def test_the_loop_raises_a_signal_dropped_in_a_finaliser_at_the_same_step():
    """Without `signals.check()` in `Cosimulation.run` the run went on to its end."""
    from fakes import FakeBridge
    from fixture_paths import FIXTURE_SCENARIOS_DIR
    from portsim.cosim.loop import Cosimulation
    from portsim.terminal.scenario import load_terminal_scenario

    config, net, _ = load_terminal_scenario(FIXTURE_SCENARIOS_DIR / "straight_pair.toml")

    class Finalised:
        def __del__(self):
            raise signals.Terminated

    class Bar:
        updates = 0

        def update(self, dt_s):
            self.updates += 1
            if self.updates == 40:
                Finalised()

    bar = Bar()
    with signals.installed(), pytest.raises(signals.Terminated):
        Cosimulation(config, net, FakeBridge()).run(progress=bar)
    assert bar.updates == 40 < round(config.duration_s / config.sumo_step_s)


def test_check_raises_a_dropped_signal_once_and_passes_other_unraisables_on(monkeypatch):
    passed_on = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: passed_on.append(u.exc_type))

    class Finalised:
        def __del__(self):
            raise signals.Terminated

    class Broken:
        def __del__(self):
            raise ValueError("a finaliser's own error")

    with signals.installed():
        signals.check()  # nothing dropped yet
        Broken()
        signals.check()
        Finalised()
        with pytest.raises(signals.Terminated):
            signals.check()
        signals.check()  # raised once
        Finalised()
    signals.check()  # left behind when the block ends
    assert passed_on == [ValueError]
    Finalised()  # outside the block: the host's hook again
    assert passed_on == [ValueError, signals.Terminated]


def test_unwrap_finds_the_signal_behind_system_errors():
    def chained(cause, via_context=False):
        try:
            try:
                raise cause
            except BaseException as inner:
                if via_context:
                    raise SystemError("returned a result with an exception set")
                raise SystemError("returned a result with an exception set") from inner
        except SystemError as outer:
            return outer

    term = signals.Terminated()
    twice = chained(chained(term), via_context=True)
    assert signals.unwrap(twice) is term
    not_a_signal = chained(ValueError("x"))
    assert signals.unwrap(not_a_signal) is not_a_signal
    other = RuntimeError("y")
    assert signals.unwrap(other) is other
    with pytest.raises(signals.Terminated) as info, signals.unwrapped():
        raise twice
    assert info.value is term
    with pytest.raises(SystemError), signals.unwrapped():
        raise not_a_signal


@pytest.mark.parametrize("lock", ["compiler", "llvm"])
@pytest.mark.parametrize("sig,exc", [(signal.SIGINT, KeyboardInterrupt), (signal.SIGTERM, signals.Terminated)])
def test_signal_while_numba_holds_its_lock_waits_for_the_release(sig, exc, lock):
    """What the kernel's listener does: a signal inside numba's compiler or LLVM lock (nested, as
    numba nests them) is raised once, when the outermost lock is released, not inside."""
    from numba.core.compiler_lock import global_compiler_lock
    import numba.core.event as ev

    import portsim.core.kernel  # noqa: F401  registers the listener
    with signals.installed():
        with pytest.raises(exc):
            if lock == "compiler":
                with global_compiler_lock:
                    with global_compiler_lock:
                        os.kill(os.getpid(), sig)
                        time.sleep(0.05)  # the handler has run by now: only noted
                    reached_inner_release = True
                    time.sleep(0.05)
            else:
                ev.start_event("numba:llvm_lock")
                os.kill(os.getpid(), sig)
                time.sleep(0.05)
                reached_inner_release = True
                ev.end_event("numba:llvm_lock")
        assert reached_inner_release
    # and outside a lock it is raised at once
    with signals.installed():
        with pytest.raises(exc):
            os.kill(os.getpid(), sig)
            time.sleep(1)
            pytest.fail("the signal did not arrive")


# ---- reproducible, portable, self-describing outputs ---------------------------------------------
@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("repro")
    for name in ("a", "b"):
        assert main(["run", str(LOOP_OPS), "--duration", "40", "--out", str(base / name), "--quiet"]) == 0
    return base / "a", base / "b"


def _files(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file())


def test_two_runs_match_file_by_file(two_runs):
    a, b = two_runs
    names = _files(a)
    assert names == _files(b)
    for must in ("sumo_dual/fcd.xml", "sumo_single/fcd.xml", "sumo_dual/collisions.xml", "sumo_dual/portsim.sumocfg",
                 "jobs.csv", "carriers.csv", "kpis.json", "figures/kpi_bars.png", MARKER_NAME):
        assert must in names, must
    for n in names:
        assert (a / n).read_bytes() == (b / n).read_bytes(), n


def test_sumo_outputs_hold_no_time_stamp_or_path(two_runs):
    import xml.etree.ElementTree as ET

    a, _ = two_runs
    for fleet in ("dual", "single"):
        for name in ("fcd.xml", "collisions.xml"):
            text = (a / f"sumo_{fleet}" / name).read_text()
            assert text.split("\n")[2] == ("<!-- generated by Eclipse SUMO libsumo 1.28.0 for portsim; the options are in "
                                           "portsim.sumocfg -->"), name
            assert "generated on" not in text and str(a.parent) not in text, name
        values = [e.get("value") for e in ET.parse(a / f"sumo_{fleet}" / "portsim.sumocfg").getroot()]
        assert values[0] == "loop.net.xml" and not any(v.startswith("/") for v in values), values


def test_output_folder_runs_in_sumo_after_a_move(two_runs, tmp_path):
    from portsim.sumo.bridge import _binary

    moved = tmp_path / "elsewhere" / "run"
    shutil.copytree(two_runs[0], moved)
    cfg = (moved / "sumo_dual" / "portsim.sumocfg").read_text()
    assert '<net-file value="loop.net.xml" />' in cfg
    assert (moved / "sumo_dual" / "loop.net.xml").read_bytes() == (FIXTURE_NETWORKS_DIR / "loop" / "loop.net.xml").read_bytes()
    shutil.rmtree(two_runs[0].parent / "gone", ignore_errors=True)
    (moved / "sumo_dual" / "fcd.xml").unlink()
    proc = subprocess.run([_binary("sumo"), "-c", "portsim.sumocfg", "--end", "2"], cwd=moved / "sumo_dual",
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert '<timestep time="1.00"/>' in (moved / "sumo_dual" / "fcd.xml").read_text()  # the network alone ran


def test_version_and_help(capsys):
    import portsim

    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"portsim {portsim.__version__}\n"
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    for cmd, what in [("paper", "reproduce every scenario of the seed paper"), ("run", "co-simulate a terminal scenario"),
                      ("replay", "animate a finished run"), ("net", "build or draw a terminal road network")]:
        line = next((ln for ln in text.splitlines() if ln.strip().startswith(cmd + " ")), "")
        assert what in line, (cmd, text)
    assert "Layer 6" not in text and "exit codes: 0 done, 2 bad input" in text


def test_version_as_a_process():
    proc = subprocess.run([sys.executable, "-m", "portsim", "--version"], capture_output=True, text=True, cwd=ROOT)
    import portsim

    assert proc.returncode == 0 and proc.stdout == f"portsim {portsim.__version__}\n"


def test_ctrl_c_while_the_network_parses_is_not_a_bad_file(monkeypatch):
    """A bad network file is an input error (exit 2); Ctrl-C in the middle of parsing it is not."""
    import sumolib

    from portsim.network.net import load_net

    def interrupted(*args, **kwargs):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("returned a result with an exception set") from exc

    monkeypatch.setattr(sumolib.net, "readNet", interrupted)
    with pytest.raises(KeyboardInterrupt):
        load_net(FIXTURE_NETWORKS_DIR / "loop" / "loop.net.xml")


def test_the_docking_study_raises_a_dropped_signal_after_the_batch():
    from portsim.paper.docking_study import SETTINGS, run_study

    class Finalised:
        def __del__(self):
            raise KeyboardInterrupt

    class Bar:
        updates = 0

        def update(self, n):
            self.updates += n
            Finalised()

    bar = Bar()
    with signals.installed(), pytest.raises(KeyboardInterrupt):
        run_study(4, seed=1, settings=SETTINGS[:1], batch=2, progress=bar)
    assert bar.updates == 1


# ---- networks unfit for the fleets: `portsim run` refuses them as `net check` does --------------
def _loop_copy(tmp_path: Path, edges: tuple[str, str] = ("", ""), points: tuple[str, str] = ("", "")) -> Path:
    """The loop fixture with one edit to its edges (rebuilt) or its handover points."""
    from portsim.network.net import build_network

    d = tmp_path / "loop"
    shutil.copytree(LOOP, d)
    for name, (old, new) in (("loop.edg.xml", edges), ("handover_points.toml", points)):
        if old:
            f = d / name
            assert f.read_text().count(old) == 1, old
            f.write_text(f.read_text().replace(old, new))
    if edges[0]:
        build_network(d)
    return d


def test_run_refuses_lanes_narrower_than_the_widest_agv_and_its_margins(tmp_path, capsys):
    d = _loop_copy(tmp_path, edges=('id="east" from="se" to="ne" numLanes="1" width="4"',
                                    'id="east" from="se" to="ne" numLanes="1" width="3.2"'))
    p = scenario_copy(tmp_path, network=d)
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2
    assert assert_one_line(err) == (f"portsim: error: {p}: network: {d / 'loop.net.xml'}: lane east_0 is 3.20 m wide, "
                                    f"below 3.5 m (the widest AGV and 0.25 m each side); 1 more lane too narrow "
                                    f"(`portsim net check {d}`)")
    assert sorted(os.listdir(tmp_path)) == ["loop", "s.toml"]


def test_run_refuses_a_corner_tighter_than_an_agv_steers(tmp_path, capsys):
    # the east edge's 20 m arc into the yard replaced by a 3 m one
    arc = ("300.00,100.00 299.83,102.61 299.32,105.18 298.48,107.65 297.32,110.00 295.87,112.18 294.14,114.14 "
           "292.18,115.87 290.00,117.32 287.65,118.48 285.18,119.32 282.61,119.83 280.00,120.00")
    d = _loop_copy(tmp_path, edges=(arc, "300.00,117.00 299.60,118.50 298.50,119.60 297.00,120.00 280.00,120.00"))
    p = scenario_copy(tmp_path, network=d)
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2
    line = assert_one_line(err)
    assert line.startswith(f"portsim: error: {p}: network: {d / 'loop.net.xml'}: edge east: radius ")
    assert line.endswith(f"is below the small AGV's minimum 7.14 m (`portsim net check {d}`)")
    # a 15 m AGV that steers less tightly than the small one is the one named
    p = scenario_copy(tmp_path, "[fleets]", "[single_agv]\nsteer_max_deg = 20.0\n\n[fleets]", network=d, name="s2.toml")
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2 and "is below the 15 m AGV's minimum 12.36 m" in assert_one_line(err)


@pytest.mark.parametrize("pos_m, turn_rad", [(275.0, 0.74), (5.0, 0.12)], ids=["on-the-arc", "just-past-a-bend"])
def test_run_refuses_a_handover_point_on_a_bend(tmp_path, capsys, pos_m, turn_rad):
    """A pair docked 0.9 m off on the arc (0.47 of its dockings within tolerance, a 15 m AGV all),
    every move counted; just past the corner, 24-27 mm off. The path turns under the 15 m AGV
    (7.5 m either side of pos_m, the longest docked carrier)."""
    d = _loop_copy(tmp_path, points=('edge_id = "quay"\nlane_index = 0\npos_m = 150.0',
                                     f'edge_id = "quay"\nlane_index = 0\npos_m = {pos_m}'))
    p = scenario_copy(tmp_path, network=d)
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2
    line = assert_one_line(err)
    prefix = f"portsim: error: {p}: network: {d / 'handover_points.toml'}: point crane_0: the path from "
    assert line.startswith(prefix)
    turn = float(line.split(" turns ")[1].split(" rad")[0])
    assert turn == pytest.approx(turn_rad, abs=0.01)
    assert line.endswith(" rad under a docked carrier (15.0 m about pos_m); a handover needs a straight stretch: "
                         f"move the point or straighten the lane (`portsim net check {d}`)")
    assert sorted(os.listdir(tmp_path)) == ["loop", "s.toml"]


def test_a_network_name_not_found_names_where_it_was_looked_for(tmp_path, capsys, monkeypatch):
    from portsim.util.resources import search_dirs

    monkeypatch.chdir(tmp_path)
    p = scenario_copy(tmp_path, 'network = "' + str(LOOP) + '"', 'network = "mynet"')
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    looked = " or ".join(str(d) for d in search_dirs("networks"))
    assert rc == 2 and assert_one_line(err) == f"portsim: error: {p}: network: network folder 'mynet' not found in {looked}"
    shutil.copytree(LOOP, tmp_path / "mynet")  # beside the scenario: a bare name is not looked up there
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2 and assert_one_line(err) == (f"portsim: error: {p}: network: network folder 'mynet' not found in "
                                                f"{looked}; the folder beside the scenario is network = \"./mynet\"")


# ---- output folders that would delete inputs or leave folders behind ------------------------------
@pytest.mark.parametrize("inside", ["scenario", "jobs CSV", "network folder"])
def test_an_output_folder_holding_the_runs_inputs_is_refused(tmp_path, capsys, inside):
    """Replacing it would delete them: a scenario copied into an earlier run's folder was gone
    after the next run with the same --out."""
    prev = tmp_path / "prev"
    rc, _ = run_main(capsys, "run", scenario_copy(tmp_path), "--duration", "2", "--processes", "1", "--quiet", "--out", prev)
    assert rc == 0
    network = LOOP
    if inside == "network folder":
        network = prev / "loop"
        shutil.copytree(LOOP, network)
    p = scenario_copy(prev if inside == "scenario" else tmp_path, network=network, name="mine.toml")
    given = {"scenario": p, "network folder": network}
    if inside == "jobs CSV":
        jobs = prev / "jobs_in.csv"
        jobs.write_text("job_id,kind,size_ft,crane_id,block_id\nJ1,discharge,40,crane_0,block_0\n")
        text = p.read_text()
        a, b = text.index("[workload]"), text.index("[[cranes]]")
        p.write_text(text[:a] + f'[workload]\njobs_csv = "{jobs}"\n\n' + text[b:])
        given["jobs CSV"] = jobs
    before = sorted(os.listdir(prev))
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--processes", "1", "--quiet", "--out", prev)
    assert rc == 2
    assert assert_one_line(err) == (f"portsim: error: --out {prev}: holds the {inside} {given[inside]}, which replacing "
                                    "the folder would delete; choose another output folder")
    assert sorted(os.listdir(prev)) == before


def test_paper_refuses_an_output_folder_holding_its_scenarios(tmp_path, capsys):
    scen = tmp_path / "out" / "scen"
    scen.mkdir(parents=True)
    (tmp_path / "out" / MARKER_NAME).write_text("")  # an earlier output folder of portsim's
    shutil.copy(PAPER_SCENARIO_DIR / "S1-feedback.toml", scen)
    rc, err = run_main(capsys, "paper", "--scenarios", scen, "--out", tmp_path / "out", "--quiet")
    assert rc == 2 and "holds the scenario folder" in assert_one_line(err)
    assert os.listdir(scen) == ["S1-feedback.toml"]  # (it was deleted with the folder before)


@pytest.mark.parametrize("how", ["input error", "interrupted"])
def test_a_failed_run_removes_the_parent_folders_it_made_for_out(tmp_path, capsys, monkeypatch, how):
    """`--out new1/new2/out` of a run that fails (or is interrupted) leaves no new1/."""
    import portsim.terminal.run as terminal_run

    out = tmp_path / "new1" / "new2" / "out"
    if how == "input error":  # the out name too long for the file system once the temp suffix is added
        out = tmp_path / "new1" / "new2" / ("o" * 250)
    else:
        def interrupted(*args, **kwargs):
            raise KeyboardInterrupt

        monkeypatch.setattr(terminal_run, "run_fleets", interrupted)
    rc, err = run_main(capsys, "run", scenario_copy(tmp_path), "--duration", "2", "--processes", "1", "--quiet", "--out", out)
    assert rc == (2 if how == "input error" else 130), err
    assert sorted(os.listdir(tmp_path)) == ["s.toml"]


@pytest.mark.parametrize("out, why", [("", "'': empty; give a folder name"), ("b" * 300, "File name too long")])
def test_an_empty_or_overlong_out_is_one_line(tmp_path, capsys, monkeypatch, out, why):
    monkeypatch.chdir(tmp_path)
    p = scenario_copy(tmp_path)
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", out)
    assert rc == 2
    line = assert_one_line(err)
    assert line.startswith("portsim: error: --out ") and line.endswith(why)
    assert sorted(os.listdir(tmp_path)) == ["s.toml"]


# ---- values the loader used to pass on to a traceback, a hang or a wrong result ---------------------
OUT_OF_BOUNDS = [  # (old text, new text, the message after "<file>: "); each once a traceback or a hang
    ("gross_rate_moves_per_h = 35.0", "gross_rate_moves_per_h = 1e-306",  # AssertionError (cycle inf)
     "[cranes.0] gross_rate_moves_per_h: must be in [0.0036, 3600] (got 1e-306)"),
    ("[fleets]", "[yard_crane]\ncv = 1e-170\n\n[fleets]",  # ZeroDivisionError mid-run
     "[yard_crane] cv: must be 0 (deterministic) or in [1e-06, 10] (got 1e-170)"),
    ("[fleets]", "[yard_crane]\ncv = 1e200\n\n[fleets]",  # OverflowError mid-run
     "[yard_crane] cv: must be 0 (deterministic) or in [1e-06, 10] (got 1e+200)"),
    ("[docking]", "[yielding]\nsample_step_m = 1e-9\n\n[docking]",  # MemoryError mid-run
     "[yielding] sample_step_m: 1e-09 cuts lookahead_m (45) into more than 10000 samples"),
    ("[docking]", "[yielding]\nlookahead_m = 1e300\n\n[docking]",  # ValueError mid-run
     "[yielding] lookahead_m: must be in (0, 1000] (got 1e+300)"),
    ("spacing_m = 12.2", "spacing_m = 1e300",  # ValueError mid-run
     "[formation] spacing_m: must be in (0, 100] (got 1e+300)"),
    ("sumo_step_s = 0.1\ncontrol_step_s = 0.01", "sumo_step_s = 0.0001\ncontrol_step_s = 0.0001",  # SUMO's error, a TraCI traceback
     "[simulation] sumo_step_s: 0.0001: SUMO steps in whole milliseconds: give a multiple of 0.001 s"),
    ("sumo_step_s = 0.1\ncontrol_step_s = 0.01", "sumo_step_s = 0.0125\ncontrol_step_s = 0.0125",  # SUMO rounded it: FCD to 13 s of 20
     "[simulation] sumo_step_s: 0.0125: SUMO steps in whole milliseconds: give a multiple of 0.001 s"),
    ("fcd_period_s = 1.0", "fcd_period_s = 1e300",  # a TraCI traceback
     "[simulation] fcd_period_s: must be in (0, 1e+06] s (got 1e+300)"),
    ("fcd_period_s = 1.0", "fcd_period_s = 0.25",  # SUMO's warnings on a finished run
     "[simulation] fcd_period_s: 0.25: SUMO writes FCD at its steps: give a multiple of sumo_step_s (0.1)"),
    ("lane_output_interval_s = 10.0", "lane_output_interval_s = 1e-9",
     "[simulation] lane_output_interval_s: must be in [sumo_step_s (0.1), 1e+06] s (got 1e-09)"),
    ("n_jobs = 6", "n_jobs = 100000000",  # 2.8 GB and still loading after 120 s
     "[workload] n_jobs: must be in 1..1000000 (got 100000000)"),
    ("width_m = 2.5", "width_m = 1e5", "[vehicle] width_m: must be in (0, 100] (got 100000.0)"),  # ran, 1 collision
]


@pytest.mark.parametrize("old,new,message", OUT_OF_BOUNDS, ids=[n.split("\n")[-1] if n.startswith("[") else n.split("\n")[0]
                                                               for _o, n, _m in OUT_OF_BOUNDS])
def test_out_of_bounds_values_are_refused_at_load(tmp_path, capsys, old, new, message):
    p = scenario_copy(tmp_path, old, new)
    rc, err = run_main(capsys, "run", p, "--duration", "20", "--processes", "1", "--out", tmp_path / "out")
    assert rc == 2
    assert assert_one_line(err) == f"portsim: error: {p}: {message}"
    assert sorted(os.listdir(tmp_path)) == ["s.toml"]


def _jobs_scenario(tmp_path: Path, csv_bytes: bytes) -> tuple[Path, Path]:
    jobs = tmp_path / "jobs.csv"
    jobs.write_bytes(csv_bytes)
    text = scenario_copy(tmp_path).read_text()
    a, b = text.index("[workload]"), text.index("[[cranes]]")
    p = tmp_path / "s.toml"
    p.write_text(text[:a] + '[workload]\njobs_csv = "jobs.csv"\n\n' + text[b:])
    return p, jobs


HEADER = b"job_id,kind,size_ft,crane_id,block_id\n"


@pytest.mark.parametrize("body, message", [
    (HEADER + b"J1,discharge," + b"2" * 140_000 + b",crane_0,block_0\n",  # _csv.Error traceback
     "not a readable jobs CSV (field larger than field limit (131072))"),
    (b"job_id,kind,size_ft,crane_id,block_id,job_id\nJ1,discharge,20,crane_0,block_0,J2\n",  # the second taken silently
     "row 1: column 'job_id' twice"),
    (HEADER + b"J1,discharge,+20,crane_0,block_0\n",  # int("+20") == 20
     "row 2 column 'size_ft': '+20' is not one of 20, 40, 45"),
    (HEADER + b'J1,discharge,20,crane_0,"block_0\n',  # an unclosed quote, accepted
     "not a readable jobs CSV (unexpected end of data)"),
])
def test_jobs_csv_defects_are_one_line(tmp_path, capsys, body, message):
    p, jobs = _jobs_scenario(tmp_path, body)
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2
    assert assert_one_line(err) == f"portsim: error: {jobs}: {message}"


def test_a_jobs_csv_with_a_byte_order_mark_loads(tmp_path):
    """Excel's "CSV UTF-8" starts with one; it was read into the first column's name."""
    from portsim.terminal.scenario import load_terminal_scenario

    p, _ = _jobs_scenario(tmp_path, b"\xef\xbb\xbf" + HEADER + b"J1,discharge,40,crane_0,block_0\n")
    config, _, _ = load_terminal_scenario(p)
    assert [(j.job_id, j.size_ft) for j in config.workload.jobs] == [("J1", 40)]


def test_a_jobs_csv_name_with_a_nul_is_one_line(tmp_path, capsys):
    text = scenario_copy(tmp_path).read_text()
    a, b = text.index("[workload]"), text.index("[[cranes]]")
    p = tmp_path / "s.toml"
    p.write_text(text[:a] + '[workload]\njobs_csv = "a\\u0000b.csv"\n\n' + text[b:])
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2 and assert_one_line(err).endswith("cannot read jobs CSV (embedded null byte)")


@pytest.mark.parametrize("table, text, message", [
    ("point", "point = [1, 2]\n", "key 'point': entry #1 is not a table (write [[point]] tables)"),
    ("buffer", "buffer = [1]\n", "buffer #1: not a table (write [[buffer]] tables)"),
])
def test_handover_entries_that_are_not_tables_are_one_line(tmp_path, table, text, message):
    from portsim.network.net import load_buffers, load_handover_points
    from portsim.util.errors import PortsimInputError

    d = tmp_path / "loop"
    shutil.copytree(LOOP, d)
    hp = d / "handover_points.toml"
    hp.write_text(text if table == "point" else text + hp.read_text())
    with pytest.raises(PortsimInputError) as info:
        (load_handover_points if table == "point" else load_buffers)(d)  # AttributeError before
    assert str(info.value) == f"{hp}: {message}"


@pytest.mark.parametrize("missions", ["[{a = 1}]", "[[1]]", "[]"])
def test_mission_lists_that_are_not_point_ids_are_one_line(tmp_path, missions):
    import re

    from portsim.terminal.scenario import load_terminal_scenario
    from portsim.util.errors import PortsimInputError

    src = ROOT / "scenarios" / "terminal_a_missions.toml"
    text = src.read_text().replace('network = "terminal_a"', f'network = "{ROOT / "networks" / "terminal_a"}"')
    first = re.search(r"missions = \[[^\]]*\]", text)
    p = tmp_path / "m.toml"
    p.write_text(text[:first.start()] + f"missions = {missions}" + text[first.end():])
    with pytest.raises(PortsimInputError) as info:
        load_terminal_scenario(p)  # TypeError (unhashable) before; [] docked nothing
    assert str(info.value).startswith(f"{p}: [units.0] missions: must be a non-empty list of handover point ids (got ")


def test_control_characters_in_an_error_line_are_escaped(tmp_path, capsys):
    """A NUL in a network name was printed raw on stderr."""
    p = scenario_copy(tmp_path, 'network = "' + str(LOOP) + '"', 'network = "lo\\u0000op\\u001b"')
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    line = assert_one_line(err)
    assert rc == 2 and "lo\\x00op\\x1b" in line and all(c >= " " for c in line)


@pytest.mark.parametrize("p2_pos_m, overlaps", [(150.0, True), (137.9, True), (136.5, False)])
def test_units_that_would_start_on_top_of_each_other_are_refused(tmp_path, p2_pos_m, overlaps):
    """P1's pair spans 137.2..150.6 m of bypass_0 (leader's front axle at 150, the follower's rear
    axle 12.2 m behind it, 0.6 m overhangs): P2 on P1's place started in a SUMO collision at 0.1 s."""
    from portsim.terminal.scenario import load_terminal_scenario
    from portsim.util.errors import PortsimInputError

    src = ROOT / "scenarios" / "terminal_a_missions.toml"
    text = src.read_text().replace('network = "terminal_a"', f'network = "{ROOT / "networks" / "terminal_a"}"')
    p = tmp_path / "m.toml"
    p.write_text(text.replace('start_pos_m = 110.0', f'start_pos_m = {p2_pos_m}', 1))
    if not overlaps:
        load_terminal_scenario(p)
        return
    with pytest.raises(PortsimInputError) as info:
        load_terminal_scenario(p)
    lo = p2_pos_m - 12.2 - 0.6
    assert str(info.value) == (f"{p}: [units.1] start_pos_m: unit 'P2' would start on top of unit 'P1' on 'bypass_0' "
                               f"({lo:.1f}..{p2_pos_m + 0.6:.1f} m against 137.2..150.6 m)")


@pytest.mark.parametrize("uid", ["P\\n1", "P\\u00e91", "P.1", ""])
def test_a_unit_id_that_is_no_sumo_vehicle_id_is_refused(tmp_path, uid):
    from portsim.terminal.scenario import load_terminal_scenario
    from portsim.util.errors import PortsimInputError

    src = ROOT / "scenarios" / "terminal_a_missions.toml"
    text = src.read_text().replace('network = "terminal_a"', f'network = "{ROOT / "networks" / "terminal_a"}"')
    p = tmp_path / "m.toml"
    p.write_text(text.replace('id = "P1"', f'id = "{uid}"', 1))
    with pytest.raises(PortsimInputError, match=r"\[units.0\] id: must be letters, digits, _ - \(a SUMO vehicle id"):
        load_terminal_scenario(p)


@pytest.mark.parametrize("option, value", [("--duration", "1_0"), ("--seed", "\u0663"), ("--seed", "1_0"),
                                           ("--duration", "\u0661\u0660")])
def test_numbers_python_reads_but_a_user_does_not_write_are_refused(tmp_path, capsys, option, value):
    """int() and float() take '1_0' and Arabic-Indic digits: a typo or a paste, not a number."""
    rc, err = run_main(capsys, "run", scenario_copy(tmp_path), option, value, "--out", tmp_path / "out")
    assert rc == 2 and f"argument {option}: expected " in assert_one_line(err)


def test_a_network_path_that_is_a_file_says_so(tmp_path, capsys):
    (tmp_path / "loop").write_text("not a folder")
    p = scenario_copy(tmp_path, 'network = "' + str(LOOP) + '"', 'network = "./loop"')
    rc, err = run_main(capsys, "run", p, "--duration", "2", "--out", tmp_path / "out")
    assert rc == 2 and assert_one_line(err) == f"portsim: error: {p}: network: {tmp_path / 'loop'} is a file, not a network folder"


@pytest.mark.parametrize("step_s, fcd_s", [("0.1", 1.0), ("0.4", 1.2), ("0.3", 1.2), ("0.15", 1.05), ("2.0", 2.0)])
def test_the_default_fcd_period_is_a_whole_number_of_steps(tmp_path, step_s, fcd_s):
    """Unset, it was 1.0 s whatever the step: a 0.3 or 0.4 s step was refused, naming a key the
    user never wrote."""
    from portsim.terminal.scenario import load_terminal_scenario

    p = scenario_copy(tmp_path, "sumo_step_s = 0.1\ncontrol_step_s = 0.01\nseed = 1\nlane_output_interval_s = 10.0\n"
                                "fcd_period_s = 1.0",
                      f"sumo_step_s = {step_s}\ncontrol_step_s = 0.05\nseed = 1\nlane_output_interval_s = 10.0")
    config, _, _ = load_terminal_scenario(p)
    assert config.fcd_period_s == pytest.approx(fcd_s, abs=1e-12)


def test_nested_signal_blocks_give_the_host_its_unraisable_hook_back(monkeypatch):
    """The hook the outer block replaced was kept in a global that a nested block overwrote with
    portsim's own: after both, portsim's hook called itself (RecursionError on any finaliser error)."""
    def host(unraisable):
        pass

    monkeypatch.setattr(sys, "unraisablehook", host)
    with signals.installed():
        with signals.installed():
            assert sys.unraisablehook is signals._dropped
        assert sys.unraisablehook is signals._dropped and signals._host_unraisablehook is host
    assert sys.unraisablehook is host


def test_a_mission_scenario_is_checked_for_its_small_agvs_only(tmp_path):
    """Only small AGVs run its [[units]]: a 3.2 m lane (too narrow for a 15 m AGV's 3 m and its
    margins, wide enough for a 2.5 m AGV's) is no reason to refuse it."""
    from portsim.network.net import build_network
    from portsim.terminal.scenario import load_terminal_scenario

    d = tmp_path / "straight"
    shutil.copytree(FIXTURE_NETWORKS_DIR / "straight", d)
    for f in d.glob("*.edg.xml"):
        f.write_text(f.read_text().replace('width="4"', 'width="3.2"'))
    build_network(d)
    from fixture_paths import FIXTURE_SCENARIOS_DIR

    text = (FIXTURE_SCENARIOS_DIR / "straight_pair.toml").read_text().replace('"../networks/straight"', f'"{d}"')
    p = tmp_path / "s.toml"
    p.write_text(text)
    config, net, _ = load_terminal_scenario(p)
    assert min(lane.getWidth() for e in net.getEdges() for lane in e.getLanes()) == pytest.approx(3.2)
