"""SUMO co-simulation on the fixture networks and a short terminal_a run."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from portsim.cli import main
from portsim.cosim.loop import Cosimulation
from portsim.cosim.recorder import DOCKING_COLUMNS
from fixture_paths import FIXTURE_NETWORKS_DIR
from portsim.sumo.bridge import SumoBridge
from portsim.terminal.scenario import load_terminal_scenario

SCEN = Path(__file__).parent / "fixtures" / "scenarios"
POS_TOL_M = 0.02  # [m] port docking requirement
HEADING_TOL_RAD = 0.035  # [rad]


def run_cli(tmp_path: Path, scenario: str, *extra: str) -> Path:
    out = tmp_path / "out"
    assert main(["run", scenario, "--out", str(out), "--quiet", *extra]) == 0
    return out


def dockings(out: Path) -> pd.DataFrame:
    d = pd.read_csv(out / "dockings.csv", keep_default_na=False, na_values=[""])
    assert list(d.columns) == DOCKING_COLUMNS
    return d


@pytest.mark.parametrize("scenario, approach", [("straight_pair.toml", "straight"), ("turn_pair.toml", "turning")])
def test_pair_docks_within_tolerance(tmp_path, scenario, approach):
    out = run_cli(tmp_path, str(SCEN / scenario))
    d = dockings(out)
    assert len(d) == 1
    row = d.iloc[0]
    assert row.fleet == "dual" and row.approach == approach and row.follower_id == "P1.F"
    assert bool(row.within_tol)
    # near the measured figures (straight / turning: container 2.9 / 2.7 mm, leader 1.2 / 1.0 mm,
    # follower 4.6 / 4.4 mm, gap -3.4 mm, heading ~1e-13 rad): a regression to 15 mm fails
    assert row.pos_err_m <= 0.0045 and abs(row.heading_err_rad) <= 1e-4
    assert row.leader_pos_err_m <= 0.002 and row.follower_pos_err_m <= 0.0065
    assert abs(row.gap_err_m) <= 0.005  # the 1.0 m between the bodies
    assert pd.read_csv(out / "collisions.csv").empty
    assert (out / "portsim.sumocfg").is_file() and (out / "fcd.xml").stat().st_size > 1000


def test_lane_occupancy_of_a_known_placement(tmp_path):
    out = run_cli(tmp_path, str(SCEN / "straight_pair.toml"))
    lanes = pd.read_csv(out / "lanes.csv")
    first = lanes[lanes.time_s == lanes.time_s.min()].set_index("lane_id").occupancy
    # at the start both AGVs stand on road_0 (150 m): 2 x 6.2 m / 150 m; SUMO's float32 lengths -> 1e-6
    assert first["road_0_0"] == pytest.approx(2 * 6.2 / 150.0, abs=1e-6)
    assert first["road_1_0"] == 0.0


def test_same_seed_same_bytes(tmp_path):
    a = run_cli(tmp_path / "a", str(SCEN / "turn_pair.toml"))
    b = run_cli(tmp_path / "b", str(SCEN / "turn_pair.toml"))
    for name in ("dockings.csv", "lanes.csv", "collisions.csv", "portsim.sumocfg"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_merge_pairs_take_turns_at_the_junction():
    config, net, _ = load_terminal_scenario(SCEN / "merge_pairs.toml")
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, seed=config.seed) as bridge:
        sim = Cosimulation(config, net, bridge)
        result = sim.run()
    assert result.collisions.empty
    d = result.dockings
    assert list(d.leader_id) == ["N.L"] and bool(d.within_tol.iloc[0])
    # S waits behind N's follower, at least the standstill gap minus the look-ahead resolution
    st, g = sim.fleet.state, config.geometry
    s_lead, n_foll = sim.index["S.L"], sim.index["N.F"]
    s_front = st.x_m[s_lead] + g.front_overhang_m * np.cos(st.theta_rad[s_lead])
    n_rear = st.x_m[n_foll] - g.rear_overhang_m * np.cos(st.theta_rad[n_foll])  # control point: rear axle
    gap = n_rear - s_front  # both on the eastbound `out` road
    assert config.yielding.standstill_gap_m - config.yielding.sample_step_m <= gap <= config.yielding.standstill_gap_m + 2.0
    assert abs(st.speed_mps[s_lead]) < 1e-6


def test_deliberate_overlap_is_a_collision(tmp_path):
    """Two lone AGVs placed 3 m apart (their bodies 6.2 m long): the loader refuses such a start,
    so the units are moved together after it, to test the collision checks themselves."""
    from dataclasses import replace

    text = (SCEN / "straight_pair.toml").read_text().replace('"../networks/straight"', f'"{FIXTURE_NETWORKS_DIR / "straight"}"')
    units = text[text.index("[[units]]"):]
    text = text[:text.index("[[units]]")] + (
        '[[units]]\nid = "A"\nkind = "lone"\nstart_edge = "road_0"\nstart_pos_m = 40.0\nmissions = ["end"]\n\n'
        '[[units]]\nid = "B"\nkind = "lone"\nstart_edge = "road_0"\nstart_pos_m = 60.0\nmissions = ["end"]\n')
    assert units  # the original had units; we replaced them with two lone AGVs
    p = tmp_path / "overlap.toml"
    p.write_text(text)
    config, net, _ = load_terminal_scenario(p, duration_s=5.0)
    a, b = config.units
    config = replace(config, units=(a, replace(b, start_pos_m=43.0)))
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, seed=config.seed) as bridge:
        c = Cosimulation(config, net, bridge).run().collisions
    assert {"outline", "sumo"} <= set(c.source)
    assert set(c[c.source == "outline"][["vehicle_a", "vehicle_b"]].iloc[0]) == {"A", "B"}


def _run_proc(*args):
    return subprocess.run([sys.executable, "-m", "portsim", "run", *args], capture_output=True, text=True)


def _assert_one_line_exit_2(proc, *needles):
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for n in needles:
        assert n in lines[0]


def test_unknown_scenario(tmp_path):
    out = tmp_path / "out"
    _assert_one_line_exit_2(_run_proc("no_such_terminal", "--out", str(out)), "no_such_terminal")
    assert not out.exists()


def test_missing_network(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text((SCEN / "straight_pair.toml").read_text().replace('"../networks/straight"', '"../networks/nowhere"'))
    out = tmp_path / "out"
    _assert_one_line_exit_2(_run_proc(str(p), "--out", str(out)), "bad.toml", "network", "nowhere")
    assert not out.exists()


def test_handover_point_not_on_network(tmp_path):
    net_dir = tmp_path / "straight"
    shutil.copytree(FIXTURE_NETWORKS_DIR / "straight", net_dir)
    hp = net_dir / "handover_points.toml"
    hp.write_text(hp.read_text().replace('edge_id = "road_1"', 'edge_id = "road_9"'))
    p = tmp_path / "bad.toml"
    p.write_text((SCEN / "straight_pair.toml").read_text().replace('"../networks/straight"', '"straight"').replace(
        'network = "straight"', 'network = "./straight"'))
    out = tmp_path / "out"
    _assert_one_line_exit_2(_run_proc(str(p), "--out", str(out)), "handover_points.toml", "end", "road_9")
    assert not out.exists()


def test_mission_to_unknown_point(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text((SCEN / "straight_pair.toml").read_text().replace('"../networks/straight"', f'"{FIXTURE_NETWORKS_DIR / "straight"}"')
                 .replace('missions = ["end"]', 'missions = ["crane_9"]'))
    out = tmp_path / "out"
    _assert_one_line_exit_2(_run_proc(str(p), "--out", str(out)), "bad.toml", "missions", "crane_9")
    assert not out.exists()


def _follower_lane_deviation(scenario_text: str, tmp_path: Path):
    tmp_path.mkdir(parents=True, exist_ok=True)
    p = tmp_path / "s.toml"
    p.write_text(scenario_text.replace('"../networks/', f'"{FIXTURE_NETWORKS_DIR}/'))
    config, net, _ = load_terminal_scenario(p)
    poses = []
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, seed=config.seed) as bridge:
        sim = Cosimulation(config, net, bridge)
        result = sim.run(record_poses=poses)
    lead, foll = sim.index["P1.L"], sim.index["P1.F"]
    path = sim.fleet.bank.paths[lead]  # the leader's route path (its lane centre lines)
    reach = config.geometry.wheelbase_m + config.geometry.front_overhang_m
    x = np.array([q[0][foll] - reach * np.cos(q[2][foll]) for q in poses])  # follower rear axle
    y = np.array([q[1][foll] - reach * np.sin(q[2][foll]) for q in poses])
    _, lateral = path.project(x, y)
    return float(np.abs(lateral).max()), result


def test_path_mode_keeps_the_follower_in_lane(tmp_path):
    # issue 5 item 3 on the network: the turn90 fixture's R = 20 m bend, taken at the profile's
    # sqrt(a_lat R) = 4.5 m/s; the rigid follower cuts inside, the path-mode follower stays on it
    base = (SCEN / "turn_pair.toml").read_text()
    rigid_dev, _ = _follower_lane_deviation(base, tmp_path / "rigid")
    path_dev, result = _follower_lane_deviation(base.replace("[docking]", '[formation]\nmode = "path"\n\n[docking]'),
                                                tmp_path / "path")
    assert path_dev <= 0.1  # measured 0.021 m
    assert rigid_dev > 1.0  # measured 2.8 m: a lane is 4 m wide
    assert bool(result.dockings.within_tol.iloc[0]) and result.collisions.empty
