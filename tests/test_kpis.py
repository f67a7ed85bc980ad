"""KPI arithmetic on hand-built frames."""
from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from portsim.terminal.cost import CostSettings, FleetCost
from portsim.terminal.kpis import (COMPARISON_COLUMNS, EARLY_MARGIN_S, unfinished_early_jobs, METRICS, comparison_frame, comparison_metrics,
                                   compute_kpis, kpis_json, queue_kpis, zone_occupancy_series)
from portsim.terminal.spots import StandstillMeter
from portsim.terminal.ops import CARRIER_COLUMNS, CRANE_COLUMNS, QUEUE_COLUMNS, TASK_COLUMNS


def frames():
    cranes = pd.DataFrame([["c0", 3, 5, 0.0, 1800.0, 1000.0, 600.0, 200.0, 0, 0, 0],
                           ["c1", 2, 2, 0.0, 3600.0, 500.0, 100.0, 3000.0, 0, 0, 1]], columns=CRANE_COLUMNS)
    carriers = pd.DataFrame([["A", "idle", 0, 10], ["A", "empty", 10, 40], ["A", "loaded", 40, 90],
                             ["A", "waiting", 90, 100], ["B", "idle", 0, 100]], columns=CARRIER_COLUMNS)
    tasks = pd.DataFrame([["T1", "A", "A", "J1", 2, 10.0, 90.0], ["T2", "B", "B", "J2", 2, 20.0, math.nan],
                          ["T3", "A", "A", "J3", 2, 0.0, 40.0]], columns=TASK_COLUMNS)
    queues = pd.DataFrame([[10.0, "crane_0", 1], [20.0, "crane_0", 2], [40.0, "crane_0", 0],
                           [50.0, "block_0", 1], [50.0, "block_0", 0], [60.0, "block_0", 1],
                           [70.0, "crane_1", 1], [70.0, "crane_1", 0]], columns=QUEUE_COLUMNS)
    lanes = pd.DataFrame([[0.0, "quay_1_0", 0.1], [0.0, "yard_2_0", 0.2], [0.0, "other_0", 0.0],
                          [10.0, "quay_1_0", 0.3], [10.0, "yard_2_0", 0.0], [10.0, "other_0", 0.4]],
                         columns=["time_s", "lane_id", "occupancy"])
    lengths = {"quay_1_0": 100.0, "yard_2_0": 50.0, "other_0": 50.0}
    zone = {"quay_1_0": "apron", "yard_2_0": "yard", "other_0": "other"}
    dockings = pd.DataFrame({"approach": ["straight", "straight", "turning"], "pos_err_m": [0.01, 0.03, 0.05],
                             "heading_err_rad": [0.001, -0.02, 0.03], "within_tol": [True, False, False]})
    jobs = pd.DataFrame({"job_id": ["J1", "J2", "J3"], "size_ft": [20, 40, 45], "teu": [1, 2, 2],
                         "dropoff_done_s": [5.0, math.nan, 7.0], "assigned_s": [0.0, 1.0, 2.0]})
    collisions = pd.DataFrame([[1.0, "a", "b", "sumo", "collision"]],
                              columns=["time_s", "vehicle_a", "vehicle_b", "source", "detail"])
    return dict(jobs=jobs, cranes=cranes, carriers=carriers, tasks=tasks, queues=queues, lanes=lanes,
                lane_lengths=lengths, lane_zone=zone, dockings=dockings, collisions=collisions)


