"""`portsim run` with terminal operations, both fleets on the same jobs, on the single_lane_ops fixture
(terminal_a before issue 12, 16 small against 8 single AGVs: affordable in the suite)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from portsim.cli import main
from portsim.terminal.kpis import comparison_metrics
from fixture_paths import FIXTURE_SCENARIOS_DIR

SCENARIO = str(FIXTURE_SCENARIOS_DIR / "single_lane_ops.toml")

DURATION_S = "420"  # long enough for pairs to form and dock on straight and turning approaches


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("ops") / "out"
    assert main(["run", SCENARIO, "--out", str(d), "--quiet", "--duration", DURATION_S]) == 0
    return d


def read(out, name):
    return pd.read_csv(out / name, keep_default_na=False, na_values=[""])


def test_dockings_straight_and_turning_pairs_within_tolerance(out):
    d = read(out, "dockings.csv")
    dual = d[d.fleet == "dual"]
    pairs = dual[dual.follower_id.notna()]
    assert (pairs.approach == "straight").any() and (pairs.approach == "turning").any()
    assert dual.within_tol.mean() >= 0.95
    assert (d.fleet == "single").any()


def test_no_collisions_and_logs_written(out):
    assert read(out, "collisions.csv").empty
    lanes = read(out, "lanes.csv")
    assert list(lanes.columns) == ["fleet", "time_s", "lane_id", "occupancy"]
    assert set(lanes.fleet) == {"dual", "single"}
    # SUMO's occupancy puts a vehicle's whole length on the lane of its front: a 15 m AGV on a 6 m
    # yard-road edge reads 2.5, so the bound is the longest vehicle over the shortest lane
    assert (lanes.occupancy >= 0).all() and lanes.occupancy.max() <= 15.0 / 6.0 + 1e-6
    for f in ("dual", "single"):
        assert (out / f"sumo_{f}" / "portsim.sumocfg").is_file() and (out / f"sumo_{f}" / "fcd.xml").is_file()
    for png in ("kpi_bars.png", "occupancy_by_zone.png", "docking_errors.png", "occupancy_map_dual.png",
                "occupancy_map_single.png"):
        assert (out / "figures" / png).stat().st_size > 5000, png


def test_comparison_has_the_metrics_for_both_fleets(out):
    c = read(out, "comparison.csv")
    assert list(c.columns) == ["metric", "unit", "dual", "single", "ratio"]
    kpis = json.loads((out / "kpis.json").read_text())
    assert list(c.metric) == [m for m, _ in comparison_metrics(kpis["dual"], kpis["single"])]
    needed = ["moves_per_hour", "teu_per_hour", "qc_wait_s", "agv_utilization", "mean_occupied_length_share",
              "p95_occupied_length_share", "road_area_m2s", "collisions", "cost_per_move_eur_low", "cost_per_teu_eur_high"]
    t = c.set_index("metric")
    for m in needed:
        assert pd.notna(t.loc[m, "dual"]) and pd.notna(t.loc[m, "single"]), m
    assert t.loc["jobs_completed", "dual"] > 0 and t.loc["jobs_completed", "single"] > 0
    assert t.loc["collisions", "dual"] == 0 and t.loc["collisions", "single"] == 0
    # ratio = dual / single where single is not zero
    ok = t[(t.single != 0) & t.single.notna() & t.dual.notna()]
    pd.testing.assert_series_equal(ok.ratio, ok.dual / ok.single, check_names=False, rtol=1e-6)


def test_both_fleets_work_the_same_job_list(out):
    jobs = read(out, "jobs.csv")
    dual = jobs[jobs.fleet == "dual"].set_index("job_id")[["kind", "size_ft", "crane_id", "block_id"]]
    single = jobs[jobs.fleet == "single"].set_index("job_id")[["kind", "size_ft", "crane_id", "block_id"]]
    pd.testing.assert_frame_equal(dual, single)
    assert len(dual) == 400


def test_formations_logged(out):
    f = read(out, "formations.csv")
    assert list(f.columns) == ["pairing_id", "task_id", "leader_id", "follower_id", "start_s", "formed_s",
                               "formed_distance_m", "docked_s", "failed"]
    formed = f[f.formed_s.notna()]
    assert len(formed) >= 1
    assert (formed.formed_s >= formed.start_s).all() and (formed.formed_distance_m > 0).all()


def test_same_seed_same_csv_bytes(tmp_path, out):
    again = tmp_path / "again"
    assert main(["run", SCENARIO, "--out", str(again), "--quiet", "--duration", DURATION_S]) == 0
    for name in ("comparison.csv", "jobs.csv", "formations.csv", "dockings.csv", "lanes.csv", "collisions.csv",
                 "emergency_stops.csv", "faults.csv", "kpis.json"):
        assert (again / name).read_bytes() == (out / name).read_bytes(), name


def _bad(tmp_path, old, new):
    text = (FIXTURE_SCENARIOS_DIR / "single_lane_ops.toml").read_text().replace('"../networks/', f'"{FIXTURE_SCENARIOS_DIR.parent / "networks"}/')
    assert old in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(old, new).replace('network = "terminal_a"', 'network = "terminal_a"'))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "portsim", "run", str(p), "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert not out.exists()
    return lines[0]


def test_bad_input_unknown_crane(tmp_path):
    msg = _bad(tmp_path, 'point_id = "crane_3"', 'point_id = "crane_9"')
    assert "bad.toml" in msg and "crane_9" in msg


def test_bad_input_fleet_of_zero(tmp_path):
    msg = _bad(tmp_path, "single_agvs = 8", "single_agvs = 0")
    assert "bad.toml" in msg and "[fleets] single_agvs" in msg


def test_bad_input_mix_not_summing_to_one(tmp_path):
    msg = _bad(tmp_path, "45 = 0.03", "45 = 0.13")
    assert "bad.toml" in msg and "mix" in msg


def test_job_csv_naming_unknown_block(tmp_path):
    jobs = tmp_path / "jobs.csv"
    jobs.write_text("job_id,kind,size_ft,crane_id,block_id\nJ1,discharge,40,crane_0,block_9\n")
    text = (FIXTURE_SCENARIOS_DIR / "single_lane_ops.toml").read_text().replace('"../networks/', f'"{FIXTURE_SCENARIOS_DIR.parent / "networks"}/')
    a, b = text.index("[workload]"), text.index("[[cranes]]")
    p = tmp_path / "bad.toml"
    p.write_text(text[:a] + f'[workload]\njobs_csv = "{jobs}"\n\n' + text[b:])
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "portsim", "run", str(p), "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip()
    assert "\n" not in line and "jobs.csv" in line and "block_9" in line and "block_id" in line
    assert not out.exists()


def test_seed_2_draws_other_jobs_and_other_dual_results(tmp_path, out):
    import json

    other = tmp_path / "seed2"
    assert main(["run", SCENARIO, "--out", str(other), "--quiet", "--duration", DURATION_S, "--seed", "2", "--fleet", "dual"]) == 0
    cols = ["job_id", "kind", "size_ft", "crane_id", "block_id"]
    one = read(out, "jobs.csv").query("fleet == 'dual'")[cols].reset_index(drop=True)
    two = read(other, "jobs.csv").query("fleet == 'dual'")[cols].reset_index(drop=True)
    assert len(one) == len(two) and list(one.job_id) == list(two.job_id)
    assert not one.equals(two)  # another seed, another job list (same length, same ids)
    m1 = json.loads((out / "kpis.json").read_text())["dual"]["metrics"]
    m2 = json.loads((other / "kpis.json").read_text())["dual"]["metrics"]
    differ = [k for k in ("jobs_completed", "qc_wait_s", "agv_cycle_time_s", "empty_travel_per_move_m", "energy_kwh")
              if m1[k] != m2[k]]
    assert len(differ) >= 3, differ  # the dual fleet's results follow the job list


def test_a_finished_run_prints_its_whole_summary_through_a_pipe(tmp_path):
    """`python -m portsim run` leaves with os._exit after a finished run (no interpreter
    teardown): its summary, block-buffered on a pipe, must still arrive whole."""
    import os

    out = tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # buffered, as a user's shell has it
    proc = subprocess.run([sys.executable, "-m", "portsim", "run", SCENARIO, "--out", str(out), "--duration", "20"],
                          capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("dual   fleet: 16 AGVs, 20 s simulated") and lines[1].startswith("single fleet: 8 AGVs")
    assert lines[-1].startswith(f"wrote {out}: comparison.csv, kpis.json") and lines[-1].endswith("fcd.xml)")
    metrics = pd.read_csv(out / "comparison.csv").metric
    assert all(any(line.split()[:1] == [m] for line in lines) for m in metrics)  # every row of the table printed
