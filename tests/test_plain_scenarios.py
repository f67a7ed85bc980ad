"""Defaults that dock (issue 19 item 1): a user's plain paper scenario that names only the rac, with
no rac keys (no formation mode, no shaping, no gains), run through `portsim paper --scenarios DIR`,
docks within the rac's targets (5 mm / 5 mrad) under the printed limits: the plan is shaped to half
the angular-acceleration limit and the rac runs on the leader's path by default."""

import math

import pandas as pd
import pytest

from portsim.cli import main
from portsim.paper.scenario import load_paper_scenario

TARGET_POS_M, TARGET_HEADING_RAD = 0.005, 0.005


def _plan(speed_mps, legs, decel_mps2):
    """[[plan]] rows: legs of (length m, signed turn rad, radius m) at speed_mps, braking on the last straight."""
    rows = []
    for i, (length_m, turn_rad, radius_m) in enumerate(legs):
        last = i == len(legs) - 1
        if turn_rad:
            omega = math.copysign(speed_mps / radius_m, turn_rad)
            rows.append(f"[[plan]]\nduration_s = {abs(turn_rad) / abs(omega)!r}\nomega_radps = {omega!r}\n")
            continue
        braking_m = speed_mps ** 2 / (2 * decel_mps2) if last else 0.0
        if length_m - braking_m > 1e-9:
            rows.append(f"[[plan]]\nduration_s = {(length_m - braking_m) / speed_mps!r}\n")
        if last:
            rows.append(f"[[plan]]\nduration_s = {speed_mps / decel_mps2!r}\naccel_mps2 = {-decel_mps2!r}\n")
    return "\n".join(rows)


def _scenario(sid, speed_mps, legs, decel_mps2, offset):
    """A plain file as a user writes it: the printed limits, poses, the plan, [controllers.rac] and nothing else."""
    d_along, d_lat, d_heading = offset
    t_end = sum(length / speed_mps if not turn else abs(turn) * radius / speed_mps for length, turn, radius in legs)
    return f"""id = "{sid}"
[simulation]
dt_s = 0.01
duration_s = {math.ceil(t_end + speed_mps / (2 * decel_mps2) + 5.0)!r}

[limits]
speed_min_mps = 0.0
speed_max_mps = 10.0
accel_min_mps2 = -6.0
accel_max_mps2 = 1.0
ang_accel_max_radps2 = 0.25

[leader]
pose = [0.0, 0.0, 0.0]
speed_mps = {speed_mps!r}

[follower]
pose = [{-12.2 + d_along!r}, {d_lat!r}, {d_heading!r}]
speed_mps = {speed_mps!r}

{_plan(speed_mps, legs, decel_mps2)}
[controllers.rac]
"""


CASES = {
    # issue 19's case (23.9 mm / 31 mrad off with the plan unshaped): 90 deg left, R = 15 m, 3 m/s, 22.5 m
    # final straight braking at 1 m/s^2, the follower 0.3 m to the side and 0.05 rad off
    "right-angle": (3.0, [(15.0, 0.0, 0), (0, math.pi / 2, 15.0), (22.5, 0.0, 0)], 1.0, (0.0, 0.3, 0.05)),
    # the same turned right, the follower also 0.3 m ahead
    "right-angle-right": (3.0, [(15.0, 0.0, 0), (0, -math.pi / 2, 15.0), (22.5, 0.0, 0)], 1.0, (0.3, -0.2, 0.05)),
    # S-bend: 60 deg left R = 20 m straight into 60 deg right R = 20 m (the yaw rate reverses), 5 m/s
    "s-bend": (5.0, [(20.0, 0.0, 0), (0, math.pi / 3, 20.0), (0, -math.pi / 3, 20.0), (25.0, 0.0, 0)], 1.0,
               (-0.4, 0.3, -0.08)),
    # two successive left turns (45 deg R = 25 m, 8 m straight, 90 deg R = 18 m) at 4 m/s
    "two-turns": (4.0, [(20.0, 0.0, 0), (0, math.pi / 4, 25.0), (8.0, 0.0, 0), (0, math.pi / 2, 18.0), (20.0, 0.0, 0)],
                  0.8, (0.2, 0.4, 0.1)),
}


@pytest.fixture(scope="module")
def plain_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plain")
    for sid, case in CASES.items():
        (folder / f"{sid}.toml").write_text(_scenario(sid, *case))
    out = tmp_path_factory.mktemp("out") / "paper"
    assert main(["paper", "--scenarios", str(folder), "--out", str(out), "--quiet"]) == 0
    return folder, pd.read_csv(out / "paper_table.csv")