def test_kpis_by_hand():
    k = compute_kpis("single", **frames(), duration_s=100.0, emergency_stops=4, road_area_m2s=2100.0,
                     points=["crane_0", "crane_1", "block_0"])
    m = k["metrics"]
    assert m["jobs_completed"] == 2 and m["teu_completed"] == 3
    assert m["crane_work_period_h"] == 1.0 and m["moves_per_hour"] == 5.0 and m["teu_per_hour"] == 7.0
    assert m["qc_wait_s"] == 700.0 and m["qc_wait_per_move_s"] == 140.0
    assert k["cranes"]["c0"]["moves_per_hour"] == 6.0 and k["cranes"]["c0"]["teu_per_hour"] == 10.0
    assert k["cranes"]["c0"]["wait_per_move_s"] == 200.0 and k["cranes"]["c1"]["moves_per_hour"] == 2.0
    assert m["agv_count"] == 2 and m["agv_cycle_time_s"] == 60.0  # (80 + 40) / 2, T2 unfinished
    assert m["agv_utilization"] == pytest.approx(0.45)
    assert (m["agv_loaded_share"], m["agv_empty_share"], m["agv_waiting_share"], m["agv_docking_share"]) == \
        pytest.approx((0.25, 0.15, 0.05, 0.0))
    # overall occupancy (sum occ x len / sum len): 20/200 = 0.1 at t=0, 50/200 = 0.25 at t=10
    assert m["mean_occupied_length_share"] == pytest.approx(0.175)
    assert m["p95_occupied_length_share"] == pytest.approx(0.1 + 0.95 * 0.15)
    assert m["mean_occupied_length_share_apron"] == pytest.approx(0.2)
    assert m["p95_occupied_length_share_apron"] == pytest.approx(0.29)
    assert m["mean_occupied_length_share_yard"] == pytest.approx(0.1)
    assert m["p95_occupied_length_share_yard"] == pytest.approx(0.19)
    assert m["road_area_m2s"] == 2100.0  # the loop's measurement, passed through
    q = k["queues"]
    assert q["crane_0"] == {"max": 2.0, "mean": pytest.approx(0.5)}  # 1 x 10 s + 2 x 20 s over 100 s
    assert q["block_0"] == {"max": 1.0, "mean": pytest.approx(0.4)}
    assert q["crane_1"] == {"max": 0.0, "mean": 0.0}  # zero-length queue does not count
    assert m["queue_max"] == 2.0 and m["queue_mean"] == pytest.approx(0.3)
    assert m["collisions"] == 1 and m["emergency_stops"] == 4
    d = k["docking"]
    assert d["all"]["n"] == 3 and d["all"]["pos_err_mean_m"] == pytest.approx(0.03)
    assert d["all"]["pos_err_p95_m"] == pytest.approx(0.048)
    assert d["straight"] == pytest.approx({"n": 2, "pos_err_mean_m": 0.02, "pos_err_p95_m": 0.029,
                                           "heading_err_max_rad": 0.02, "within_tol": 0.5})
    assert d["turning"]["within_tol"] == 0.0
    text = kpis_json(k)
    assert text == kpis_json(k) and json.loads(text)["metrics"]["moves_per_hour"] == 5.0


def test_unfinished_early_jobs_and_standstill():
    # a one-hour run: jobs dispatched up to 3000 s (EARLY_MARGIN_S before the end) must be done by
    # 3600 s. J1 done, J2 never, J3 done after the end, J4 dispatched too late to count, J5 never dispatched
    f = frames()
    f["jobs"] = pd.DataFrame({"job_id": ["J1", "J2", "J3", "J4", "J5"], "size_ft": [20] * 5, "teu": [1] * 5,
                              "assigned_s": [0.0, 2999.0, 3000.0, 3000.5, math.nan],
                              "dropoff_done_s": [500.0, math.nan, 3600.5, math.nan, math.nan]})
    assert 3600.0 - EARLY_MARGIN_S == 3000.0
    m = compute_kpis("dual", **f, duration_s=3600.0, road_area_m2s=0.0,
                     energy={"max_standstill_outside_buffer_s": 42.5})["metrics"]
    assert m["jobs_completed"] == 1 and m["unfinished_early_jobs"] == 2  # J2 and J3
    assert unfinished_early_jobs(f["jobs"], 3600.0).job_id.tolist() == ["J2", "J3"]
    assert m["max_standstill_outside_buffer_s"] == 42.5


