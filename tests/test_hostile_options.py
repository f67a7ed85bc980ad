"""Property tests of the option parsers (issue 18 item 2): for any text given to an option of
`net check`, `sweep`, `replay`, `docking-study` or `paper` (negative, zero, nan, inf, huge,
non-numeric, whitespace, control characters), the parser either accepts a value within the bounds
its --help documents, or exits 2 with one line naming the option and no traceback.

Only the argparse layer and the checks that run before any work (`main` on a folder that does
not exist, the heavy step replaced by a stub) are exercised: no simulation runs here."""
from __future__ import annotations

import contextlib
import io
import math

import pytest
from hypothesis import HealthCheck, example, given, settings, strategies as st

from fixture_paths import FIXTURE_SCENARIOS_DIR
from portsim.cli import build_parser, main

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# text a user (or a script gone wrong) puts after an option
HOSTILE_TEXT = ["nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e400", "-1e400", "1e-400", "0", "-0", "0.0", "-0.0",
                "1", "-1", "2", "2147483647", "2147483648", "4294967296", "9" * 30, "1e3", "1_000", "0x10", " 5", "5 ",
                "5\n", "\t7\r\n", "1\n2", "", " ", "ten", "pi", "-pi/0", "\u0663", "\u00e9\u6f22", "5e", "--", "-x",
                "1,5", "1.5.5", "+3", "\x00", "a\nb", "-1\n", " 0\r\n", "\n1e9\n"]


def numbers_as_text():
    return st.one_of(
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.floats(allow_nan=False, allow_infinity=False).map(lambda v: f"{v:g}"),
        st.integers(min_value=-(2**70), max_value=2**70).map(str),
        st.integers(min_value=-3, max_value=12_000).map(str),
    )


VALUES = st.one_of(numbers_as_text(), st.sampled_from(HOSTILE_TEXT), st.text(max_size=12))


def parse(argv: list[str]):
    """(namespace or None, exit code or None, stderr) of `build_parser().parse_args(argv)`."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            return build_parser().parse_args(argv), None, err.getvalue()
        except SystemExit as exc:
            return None, exc.code, err.getvalue()


def assert_refused(code, err: str, prog: str, option: str) -> None:
    assert code == 2, (code, err)
    assert "Traceback" not in err
    lines = err.split("\n")
    assert len(lines) == 2 and lines[1] == "", repr(err)  # one line, newline-terminated
    assert lines[0].startswith(f"{prog}: error: "), err
    assert option in lines[0], (option, err)
    assert lines[0].endswith(f"(see {prog} --help)"), err


def plain_number(text: str) -> float | None:
    """The value of `text` when it is an ordinary decimal number as a person types it."""
    try:
        v = float(text)
    except ValueError:
        return None
    return v if text == text.strip() and text.isascii() and "_" not in text and math.isfinite(v) else None


def check_float_option(argv_head: list[str], prog: str, option: str, dest: str, ok) -> None:
    """Either a float `ok(value)` holds for, or a refusal naming `option`."""

    def run(text: str):
        ns, code, err = parse([*argv_head, f"{option}={text}"])
        if ns is not None:
            v = getattr(ns, dest)
            assert isinstance(v, float) and math.isfinite(v) and ok(v), (text, v)
            assert err == ""
        else:
            assert_refused(code, err, prog, f"argument {option}")
            n = plain_number(text)
            assert n is None or not ok(n), f"{option}={text!r} is within the documented bounds but was refused: {err}"

    return run


def check_int_option(argv_head: list[str], prog: str, option: str, dest: str, lo: int, hi: int):
    def run(text: str):
        ns, code, err = parse([*argv_head, f"{option}={text}"])
        if ns is not None:
            v = getattr(ns, dest)
            assert isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi, (text, v)
        else:
            assert_refused(code, err, prog, f"argument {option}")
            if text.isascii() and text.lstrip("-").isdigit() and text == text.strip():
                assert not lo <= int(text) <= hi, f"{option}={text!r} is within {lo}..{hi} but was refused: {err}"

    return run


# ---- net check -----------------------------------------------------------------------------------
NET_CHECK = ["net", "check", "some_net"]
NET_CHECK_FLOATS = [("--small-length", "small_length", lambda v: 0 < v <= 100), ("--single-length", "single_length", lambda v: 0 < v <= 100),
                    ("--wheelbase", "wheelbase", lambda v: 0 < v <= 100), ("--steer-max-deg", "steer_max_deg", lambda v: 0 < v < 90)]
NET_CHECK_INTS = [("--small-agvs", "small_agvs", 2, 10_000), ("--single-agvs", "single_agvs", 1, 10_000)]


@pytest.mark.parametrize("option,dest,ok", NET_CHECK_FLOATS, ids=[o for o, *_ in NET_CHECK_FLOATS])
@SETTINGS
@given(text=VALUES)
@example(text="-15")
@example(text="0")
@example(text="nan")
@example(text="90")
@example(text="5\n")
@example(text="-5\n")
def test_net_check_float_options(option, dest, ok, text):
    check_float_option(NET_CHECK, "portsim net check", option, dest, ok)(text)


@pytest.mark.parametrize("option,dest,lo,hi", NET_CHECK_INTS, ids=[o for o, *_ in NET_CHECK_INTS])
@SETTINGS
@given(text=VALUES)
@example(text="-1")
@example(text="0")
@example(text="10001")
@example(text="1\n")
def test_net_check_int_options(option, dest, lo, hi, text):
    check_int_option(NET_CHECK, "portsim net check", option, dest, lo, hi)(text)


@SETTINGS
@given(wheelbase=st.floats(0.01, 100), length=st.floats(0.01, 100))
def test_net_check_wheelbase_against_length_before_any_work(tmp_path_factory, wheelbase, length):
    """Both values in bounds: a wheelbase not shorter than the AGV is refused naming both options,
    before the network is looked for (a name that does not exist)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["net", "check", "no_such_network_here", f"--wheelbase={wheelbase!r}", f"--small-length={length!r}"])
    assert rc == 2
    line = err.getvalue()
    assert line.count("\n") == 1 and "Traceback" not in line
    if wheelbase >= length:
        assert line.startswith(f"portsim: error: --wheelbase {wheelbase:g}: must be shorter than --small-length"), line
    else:
        assert line.startswith("portsim: error: network 'no_such_network_here': no such folder"), line