def test_plain_file_has_no_rac_keys_and_gets_the_defaults(plain_run):
    folder, _ = plain_run
    for sid in CASES:
        text = (folder / f"{sid}.toml").read_text()
        assert text.rstrip().endswith("[controllers.rac]") and "formation" not in text and "yaw_accel" not in text
        cfg = load_paper_scenario(folder / f"{sid}.toml").config_for("rac")
        assert cfg.formation_mode == "path"
        assert cfg.reference_yaw_accel_radps2 is None and cfg.shaping_yaw_accel_radps2 == 0.125  # half of 0.25


@pytest.mark.parametrize("sid", list(CASES))
def test_plain_scenarios_dock_within_targets(plain_run, sid):
    _, table = plain_run
    rows = table[(table["scenario"] == sid) & (table["controller"] == "rac")].set_index("metric")["ours"]
    assert rows["stop_pos_err"] <= TARGET_POS_M
    assert abs(rows["final_theta_e"]) <= TARGET_HEADING_RAD


def test_shaping_follows_the_limit_and_the_scenario_can_say_otherwise(plain_run):
    from dataclasses import replace

    folder, _ = plain_run
    cfg = load_paper_scenario(folder / "s-bend.toml").config_for("rac")
    loose = cfg.leader_limits.with_(ang_accel_max_radps2=2.0)
    assert replace(cfg, leader_limits=loose, follower_limits=loose).shaping_yaw_accel_radps2 == 1.0
    assert replace(cfg, leader_limits=loose).shaping_yaw_accel_radps2 == 0.125  # the smaller of the two AGVs'
    free = cfg.leader_limits.with_(ang_accel_max_radps2=math.inf)
    assert math.isinf(replace(cfg, leader_limits=free, follower_limits=free).shaping_yaw_accel_radps2)  # no shaping
    text = (folder / "s-bend.toml").read_text().replace("[controllers.rac]", "[controllers.rac]\nreference_yaw_accel_radps2 = \"none\"")
    (folder / "s-bend-printed.toml").write_text(text.replace('id = "s-bend"', 'id = "s-bend-printed"'))
    assert math.isinf(load_paper_scenario(folder / "s-bend-printed.toml").config_for("rac").shaping_yaw_accel_radps2)
    (folder / "s-bend-printed.toml").unlink()


def test_error_filter_on_where_the_scenario_has_noise():
    """The rac's other settings: the actuator delay and, under localisation noise, the error filter come
    from the scenario unless its gains set them (S3-noisy with no filter: 2% of 50 seeds within 20 mm)."""
    from portsim.core.controllers import make_controller
    from portsim.core.controllers.rac import NOISE_FILTER_S

    assert make_controller("rac").gains.filter_s == 0.0
    assert make_controller("rac", measurement_noise=True).gains.filter_s == NOISE_FILTER_S
    assert make_controller("rac", {"filter_s": 0.0}, measurement_noise=True).gains.filter_s == 0.0
    assert make_controller("rac", actuator_delay_s=0.05, measurement_noise=True).gains.delay_s == 0.05
    assert make_controller("smc", measurement_noise=True).gains == make_controller("smc").gains


def test_terminal_scenario_naming_only_the_rac_gets_its_defaults(tmp_path):
    """On the network: a rac scenario without [formation] mode and [driving] yaw_accel_radps2 runs on the
    leader's path with its curves bounded at half the angular-acceleration limit (terminal_a's explicit
    values); the same file with the smc keeps the rigid geometry and the unbounded profile."""
    from portsim.terminal.scenario import load_terminal_scenario
    from portsim.util.resources import shipped_dir

    text = (shipped_dir("scenarios") / "terminal_a.toml").read_text()
    stripped = "\n".join(ln for ln in text.splitlines()
                         if not ln.startswith(("mode = ", "yaw_accel_radps2 = ")))
    assert len(text.splitlines()) - len(stripped.splitlines()) == 2  # [formation] mode, [driving] yaw_accel_radps2
    (tmp_path / "plain_rac.toml").write_text(stripped)
    cfg, _, _ = load_terminal_scenario(tmp_path / "plain_rac.toml")
    shipped, _, _ = load_terminal_scenario(shipped_dir("scenarios") / "terminal_a.toml")
    assert cfg.fleet.formation_mode == shipped.fleet.formation_mode == "path"
    assert cfg.driving.yaw_accel_radps2 == shipped.driving.yaw_accel_radps2 == 0.125
    (tmp_path / "plain_smc.toml").write_text(stripped.replace('name = "rac"', 'name = "smc"'))
    smc, _, _ = load_terminal_scenario(tmp_path / "plain_smc.toml")
    assert smc.fleet.formation_mode == "rigid" and math.isinf(smc.driving.yaw_accel_radps2)