def test_standstill_meter_by_hand():
    # dt 0.5 s; vehicle 0 stops at 0.5 s and stands until 2.0 s (1.5 s), then 1 s more from 2.5 s;
    # vehicle 1 stands still the whole time but in a bay from 1.0 s on (0.5 s outside)
    meter = StandstillMeter(2, ids=["X", "Y"])
    for t, v0, bay1 in [(0.5, 1.0, False), (1.0, 0.0, True), (1.5, 0.0, True), (2.0, 0.0, True), (2.5, 2.0, True),
                        (3.0, 0.0, True), (3.5, 0.0, True)]:
        meter.step(t, [v0, 0.0], [False, bay1])
    assert meter.max_s.tolist() == [1.5, 0.5]
    assert meter.totals() == {"max_standstill_outside_buffer_s": 1.5, "max_standstill_vehicle": "X",
                              "max_standstill_start_s": 0.5}


def test_queue_window():
    q = pd.DataFrame([[10.0, "p", 3], [30.0, "p", 0]], columns=QUEUE_COLUMNS)
    assert queue_kpis(q, 20.0, 40.0) == {"p": {"max": 3.0, "mean": 1.5}}


def test_comparison_frame():
    dual = {"metrics": {"moves_per_hour": 60.0, "collisions": 0.0, "road_area_m2s": 100.0}}
    single = {"metrics": {"moves_per_hour": 40.0, "collisions": 0.0, "road_area_m2s": 200.0}}
    c = comparison_frame(dual, single)
    assert list(c.columns) == COMPARISON_COLUMNS and list(c.metric) == [n for n, _ in METRICS]
    r = c.set_index("metric")
    assert r.loc["moves_per_hour", "ratio"] == 1.5 and r.loc["moves_per_hour", "unit"] == "moves/h"
    assert r.loc["road_area_m2s", "ratio"] == 0.5
    assert math.isnan(r.loc["collisions", "ratio"]) and math.isnan(r.loc["teu_per_hour", "dual"])
    for name in ("moves_per_hour", "teu_per_hour", "qc_wait_s", "agv_utilization", "mean_occupied_length_share",
                 "p95_occupied_length_share", "road_area_m2s", "collisions", "cost_per_move_eur_low"):
        assert name in r.index


# ---------------------------------------------------------------- every comparison.csv metric by hand
RUN_S = 3600.0  # a one-hour run from 0 s


