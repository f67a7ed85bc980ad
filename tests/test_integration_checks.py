"""Checks of the integration layer on the code path the program runs (issue 8, item 7).

- the docking errors of hand-built poses, exactly (`core.docking.docking_errors`, what
  `Cosimulation.log_docking` calls);
- what SUMO reports back for a placed pair (`Cosimulation` -> `SumoBridge.place` -> SUMO):
  front bumper = control point + reach, bodies 1.0 m apart;
- a short terminal run whose road area and lane occupancy are recomputed from its FCD output.
"""
from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fixture_paths import FIXTURE_SCENARIOS_DIR
from portsim.cli import main
from portsim.core.docking import docking_errors, leader_stop_offset
from portsim.core.geometry import BodyGeometry
from portsim.cosim.loop import Cosimulation
from portsim.sumo.bridge import SumoBridge
from portsim.terminal.scenario import load_terminal_scenario

BODY = BodyGeometry()  # 5.0 m wheelbase, 0.6 m overhangs, 2.5 m wide
L_LVF_M = 12.2


def test_stop_offsets():
    assert leader_stop_offset(True, BODY, L_LVF_M) == pytest.approx(6.1, abs=1e-15)
    assert leader_stop_offset(False, BODY, L_LVF_M) == pytest.approx(2.5, abs=1e-15)


def test_docking_errors_of_a_lone_agv_by_hand():
    # point at (100, 50) heading 0.3 rad; the AGV's front axle 2.5 m ahead of the box centre,
    # then moved 3 cm along and 4 cm left of the point's heading and turned by 0.01 rad
    h = 0.3
    c, s = math.cos(h), math.sin(h)
    fx, fy = 100 + 2.5 * c + 0.03 * c - 0.04 * s, 50 + 2.5 * s + 0.03 * s + 0.04 * c
    row = docking_errors((100.0, 50.0), h, (fx, fy, h + 0.01), None, BODY, L_LVF_M)
    assert row["leader_pos_err_m"] == pytest.approx(0.05, abs=1e-12)  # 3-4-5
    assert row["leader_heading_err_rad"] == pytest.approx(0.01, abs=1e-15)
    # the box centre is 2.5 m behind the front axle along the AGV's own heading (h + 0.01)
    bx, by = fx - 2.5 * math.cos(h + 0.01), fy - 2.5 * math.sin(h + 0.01)
    assert row["pos_err_m"] == pytest.approx(math.hypot(bx - 100, by - 50), abs=1e-12)
    assert row["heading_err_rad"] == pytest.approx(0.01, abs=1e-15)
    assert all(math.isnan(row[k]) for k in ("follower_pos_err_m", "follower_heading_err_rad", "gap_m", "gap_err_m"))


def test_docking_errors_of_a_pair_by_hand():
    # point at the origin heading 0: leader front axle ideally at +6.1, follower rear axle at -6.1
    leader = (6.1 + 0.02, 0.01, 0.004)  # 2 cm long, 1 cm left
    follower = (-6.1 - 0.04, -0.03, -0.002)  # 4 cm back, 3 cm right
    row = docking_errors((0.0, 0.0), 0.0, leader, follower, BODY, L_LVF_M)
    assert row["leader_pos_err_m"] == pytest.approx(math.hypot(0.02, 0.01), abs=1e-12)
    assert row["follower_pos_err_m"] == pytest.approx(0.05, abs=1e-12)
    # container centre midway between the axles, heading along the follower -> leader line
    cx, cy = 0.5 * (6.12 - 6.14), 0.5 * (0.01 - 0.03)
    assert row["pos_err_m"] == pytest.approx(math.hypot(cx, cy), abs=1e-12)
    assert row["heading_err_rad"] == pytest.approx(math.atan2(0.04, 12.26), abs=1e-12)
    assert row["leader_heading_err_rad"] == pytest.approx(0.004, abs=1e-15)
    assert row["follower_heading_err_rad"] == pytest.approx(-0.002, abs=1e-15)
    # bodies: axle distance minus the leader's rear reach and the follower's front reach (5.6 m each)
    assert row["gap_m"] == pytest.approx(math.hypot(12.26, 0.04) - 11.2, abs=1e-12)
    assert row["gap_err_m"] == pytest.approx(row["gap_m"] - 1.0, abs=1e-12)


def test_placed_pair_as_sumo_reports_it(tmp_path):
    """One SUMO step of the straight fixture's pair: SUMO's front bumpers are the control points
    plus their reach (leader: front overhang; follower: wheelbase + front overhang), to 1 cm."""
    config, net, _ = load_terminal_scenario(FIXTURE_SCENARIOS_DIR / "straight_pair.toml")
    config = replace(config, duration_s=0.1)
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, out_dir=tmp_path, seed=config.seed) as bridge:
        sim = Cosimulation(config, net, bridge)
        sim.run()
        sx, sy, sh = bridge.positions(sim.ids)
    leader, follower = sim.index["P1.L"], sim.index["P1.F"]
    st = sim.fleet.state
    g = config.geometry
    for agv, reach in ((leader, g.front_overhang_m), (follower, g.wheelbase_m + g.front_overhang_m)):
        ex = st.x_m[agv] + reach * math.cos(st.theta_rad[agv])
        ey = st.y_m[agv] + reach * math.sin(st.theta_rad[agv])
        assert math.hypot(sx[agv] - ex, sy[agv] - ey) <= 0.01, sim.ids[agv]
        assert abs(sh[agv] - st.theta_rad[agv]) <= math.radians(0.1)
    # the follower's front bumper is 1.0 m behind the leader's rear bumper, in SUMO's own poses
    leader_rear = np.array([sx[leader], sy[leader]]) - g.length_m * np.array([math.cos(sh[leader]), math.sin(sh[leader])])
    gap_m = float(np.hypot(*(leader_rear - np.array([sx[follower], sy[follower]]))))
    assert gap_m == pytest.approx(1.0, abs=0.01)