# ---- sweep -------------------------------------------------------------------------------------------
SWEEP = ["sweep", "some.toml"]


@pytest.mark.parametrize("option,dest,lo,hi", [("--workers", "workers", 1, 1024), ("--seeds", "seeds", 1, 10_000)])
@SETTINGS
@given(text=VALUES)
@example(text="1000")
@example(text="0")
def test_sweep_int_options(option, dest, lo, hi, text):
    check_int_option(SWEEP, "portsim sweep", option, dest, lo, hi)(text)


@SETTINGS
@given(text=VALUES)
@example(text="0.05")
@example(text="1e6")
@example(text="1e300")
def test_sweep_duration(text):
    check_float_option(SWEEP, "portsim sweep", "--duration", "duration", lambda v: 0 < v <= 1e6)(text)


@SETTINGS
@given(text=st.one_of(st.text(max_size=30), st.sampled_from(["notaurl", "tcp://", "tcp://h", "tcp://h:0", "tcp://h:65536",
                                                             "tcp://h:8786", "h:8786", "[::1]:8786", "tls://h:1", "http://h:1",
                                                             "tcp://h:-1", "tcp://h:x", "tcp://:8786", "inproc://x"])),
       port=st.integers(-5, 70_000))
@example(text="notaurl", port=0)
def test_sweep_scheduler_address(text, port):
    for address in (text, f"tcp://host:{port}"):
        ns, code, err = parse([*SWEEP, f"--scheduler={address}"])
        if ns is not None:
            assert ns.scheduler == address
            if address.startswith("tcp://host:"):
                assert 0 < port < 65536
        else:
            assert_refused(code, err, "portsim sweep", "argument --scheduler: not a Dask scheduler address like tcp://host:8786")
            if address.startswith("tcp://host:"):
                assert not 0 < port < 65536, err


# ---- replay --------------------------------------------------------------------------------------------
REPLAY = ["replay", "some_run"]


@pytest.mark.parametrize("option,dest", [("--start", "start"), ("--end", "end")])
@SETTINGS
@given(text=VALUES)
@example(text="-0.1")
@example(text="inf")
def test_replay_times(option, dest, text):
    check_float_option(REPLAY, "portsim replay", option, dest, lambda v: v >= 0)(text)


@SETTINGS
@given(text=VALUES)
@example(text="0.5")
@example(text="100")
@example(text="101")
def test_replay_fps(text):
    check_float_option(REPLAY, "portsim replay", "--fps", "fps", lambda v: 1 <= v <= 100)(text)


@SETTINGS
@given(text=VALUES)
def test_replay_fleet(text):
    ns, code, err = parse([*REPLAY, f"--fleet={text}"])
    if ns is not None:
        assert ns.fleet in ("dual", "single")
    else:
        assert_refused(code, err, "portsim replay", "argument --fleet: invalid choice")


