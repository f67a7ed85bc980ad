"""KPI arithmetic on hand-built frames."""
from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from portsim.terminal.kpis import (COMPARISON_COLUMNS, EARLY_MARGIN_S, METRICS, comparison_frame, compute_kpis, kpis_json,
                                   queue_kpis, zone_of)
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
    dockings = pd.DataFrame({"approach": ["straight", "straight", "turning"], "pos_err_m": [0.01, 0.03, 0.05],
                             "heading_err_rad": [0.001, -0.02, 0.03], "within_tol": [True, False, False]})
    jobs = pd.DataFrame({"job_id": ["J1", "J2", "J3"], "size_ft": [20, 40, 45], "teu": [1, 2, 2],
                         "dropoff_done_s": [5.0, math.nan, 7.0], "assigned_s": [0.0, 1.0, 2.0]})
    collisions = pd.DataFrame([[1.0, "a", "b", "sumo", "collision"]],
                              columns=["time_s", "vehicle_a", "vehicle_b", "source", "detail"])
    return dict(jobs=jobs, cranes=cranes, carriers=carriers, tasks=tasks, queues=queues, lanes=lanes,
                lane_lengths=lengths, dockings=dockings, collisions=collisions)


def test_zone_of():
    assert [zone_of(l) for l in ["quay_1_0", "quay_0", "west_0", "east_0", "bypass_4_0", "conn_2_0",
                                 "yard_10_0", "block_3_0", "cross_5_0", ":yin3_0_0", "road_1_0"]] == \
        ["apron"] * 6 + ["yard"] * 3 + ["other"] * 2
    assert zone_of("road_1_0", {"test": ("road_",)}) == "test"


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
    assert m["mean_lane_occupancy"] == pytest.approx(0.175) and m["p95_lane_occupancy"] == pytest.approx(0.1 + 0.95 * 0.15)
    assert m["mean_lane_occupancy_apron"] == pytest.approx(0.2) and m["p95_lane_occupancy_apron"] == pytest.approx(0.29)
    assert m["mean_lane_occupancy_yard"] == pytest.approx(0.1) and m["p95_lane_occupancy_yard"] == pytest.approx(0.19)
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
    for name in ("moves_per_hour", "teu_per_hour", "qc_wait_s", "agv_utilization", "mean_lane_occupancy",
                 "p95_lane_occupancy", "road_area_m2s", "collisions"):
        assert name in r.index