def _fcd_rows(path: Path) -> pd.DataFrame:
    rows = []
    for _ev, el in ET.iterparse(path, events=("end",)):
        if el.tag == "timestep":
            t = float(el.get("time"))
            rows.extend({"time_s": t, "vehicle_id": v.get("id"), "lane_id": v.get("lane"), "pos_m": float(v.get("pos"))}
                        for v in el)
            if not len(el):
                rows.append({"time_s": t, "vehicle_id": None, "lane_id": None, "pos_m": None})
            el.clear()
    return pd.DataFrame(rows)


def test_road_area_and_occupancy_from_fcd(tmp_path):
    """The single-lane terminal's small fleet for 120 s with FCD at every SUMO step: the road area in kpis.json
    is (AGVs in SUMO) x 6.2 m x 2.5 m x 0.1 s summed over the steps, and lanes.csv is the
    small-AGV length on each lane (SUMO counts a vehicle on the lane of its front) over its length."""
    # the single-lane terminal (terminal_a before issue 12): its lanes are all longer than an AGV
    from fixture_paths import FIXTURE_NETWORKS_DIR, FIXTURE_SCENARIOS_DIR

    text = ((FIXTURE_SCENARIOS_DIR / "single_lane_ops.toml").read_text().replace("fcd_period_s = 1.0", "fcd_period_s = 0.1")
            .replace('"../networks/', f'"{FIXTURE_NETWORKS_DIR}/'))
    scen = tmp_path / "terminal_fcd.toml"
    scen.write_text(text)
    out = tmp_path / "out"
    assert main(["run", str(scen), "--fleet", "dual", "--duration", "120", "--out", str(out), "--quiet"]) == 0
    fcd = _fcd_rows(out / "sumo_dual" / "fcd.xml")
    per_step = fcd.dropna().groupby("time_s").vehicle_id.count()
    steps = fcd.time_s.drop_duplicates()
    steps = steps[(steps > 0.05) & (steps <= 120.0 + 1e-6)]
    n_in_sumo = per_step.reindex(steps, fill_value=0)
    assert n_in_sumo.max() > 0  # AGVs did leave the depot
    area_fcd_m2s = float(n_in_sumo.sum()) * 6.2 * 2.5 * 0.1
    area_m2s = json.loads((out / "kpis.json").read_text())["dual"]["metrics"]["road_area_m2s"]
    # the FCD row of a step and the count of AGVs on the road may differ at an unpark / park
    # step (the AGV enters SUMO on the step after): a few AGV-steps in 120 s
    assert area_m2s == pytest.approx(area_fcd_m2s, rel=0.01)
    lanes = pd.read_csv(out / "lanes.csv")
    lanes = lanes[lanes.fleet == "dual"] if "fleet" in lanes.columns else lanes
    _config, net, _ = load_terminal_scenario(scen)
    lane_len = {ln.getID(): ln.getLength() for e in net.getEdges(withInternal=True) for ln in e.getLanes()}
    # the lane behind each lane a vehicle can be on (None where lanes merge: not unique)
    behind: dict[str, str | None] = {}
    could_be_behind: dict[str, set[str]] = {}  # every lane that leads into a lane (where not unique: all of them)
    for e in net.getEdges(withInternal=False):
        for ln in e.getLanes():
            for conn in ln.getOutgoing():
                prev = ln.getID()
                via = conn.getViaLaneID()
                while via:
                    behind[via] = prev
                    could_be_behind.setdefault(via, set()).add(prev)
                    prev = via
                    nxt = [c for c in net.getLane(via).getOutgoing() if c.getViaLaneID()]
                    via = nxt[0].getViaLaneID() if nxt else ""
                to = conn.getToLane().getID()
                behind[to] = prev if behind.get(to, prev) == prev else None
                could_be_behind.setdefault(to, set()).add(prev)
    fcd_t = fcd.dropna().assign(time_s=lambda d: d.time_s.round(3))
    checked = 0
    for t, sample in lanes.groupby("time_s"):
        expect: dict[str, float] = {}
        unsure: set[str] = set()
        for lane_id, pos in zip(*[fcd_t.loc[fcd_t.time_s == round(t, 3), k] for k in ("lane_id", "pos_m")]):
            left, lane = 6.2, lane_id  # the vehicle's length, laid back from its front along its lanes
            on = min(pos, left)
            while True:
                expect[lane] = expect.get(lane, 0.0) + on
                left -= on
                if left <= 1e-9:
                    break
                prev = behind.get(lane)
                if prev is None:  # lanes merge here: the tail is on one of them, which is not known
                    unsure.add(lane)
                    unsure.update(could_be_behind.get(lane, ()))
                    break
                lane, on = prev, min(lane_len[prev], left)
        for lane_id, occ in zip(sample.lane_id, sample.occupancy):
            if lane_id in unsure:
                continue
            # in metres of lane: FCD prints positions to 0.01 m
            assert occ * lane_len[lane_id] == pytest.approx(expect.get(lane_id, 0.0), abs=0.011), (t, lane_id)
            checked += occ > 0
    assert checked > 10  # occupied samples were compared, not just empty lanes