def hour_frames():
    """One hand-built hour of a fleet: 2 cranes, 3 carriers, 6 jobs, 4 lanes, 3 handover points."""
    cranes = pd.DataFrame([["q0", 20, 30, 0.0, 3240.0, 3000.0, 400.0, 200.0, 0, 0, 5],
                           ["q1", 12, 15, 0.0, 2700.0, 2400.0, 300.0, 900.0, 1, 0, 0]], columns=CRANE_COLUMNS)
    carriers = pd.DataFrame([["S1", "idle", 0, 600], ["S1", "empty", 600, 1400], ["S1", "loaded", 1400, 2600],
                             ["S1", "waiting", 2600, 2900], ["S1", "docking", 2900, 3000], ["S1", "handover", 3000, 3600],
                             ["S2", "idle", 0, 3600],
                             ["S3", "empty", 0, 1000], ["S3", "loaded", 1000, 3000], ["S3", "handover", 3000, 3200],
                             ["S3", "idle", 3200, 3600]], columns=CARRIER_COLUMNS)
    tasks = pd.DataFrame([["T1", "S1", "S1", "J1", 2, 600.0, 1500.0], ["T2", "S3", "S3", "J2", 2, 0.0, 1300.0],
                          ["T3", "S1", "S1", "J3", 2, 1500.0, math.nan], ["T4", "S3", "S3", "J5", 2, 3100.0, 3500.0]],
                         columns=TASK_COLUMNS)
    queues = pd.DataFrame([[100.0, "q0", 1], [400.0, "q0", 2], [700.0, "q0", 0],
                           [1000.0, "q1", 1], [1000.0, "q1", 0], [2000.0, "q1", 1], [3000.0, "q1", 0],
                           [3500.0, "b0", 3]], columns=QUEUE_COLUMNS)
    # SUMO reads 2.5 on the 20 m lane at 20 s (a vehicle's whole length on a short lane): capped at 1
    occ = {0.0: (0.1, 0.2, 0.0, 0.5), 10.0: (0.3, 0.0, 0.2, 0.0), 20.0: (0.0, 0.4, 0.1, 2.5), 30.0: (0.2, 0.2, 0.3, 0.0)}
    names = ["quay_0_0", "conn_1_0", "yard_3_0", "link_0"]  # apron, apron, yard, link
    lanes = pd.DataFrame([[t, lane, o] for t, row in occ.items() for lane, o in zip(names, row)],
                         columns=["time_s", "lane_id", "occupancy"])
    lengths = {"quay_0_0": 200.0, "conn_1_0": 100.0, "yard_3_0": 300.0, "link_0": 20.0}
    zone = {"quay_0_0": "apron", "conn_1_0": "apron", "yard_3_0": "yard", "link_0": "link"}
    dockings = pd.DataFrame({"approach": ["straight", "turning", "straight", "straight", "turning"],
                             "pos_err_m": [0.02, 0.10, 0.04, 0.06, 0.08], "heading_err_rad": [0.01, -0.03, 0.0, 0.02, 0.01],
                             "within_tol": [True, False, True, True, False]})
    jobs = pd.DataFrame({"job_id": ["J1", "J2", "J3", "J4", "J5", "J6"], "size_ft": [20, 40, 45, 20, 40, 20],
                         "teu": [1, 2, 2, 1, 2, 1], "assigned_s": [0.0, 100.0, 2000.0, 2999.0, 3100.0, math.nan],
                         "dropoff_done_s": [500.0, 900.0, 3700.0, math.nan, 3500.0, math.nan]})
    collisions = pd.DataFrame([[10.0, "a", "b", "sumo", "collision"], [20.0, "a", "c", "outline", "overlap"]],
                              columns=["time_s", "vehicle_a", "vehicle_b", "source", "detail"])
    faults = pd.DataFrame([["S1", 100.0, 250.0, "road", 0.0, 0.0, "T1", "resumed"],
                           ["S3", 1000.0, 1400.0, "road", 0.0, 0.0, "T2", "reassigned"],
                           ["S2", 3300.0, math.nan, "bay", 0.0, 0.0, "", "open"]],
                          columns=["agv", "start_s", "end_s", "where", "x_m", "y_m", "task", "outcome"])
    return dict(jobs=jobs, cranes=cranes, carriers=carriers, tasks=tasks, queues=queues, lanes=lanes,
                lane_lengths=lengths, lane_zone=zone, dockings=dockings, collisions=collisions, faults=faults)


# a [cost] with ranges, the same for both fleets: every input's low and high end by hand
HAND_FLEET_COST = FleetCost(price_eur=(300_000.0, 500_000.0), life_years=(10.0, 20.0), maintenance_share_per_year=(0.02, 0.05),
                            battery_kwh=(300.0, 300.0), battery_eur_per_kwh=(100.0, 150.0), battery_life_years=(5.0, 10.0))
HAND_COST = CostSettings(energy_eur_per_kwh=(0.1, 0.2), hours_per_year=(5000.0, 8000.0), small=HAND_FLEET_COST,
                         single=HAND_FLEET_COST)


