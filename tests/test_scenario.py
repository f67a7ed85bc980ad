"""Paper scenario files (portsim.paper.scenario): every shipped file loads; each validation error names
the file and the key; angle strings parse to the right radians."""
import math
import re
import shutil

import numpy as np
import pytest

from portsim.util.errors import PortsimInputError
from portsim.paper.scenario import PAPER_SCENARIO_DIR, load_paper_scenario, load_paper_scenarios

PAPER_FILES = sorted(PAPER_SCENARIO_DIR.glob("*.toml"))
S1 = PAPER_SCENARIO_DIR / "S1-feedback.toml"


def test_paper_folder_is_where_expected():
    assert len(PAPER_FILES) == 11  # the paper's nine + S3-noisy, T1-path (issue 5)


@pytest.mark.parametrize("path", PAPER_FILES, ids=[p.stem for p in PAPER_FILES])
def test_every_paper_file_loads(path):
    s = load_paper_scenario(path)
    assert s.scenario_id == path.stem
    assert s.controllers and set(s.controllers) <= {"smc", "pid", "rac"}
    c = s.config
    # the plan's final speed is reachable and never negative (the loader's own check, re-done here;
    # 1e-9 = rounding of summing a few accel * duration products)
    assert min(c.plan.speed_at(np.linspace(0, c.plan.end_s, 501))) >= -1e-9
    assert c.duration_s >= c.plan.end_s - 1e-9  # the run covers the whole plan (1e-9: float sums)


def test_paper_folder_loads_with_unique_ids():
    ids = [s.scenario_id for s in load_paper_scenarios()]
    assert len(ids) == len(set(ids)) == len(PAPER_FILES)


def test_s3_values():
    s = load_paper_scenario(PAPER_SCENARIO_DIR / "S3.toml")
    # "pi/4", "pi/5", "pi/20" in the file: exact to rounding of one multiply and one divide
    assert s.config.leader_pose[2] == pytest.approx(math.pi / 4, abs=1e-15)
    assert s.config.follower_pose[2] == pytest.approx(math.pi / 5, abs=1e-15)
    assert s.config.plan.segments[1].omega_radps == pytest.approx(math.pi / 20, abs=1e-15)
    assert s.ang_accel_implied and s.config.follower_limits.ang_accel_max_radps2 == math.inf
    assert s.controllers["smc"] == {"eps1": 0.01, "eps2": 0.01, "xi1": 0.001, "xi2": 0.01, "k1": 1.5, "k2": 1.5}


def _edited(tmp_path, old, new):
    """A copy of S1-feedback.toml with exactly one textual change."""
    text = S1.read_text()
    assert text.count(old) == 1, old
    path = tmp_path / S1.name
    path.write_text(text.replace(old, new))
    return path