@SETTINGS
@given(start=st.floats(0, 1e9), end=st.floats(0, 1e9))
def test_replay_end_before_start_refused_before_any_work(start, end):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["replay", "no_such_run_folder_here", f"--start={start!r}", f"--end={end!r}"])
    assert rc == 2
    line = err.getvalue()
    assert line.count("\n") == 1 and "Traceback" not in line
    if end < start:
        assert line == f"portsim: error: --end {end:g}: must not be before --start ({start:g})\n"
    else:
        assert line == "portsim: error: no_such_run_folder_here: run folder not found\n"


# ---- docking-study ----------------------------------------------------------------------------------------
DOCKING = ["docking-study"]


@pytest.mark.parametrize("option,dest,lo,hi", [("--n", "n", 1, 5000), ("--batch", "batch", 1, 5000),
                                               ("--seed", "seed", 0, 2**31 - 1)])
@SETTINGS
@given(text=VALUES)
@example(text="2147483648")
@example(text="0")
@example(text="-1")
def test_docking_study_int_options(option, dest, lo, hi, text):
    check_int_option(DOCKING, "portsim docking-study", option, dest, lo, hi)(text)


class _Accepted(Exception):
    """The options passed every check: the work would start here."""


@SETTINGS
@given(out=st.sampled_from(["", ".", "a\nb", "f", "f/sub", "new/dir"]), n=st.integers(-3, 6000))
def test_docking_study_out_checked_before_any_work(tmp_path_factory, out, n):
    import portsim.paper.docking_study as study

    base = tmp_path_factory.mktemp("ds")
    (base / "f").write_text("x\n")
    err = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        mp.chdir(base)
        mp.setattr(study, "run_study", lambda *a, **k: (_ for _ in ()).throw(_Accepted()))
        try:
            rc = main(["docking-study", f"--n={n}", f"--out={out}", "--quiet"])
        except _Accepted:
            rc = None
    if rc is None:  # accepted: a count in bounds and a folder that can be written
        assert 1 <= n <= 5000 and out in ("new/dir", "a\nb") and err.getvalue() == ""
    else:
        assert rc == 2
        text = err.getvalue()
        assert text.count("\n") == 1 and "Traceback" not in text, text
        assert "--n" in text or "--out" in text, text
    assert sorted(p.name for p in base.iterdir()) == ["f"]  # nothing written either way


# ---- paper -----------------------------------------------------------------------------------------------
@SETTINGS
@given(only=st.lists(st.one_of(st.text(max_size=10).filter(lambda s: not s.startswith("-")),
                               st.sampled_from(["S1-feedback", "S3", "", "s1-feedback", "S1-feedback\n"])), min_size=1, max_size=3))
def test_paper_only_ids(tmp_path_factory, only):
    """--only with any ids: unknown ones are refused naming --only; known ones reach the run
    (a stub here). The scenario folder is the shipped one."""
    import portsim.paper.reproduce as reproduce  # `portsim paper` imports run_paper from it when it runs
    from portsim.paper.scenario import PAPER_SCENARIO_DIR

    known = {p.stem for p in PAPER_SCENARIO_DIR.glob("*.toml")}
    out = tmp_path_factory.mktemp("paper") / "out"
    err = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        mp.setattr(reproduce, "run_paper", lambda *a, **k: (_ for _ in ()).throw(_Accepted()))
        try:
            rc = main(["paper", "--out", str(out), "--quiet", "--only", *only])
        except _Accepted:
            rc = None
    text = err.getvalue()
    if rc is None:
        assert set(only) <= known, only
    else:
        assert rc == 2 and text.count("\n") == 1 and "Traceback" not in text, text
        assert not set(only) <= known, (only, text)
        assert text.startswith("portsim: error: --only: unknown scenario "), text
    assert not out.exists()


@SETTINGS
@given(scenarios=st.one_of(st.text(max_size=12), st.sampled_from(["", ".", "/", "/dev/null", "a\nb", "\x00"])))
def test_paper_scenarios_folder(tmp_path_factory, scenarios):
    """--scenarios of any text: a folder without scenario files, a file, a missing path, a name
    with a NUL byte: one line, exit 2, nothing written."""
    base = tmp_path_factory.mktemp("paperdir")
    err = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        mp.chdir(base)
        rc = main(["paper", f"--scenarios={scenarios}", "--out", "out", "--quiet"])
    text = err.getvalue()
    assert rc == 2, text
    assert text.count("\n") == 1 and text.startswith("portsim") and "Traceback" not in text, text
    assert list(base.iterdir()) == []


def test_the_fixture_scenarios_folder_is_not_a_paper_folder(tmp_path, capsys):
    """A folder of terminal scenarios given to paper: the first file's key named, one line."""
    rc = main(["paper", "--scenarios", str(FIXTURE_SCENARIOS_DIR), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and str(FIXTURE_SCENARIOS_DIR) in err
    assert not (tmp_path / "out").exists()