def hour_expected() -> dict[str, float]:
    """Every metric of `hour_frames` by hand (energy: 96 kWh, 4000 m empty, 75.5 s standstill)."""
    moves, teu = 20 + 12, 30 + 15
    period_h = (3240.0 - 0.0) / 3600.0  # earliest crane start to latest work end
    total = 3 * 3600.0  # carrier seconds
    lanes_m = 200.0 + 100.0 + 300.0 + 20.0
    # occupied vehicle metres per sample (occupancy x lane length)
    overall = [0.1 * 200 + 0.2 * 100 + 0.0 * 300 + 0.5 * 20, 0.3 * 200 + 0.0 + 0.2 * 300 + 0.0,
               0.0 + 0.4 * 100 + 0.1 * 300 + 1.0 * 20, 0.2 * 200 + 0.2 * 100 + 0.3 * 300 + 0.0]  # 50, 120, 90, 150
    apron = [0.1 * 200 + 0.2 * 100, 0.3 * 200, 0.4 * 100, 0.2 * 200 + 0.2 * 100]  # 40, 60, 40, 60 of 300 m
    yard = [0.0, 0.2 * 300, 0.1 * 300, 0.3 * 300]  # 0, 60, 30, 90 of 300 m
    link = [0.5 * 20, 0.0, 1.0 * 20, 0.0]  # 10, 0, 20 (2.5 capped at a full lane), 0 of 20 m
    # p95 of 4 samples (numpy's linear rule): position 0.95 x 3 = 2.85 between the 3rd and 4th smallest
    p95 = lambda v: sorted(v)[2] + 0.85 * (sorted(v)[3] - sorted(v)[2])  # noqa: E731
    # queues over 3600 s: q0 1 x 300 s + 2 x 300 s; q1 1 x 1000 s (the 0 s one at 1000 s not); b0 3 x 100 s
    queue_means = [(1 * 300 + 2 * 300) / 3600.0, (1 * 1000) / 3600.0, (3 * 100) / 3600.0]
    return {
        "jobs_completed": 3.0,  # J1, J2, J5 (J3 done after the end, J4 and J6 never)
        "teu_completed": 1 + 2 + 2.0,
        "moves_per_hour": moves / period_h, "teu_per_hour": teu / period_h, "crane_work_period_h": period_h,
        "qc_wait_s": 400.0 + 300.0, "qc_wait_per_move_s": (400.0 + 300.0) / moves,
        "agv_count": 3.0,
        "agv_cycle_time_s": ((1500 - 600) + (1300 - 0) + (3500 - 3100)) / 3.0,  # T3 unfinished
        "agv_utilization": (total - (600 + 3600 + 400)) / total,
        "agv_loaded_share": (1200 + 2000) / total, "agv_empty_share": (800 + 1000) / total,
        "agv_waiting_share": 300 / total, "agv_docking_share": 100 / total, "agv_handover_share": (600 + 200) / total,
        "mean_occupied_length_share": sum(overall) / 4 / lanes_m, "p95_occupied_length_share": p95(overall) / lanes_m,
        "road_area_m2s": 123456.5,
        "mean_occupied_length_share_apron": sum(apron) / 4 / 300.0, "p95_occupied_length_share_apron": p95(apron) / 300.0,
        "mean_occupied_length_share_link": sum(link) / 4 / 20.0, "p95_occupied_length_share_link": p95(link) / 20.0,
        "mean_occupied_length_share_yard": sum(yard) / 4 / 300.0, "p95_occupied_length_share_yard": p95(yard) / 300.0,
        "queue_max": 3.0, "queue_mean": sum(queue_means) / 3,
        "collisions": 2.0, "emergency_stops": 3.0,
        "docking_n": 5.0, "docking_pos_err_mean_m": (0.02 + 0.10 + 0.04 + 0.06 + 0.08) / 5,
        "docking_pos_err_p95_m": 0.08 + 0.8 * (0.10 - 0.08),  # position 0.95 x 4 = 3.8 in .02 .04 .06 .08 .10
        "docking_within_tol": 3 / 5.0,
        "agvs_per_crane": 3 / 2.0,  # n_cranes not given: the crane frame's 2
        "empty_travel_per_move_m": 4000.0 / moves,
        "energy_kwh": 96.0, "energy_kwh_per_move": 96.0 / moves, "energy_kwh_per_teu": 96.0 / teu,
        "unfinished_early_jobs": 2.0,  # dispatched by 3000 s: J1, J2, J3, J4; J3 and J4 not done in the run
        "max_standstill_outside_buffer_s": 75.5,
        "n_faults": 3.0, "fault_downtime_s": (250 - 100) + (1400 - 1000) + (3600 - 3300.0),  # the open one to the end
        "reassigned": 1.0,
        # cost (HAND_COST, 3 vehicles): a year at the low end 3 x (300000 / 20 + 0.02 x 300000 + 300 x 100 / 10)
        # = 72000 EUR over moves/h x 8000 h, + 3 kWh a move x 0.1 EUR; at the high end
        # 3 x (500000 / 10 + 0.05 x 500000 + 300 x 150 / 5) = 252000 EUR over moves/h x 5000 h, + 3 kWh x 0.2 EUR
        "cost_per_move_eur_low": 72000.0 / (moves / period_h * 8000.0) + 3.0 * 0.1,
        "cost_per_move_eur_high": 252000.0 / (moves / period_h * 5000.0) + 3.0 * 0.2,
        "cost_per_teu_eur_low": 72000.0 / (teu / period_h * 8000.0) + 96.0 / teu * 0.1,
        "cost_per_teu_eur_high": 252000.0 / (teu / period_h * 5000.0) + 96.0 / teu * 0.2,
        "fleet_cost_eur_per_year_low": 72000.0, "fleet_cost_eur_per_year_high": 252000.0,
        "fleet_capex_eur_low": 3 * (300000.0 + 300 * 100.0), "fleet_capex_eur_high": 3 * (500000.0 + 300 * 150.0),
    }