CASES = [
    # (id, old text, new text, key as the message names it, rest of the message)
    ("unknown-top-level", 'description = "', 'colour = "red"\ndescription = "', "colour", "unknown key"),
    ("unknown-limits-key", "ang_accel_max_radps2 = 0.25", "ang_accel_max_radps2 = 0.25\njerk_max = 3.0",
     "[limits] jerk_max", "unknown key"),
    ("string-duration", "duration_s = 40.0", 'duration_s = "40"', "[simulation] duration_s",
     "expected a number, got str '40'"),
    ("negative-duration", "duration_s = 40.0", "duration_s = -40.0", "[simulation] duration_s",
     "must be in (0, 1e+06] s (got -40.0)"),
    ("speed-min-above-max", "speed_min_mps = 0.0", "speed_min_mps = 11.0", "[limits] speed_min_mps",
     "must be <= speed_max_mps (10.0)"),
    ("lower-equals-upper", "x_e_lower_m = -0.1", "x_e_lower_m = 2.5", "[supervisor] x_e_lower_m",
     "must be < x_e_upper_m (2.5)"),
    ("lower-above-upper", "x_e_lower_m = -0.1", "x_e_lower_m = 3.0", "[supervisor] x_e_lower_m",
     "must be < x_e_upper_m (2.5)"),
    ("plan-negative-speed", "duration_s = 10.0\naccel_mps2 = -0.7", "duration_s = 10.0\naccel_mps2 = -0.8",
     "[plan.2] accel_mps2", "drives the planned speed negative (-1.000 m/s at the segment end)"),
    ("unknown-controller", "[controllers.smc]", "[controllers.lqr]", "[controllers] lqr",
     "unknown controller (known: smc, pid, rac)"),
    ("bad-angle-pose", "pose = [0.0, 0.0, 0.0]", 'pose = [0.0, 0.0, "pi/x"]', "[leader] pose",
     "expected an angle in rad or like 'pi/4', got 'pi/x'"),
    ("bad-angle-plan", "duration_s = 5.0\n", 'duration_s = 5.0\nomega_radps = "quarter turn"\n',
     "[plan.1] omega_radps", "expected an angle in rad or like 'pi/4', got 'quarter turn'"),
    ("negative-smc-gain", "k2 = 4.5", "k2 = -4.5", "[controllers.smc] k2", "must be > 0 (got -4.5)"),
    ("bool-for-number", "spacing_m = 12.2", "spacing_m = true", "[formation] spacing_m",
     "expected a number, got bool True"),
]


@pytest.mark.parametrize("old,new,key,msg", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_validation_error_names_file_and_key(tmp_path, old, new, key, msg):
    path = _edited(tmp_path, old, new)
    # the format is "<path>: <[table] key>: <what>" (scenario._Table.err)
    with pytest.raises(PortsimInputError, match="^" + re.escape(f"{path}: {key}: {msg}") + "$"):
        load_paper_scenario(path)


def test_error_message_matches_brief_example(tmp_path):
    path = _edited(tmp_path, "speed_max_mps = 10.0", "speed_max_mps = -1.0")
    with pytest.raises(PortsimInputError, match=r"S1-feedback.toml: \[limits\] speed_max_mps: must be > 0"):
        load_paper_scenario(path)


def test_unchanged_copy_loads(tmp_path):
    path = _edited(tmp_path, "k2 = 4.5", "k2 = 4.5")  # the helper itself does not break the file
    assert load_paper_scenario(path).scenario_id == "S1-feedback"


def test_missing_file_and_bad_toml(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(PortsimInputError, match=re.escape(f"{missing}: scenario file not found")):
        load_paper_scenario(missing)
    bad = _edited(tmp_path, "[limits]", "[limits")
    with pytest.raises(PortsimInputError, match=re.escape(f"{bad}: not valid TOML")):
        load_paper_scenario(bad)


def test_duplicate_ids_rejected(tmp_path):
    shutil.copy(S1, tmp_path / "a.toml")
    shutil.copy(S1, tmp_path / "b.toml")
    with pytest.raises(PortsimInputError, match=re.escape(f"{tmp_path}: duplicate scenario id 'S1-feedback'")):
        load_paper_scenarios(tmp_path)


@pytest.mark.parametrize("text,value", [
    ("pi/4", math.pi / 4),
    ("-pi/20", -math.pi / 20),
    ("0.5*pi", 0.5 * math.pi),
    ("2*pi/3", 2 * math.pi / 3),
    (" - pi / 2 ", -math.pi / 2),
    ("pi", math.pi),
])
def test_angle_strings(tmp_path, text, value):
    path = _edited(tmp_path, "pose = [0.0, 0.0, 0.0]", f'pose = [0.0, 0.0, "{text}"]')
    s = load_paper_scenario(path)
    # coef * pi / den: one multiply and one divide, so within an ulp or two of the Python value
    assert s.config.leader_pose[2] == pytest.approx(value, abs=1e-15)
    # an angle in a plan segment parses the same way
    path = _edited(tmp_path, "duration_s = 5.0\n", f'duration_s = 5.0\nomega_radps = "{text}"\n')
    assert load_paper_scenario(path).config.plan.segments[1].omega_radps == pytest.approx(value, abs=1e-15)