HOUR_ENERGY = {"energy_kwh": 96.0, "empty_travel_m": 4000.0, "max_standstill_outside_buffer_s": 75.5}


def test_every_comparison_metric_by_hand():
    expected = hour_expected()
    k = compute_kpis("single", **hour_frames(), duration_s=RUN_S, road_area_m2s=123456.5, emergency_stops=3,
                     energy=HOUR_ENERGY, points=["q0", "q1", "b0"], cost=HAND_COST)
    assert list(expected) == [name for name, _ in comparison_metrics(k, k)]  # every metric of comparison.csv, in its order
    m = k["metrics"]
    for name, value in expected.items():
        assert m[name] == pytest.approx(value, rel=1e-12, abs=1e-15), name
    # the per-move and per-TEU figures apart (32 moves, 45 TEU)
    assert m["empty_travel_per_move_m"] == 125.0 and m["energy_kwh_per_move"] == 3.0
    assert m["energy_kwh_per_teu"] == pytest.approx(96.0 / 45.0, rel=1e-12)


def test_comparison_csv_of_two_hand_built_fleets():
    # the dual fleet: the same hour but 4 cranes counted, no collisions, no e-stops, no faults,
    # 60 kWh and 2400 m empty, another road area; ratio = dual / single, NaN where single is 0
    single = compute_kpis("single", **hour_frames(), duration_s=RUN_S, road_area_m2s=123456.5, emergency_stops=3,
                          energy=HOUR_ENERGY, points=["q0", "q1", "b0"], cost=HAND_COST)
    f = hour_frames()
    f["collisions"], f["faults"] = f["collisions"].iloc[:0], None
    dual = compute_kpis("dual", **f, duration_s=RUN_S, road_area_m2s=61728.25, emergency_stops=0, n_cranes=4,
                        energy={"energy_kwh": 60.0, "empty_travel_m": 2400.0, "max_standstill_outside_buffer_s": 151.0},
                        points=["q0", "q1", "b0"], cost=HAND_COST)
    s_exp = hour_expected()
    d_exp = {**s_exp, "road_area_m2s": 61728.25, "collisions": 0.0, "emergency_stops": 0.0, "agvs_per_crane": 3 / 4.0,
             "empty_travel_per_move_m": 2400.0 / 32, "energy_kwh": 60.0, "energy_kwh_per_move": 60.0 / 32,
             "energy_kwh_per_teu": 60.0 / 45, "max_standstill_outside_buffer_s": 151.0, "n_faults": 0.0,
             "fault_downtime_s": 0.0, "reassigned": 0.0,
             # the same fleet cost a year; energy 60 kWh: 1.875 a move, 4/3 a TEU
             "cost_per_move_eur_low": s_exp["cost_per_move_eur_low"] - 3.0 * 0.1 + 60.0 / 32 * 0.1,
             "cost_per_move_eur_high": s_exp["cost_per_move_eur_high"] - 3.0 * 0.2 + 60.0 / 32 * 0.2,
             "cost_per_teu_eur_low": s_exp["cost_per_teu_eur_low"] - 96.0 / 45 * 0.1 + 60.0 / 45 * 0.1,
             "cost_per_teu_eur_high": s_exp["cost_per_teu_eur_high"] - 96.0 / 45 * 0.2 + 60.0 / 45 * 0.2}
    c = comparison_frame(dual, single)
    assert list(c.columns) == COMPARISON_COLUMNS and list(c.metric) == list(s_exp)
    assert list(c.unit) == [unit for _, unit in comparison_metrics(dual, single)]
    r = c.set_index("metric")
    for name in s_exp:
        assert r.loc[name, "single"] == pytest.approx(s_exp[name], rel=1e-12, abs=1e-15), name
        assert r.loc[name, "dual"] == pytest.approx(d_exp[name], rel=1e-12, abs=1e-15), name
    ratios = {"road_area_m2s": 0.5, "agvs_per_crane": 0.5, "empty_travel_per_move_m": 0.6, "energy_kwh": 0.625,
              "energy_kwh_per_move": 0.625, "energy_kwh_per_teu": 0.625, "max_standstill_outside_buffer_s": 2.0,
              **{k: d_exp[k] / s_exp[k] for k in s_exp if k.startswith("cost_per_")}}
    for name in s_exp:
        if name in ("collisions", "emergency_stops", "n_faults", "fault_downtime_s", "reassigned"):
            assert r.loc[name, "ratio"] == 0.0, name  # dual 0 against a non-zero single
        else:
            assert r.loc[name, "ratio"] == pytest.approx(ratios.get(name, 1.0), rel=1e-12), name
    back = comparison_frame(single, dual).set_index("metric").ratio  # single over a dual 0: NaN
    assert all(math.isnan(back[name]) for name in ("collisions", "emergency_stops", "n_faults", "fault_downtime_s",
                                                   "reassigned"))
    assert back["energy_kwh"] == pytest.approx(96.0 / 60.0, rel=1e-12)


def test_zones_add_up_to_the_network():
    """At every sample, each zone's occupied length share times its lane metres sums to the
    overall share times the network's: the zones partition the lanes."""
    f = hour_frames()
    series = zone_occupancy_series(f["lanes"], f["lane_lengths"], f["lane_zone"])
    length = {z: sum(v for l, v in f["lane_lengths"].items() if f["lane_zone"][l] == z) for z in ("apron", "link", "yard")}
    total = sum(length.values())
    summed = sum(series[z] * length[z] for z in length)
    assert (summed / total).to_numpy() == pytest.approx(series["overall"].to_numpy(), rel=1e-12)
    assert float(series["overall"].max()) <= 1.0 and float(series["link"].max()) == 1.0  # the 2.5 capped


def test_cost_of_one_value_inputs_by_hand():
    """No ranges: low = high = the closed form. 4 vehicles at 200000 EUR, 10 years, 5% a year,
    100 kWh at 150 EUR/kWh for 5 years: 4 x (20000 + 10000 + 3000) = 132000 EUR a year over
    20 moves/h x 6000 h = 1.1 EUR a move, plus 2 kWh x 0.25 EUR."""
    from portsim.terminal.cost import cost_kpis

    one = FleetCost(*[(v, v) for v in (200_000.0, 10.0, 0.05, 100.0, 150.0, 5.0)])
    cost = CostSettings((0.25, 0.25), (6000.0, 6000.0), small=one, single=HAND_FLEET_COST)
    c = cost_kpis({"moves_per_hour": 20.0, "teu_per_hour": 32.0, "energy_kwh_per_move": 2.0, "energy_kwh_per_teu": 1.25},
                  4, "dual", cost)
    assert c["cost_per_move_eur_low"] == c["cost_per_move_eur_high"] == pytest.approx(1.1 + 0.5, rel=1e-12)
    assert c["cost_per_teu_eur_low"] == pytest.approx(132000.0 / (32.0 * 6000.0) + 1.25 * 0.25, rel=1e-12)
    assert c["fleet_capex_eur_high"] == 4 * (200_000.0 + 100 * 150.0)
    nothing = cost_kpis({"moves_per_hour": 0.0, "teu_per_hour": 0.0, "energy_kwh_per_move": math.nan}, 4, "dual", cost)
    assert math.isnan(nothing["cost_per_move_eur_low"]) and nothing["fleet_cost_eur_per_year_low"] == 132000.0
