"""Dispatch timing: travel times, the slack rule, loads' lead at the block, soon-free carriers."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from portsim.core.paths import path_from_polyline, profile_time_s, speed_profile
from portsim.terminal.ops import TerminalOps
from portsim.terminal.dispatch import Assignment, NearestFirst, Request, TravelTime
from portsim.terminal.workload import BlockSpec, CraneSpec, Job

BLOCKS = [BlockSpec("block_0", 10.0), BlockSpec("block_1", 10.0)]
CRANE = CraneSpec("crane_0", 36.0, 10.0)  # cycle 100 s


# ---------------------------------------------------------------- travel times
@pytest.mark.parametrize("d_m, v, a, b", [(500.0, 6.0, 1.0, 0.5), (54.0, 6.0, 1.0, 0.5), (20.0, 6.0, 1.0, 0.5),
                                          (300.0, 4.0, 2.0, 3.0), (5.0, 4.0, 2.0, 3.0)])
def test_travel_time_closed_form_against_the_reference_profile(d_m, v, a, b):
    # the trapezoid / triangle of TravelTime against speed_profile's samples integrated by profile_time_s
    ramp_m = 0.5 * v * v * (1 / a + 1 / b)
    if d_m >= ramp_m:
        hand = d_m / v + v / (2 * a) + v / (2 * b)
    else:
        peak = math.sqrt(2 * d_m * a * b / (a + b))
        hand = peak / a + peak / b
    assert TravelTime(v, a, b)(d_m) == pytest.approx(hand, rel=1e-12)
    p = path_from_polyline([[0, 0], [d_m + 30.0, 0]], spacing_m=0.05)
    profile = speed_profile(p, s_stop_m=d_m, speed_max_mps=v, accel_mps2=a, decel_mps2=b, lateral_accel_mps2=1.0)
    # mean-speed steps are exact under constant acceleration; the error is the sample grid at the
    # corners of the profile (cruise reached or braking begun inside a 5 cm step)
    assert profile_time_s(p.s_m, profile) == pytest.approx(hand, abs=0.02)


def test_travel_time_without_ramps_and_vectorised():
    t = TravelTime(5.0)
    assert t(50.0) == 10.0 and t(0.0) == 0.0
    np.testing.assert_allclose(TravelTime(6.0, 1.0, 0.5)([0.0, 54.0, 1000.0]), [0.0, 18.0, 1000 / 6 + 9.0])
    with pytest.raises(ValueError):
        TravelTime(0.0)


def test_profile_time_is_exact_under_constant_acceleration():
    s = np.linspace(0.0, 50.0, 11)  # from rest at 1 m/s^2: v = sqrt(2 s), t = sqrt(2 s / a)
    assert profile_time_s(s, np.sqrt(2.0 * s)) == pytest.approx(10.0, rel=1e-12)
    assert profile_time_s(np.array([0.0, 1.0, 2.0]), np.zeros(3)) == 0.0


# ---------------------------------------------------------------- the slack rule
def _discharges(n, size_ft=20, crane="crane_0"):
    return [Job(f"J{k}", "discharge", size_ft, crane, "block_0") for k in range(n)]


@settings(max_examples=60, deadline=None)
@given(dist=st.lists(st.floats(0.0, 2000.0), min_size=3, max_size=3),
       slack=st.floats(1.0, 400.0), t0=st.floats(0.0, 300.0))
def test_slack_dispatches_exactly_the_moves_due(dist, slack, t0):
    # one crane (cycle 100 s) busy with J0 from t0: J1 is needed at t0 + 100 s, J2 a cycle after
    # J1's carrier is there; carriers at generated distances; a move goes when its nearest free
    # carrier would arrive at most `slack` before it is needed, else it and the later ones wait
    travel = TravelTime(6.0, 1.0, 0.5)
    ids = ["A", "B", "C", "D"]
    ops = TerminalOps(_discharges(3), [CRANE], BLOCKS, "dual", ids, travel=travel, slack_s=slack)
    first = ops.dispatch(t0, ["A"], lambda c, p: 0.0)
    assert [t.job_ids for t in first] == [("J0",)]  # due now: any ETA is within the slack
    ops.carrier_docked(t0, first[0].task_id, "crane_0")
    d = dict(zip(ids[1:], dist))
    tasks = ops.dispatch(t0, ids[1:], lambda c, p: d[c])
    free = sorted(ids[1:], key=lambda c: (d[c], ids.index(c)))
    expect, need_s = [], 100.0  # [s] from t0; each move a cycle after the one before has its carrier
    for c in free[:2]:
        if need_s > travel(d[c]) + slack + 1e-9:
            break
        expect.append(c)
        need_s = max(need_s, travel(d[c])) + 100.0
    assert [t.carrier_ids[0] for t in tasks] == expect
    for t in tasks:
        j = ops.jobs_frame().set_index("job_id").loc[t.job_ids[0]]
        assert j.pickup_eta_s == pytest.approx(t0 + travel(d[t.carrier_ids[0]]))
    assert len(ops.pending()) == 3 - 1 - len(expect)


def test_a_held_move_goes_once_it_is_due():
    travel = TravelTime(5.0)  # 500 m: 100 s
    ops = TerminalOps(_discharges(2), [CRANE], BLOCKS, "dual", ["A", "B"], travel=travel, slack_s=30.0)
    t = ops.dispatch(0.0, ["A"], lambda c, p: 0.0)
    ops.carrier_docked(0.0, t[0].task_id, "crane_0")  # J1 needed at 100 s
    assert ops.dispatch(0.0, ["B"], lambda c, p: 10.0) == []  # 2 s away: 98 s early
    assert ops.dispatch(67.9, ["B"], lambda c, p: 10.0) == []  # 30.1 s early
    assert [x.job_ids for x in ops.dispatch(68.0, ["B"], lambda c, p: 10.0)] == [("J1",)]  # 30 s early


def test_a_load_is_needed_at_its_block_before_the_crane_is_ready():
    # J1 (load from block_1) is needed at crane_0 at 100 s: at block_1 10 s (handover) + the 40 s
    # run before, i.e. lead 50 s; a carrier 10 s from block_1 with slack 20 s goes at 20 s
    travel = TravelTime(5.0)
    jobs = [Job("J0", "discharge", 20, "crane_0", "block_0"), Job("J1", "load", 20, "crane_0", "block_1")]
    ops = TerminalOps(jobs, [CRANE], BLOCKS, "dual", ["A", "B"], travel=travel, slack_s=20.0,
                      point_distance_fn=lambda a, b: {("block_1", "crane_0"): 200.0}[(a, b)])
    t = ops.dispatch(0.0, ["A"], lambda c, p: 0.0)
    ops.carrier_docked(0.0, t[0].task_id, "crane_0")
    assert ops._pickup_to_crane_s([jobs[1]]) == pytest.approx(10.0 + 40.0)
    assert ops.dispatch(19.9, ["B"], lambda c, p: 50.0) == []
    assert [x.job_ids for x in ops.dispatch(20.0, ["B"], lambda c, p: 50.0)] == [("J1",)]
    ops.point_time_fn = lambda a, b: 70.0  # the loop's own estimate replaces the closed form
    assert ops._pickup_to_crane_s([jobs[1]]) == pytest.approx(80.0)


def test_a_unit_fn_orders_the_pair_and_gives_its_eta():
    # the loop decides who leads and when a new pair can be at the pick-up (formation included)
    ops = TerminalOps(_discharges(1, 40), [CRANE], BLOCKS, "dual", ["A", "B"], travel=TravelTime(5.0), slack_s=50.0)
    calls = []

    def unit(chosen, point):
        calls.append((tuple(sorted(chosen)), point))
        return ("B", "A"), 300.0

    assert ops.dispatch(0.0, ["A", "B"], lambda c, p: 0.0, unit_fn=unit)[0].carrier_ids == ("B", "A")
    assert calls == [(("A", "B"), "crane_0")]
    assert ops.jobs_frame().pickup_eta_s.tolist() == [300.0]


def test_a_late_carrier_delays_the_next_moves_dispatch():
    # J0's carrier A is sent at 0 s 500 m away (ETA 100 s at 5 m/s); J1 is needed a cycle (100 s)
    # after J0's carrier is there: at 200 s. B is 10 m (2 s) away, slack 150 s: B goes at once
    # (200 - 60 <= 2 + 150). Revised at 60 s, A is 400 m (80 s) away: J0 at 140 s, J1 at 240 s,
    # B goes at 240 - 152 = 88 s
    travel = TravelTime(5.0)

    def sent():
        ops = TerminalOps(_discharges(2), [CRANE], BLOCKS, "dual", ["A", "B"], travel=travel, slack_s=150.0)
        (a,) = ops.dispatch(0.0, ["A"], lambda c, p: 500.0)
        return ops, a

    ops, _a = sent()
    assert ops.jobs["J0"].crane_eta_s == pytest.approx(100.0)
    assert [x.job_ids for x in ops.dispatch(60.0, ["B"], lambda c, p: 10.0)] == [("J1",)]
    ops, a = sent()
    ops.revise_eta(60.0, a.task_id, travel(400.0))
    assert ops.jobs["J0"].crane_eta_s == pytest.approx(140.0)
    assert ops.dispatch(60.0, ["B"], lambda c, p: 10.0) == []
    assert ops.dispatch(87.9, ["B"], lambda c, p: 10.0) == []
    assert [x.job_ids for x in ops.dispatch(88.0, ["B"], lambda c, p: 10.0)] == [("J1",)]


def test_a_load_on_its_way_to_the_block_revises_its_crane_eta():
    # a load from block_1 to crane_0: 10 s handover, 200 m = 40 s to the crane; 30 s from the block
    travel = TravelTime(5.0)
    jobs = [Job("J0", "load", 20, "crane_0", "block_1")]
    ops = TerminalOps(jobs, [CRANE], BLOCKS, "dual", ["A"], travel=travel,
                      point_distance_fn=lambda a, b: {("block_1", "crane_0"): 200.0}[(a, b)])
    (a,) = ops.dispatch(0.0, ["A"], lambda c, p: 0.0)
    ops.revise_eta(5.0, a.task_id, 30.0)
    assert ops.jobs["J0"].crane_eta_s == pytest.approx(5.0 + 30.0 + 10.0 + 40.0)
    ops.carrier_docked(40.0, a.task_id, "block_1")
    ops.step(50.0)
    assert ops.leg_done(50.0, a.task_id)  # on to the crane
    ops.revise_eta(60.0, a.task_id, 25.0)
    assert ops.jobs["J0"].crane_eta_s == pytest.approx(85.0)


def test_a_finite_slack_needs_travel_times():
    with pytest.raises(ValueError, match="travel"):
        TerminalOps(_discharges(1), [CRANE], BLOCKS, "dual", ["A"], slack_s=60.0)


# ---------------------------------------------------------------- soon-free carriers
def test_free_in_at_a_block_and_at_a_crane():
    travel = TravelTime(5.0)
    jobs = [Job("J0", "discharge", 20, "crane_0", "block_0"), Job("J1", "load", 20, "crane_0", "block_1")]
    ops = TerminalOps(jobs, [CRANE], BLOCKS, "dual", ["A", "B"], travel=travel)
    a, b = ops.dispatch(0.0, ["A", "B"], lambda c, p: 0.0)
    assert ops.free_in_s(0.0, "A") == math.inf  # on its first leg (the crane pick-up)
    ops.carrier_docked(0.0, a.task_id, "crane_0")
    ops.step(10.0)
    assert ops.leg_done(10.0, a.task_id)  # J0 handed over 0..10 s: now on its way to block_0
    assert ops.free_in_s(10.0, "A", arrive_in_s=30.0) == pytest.approx(30.0 + 10.0)  # drive + block handover
    ops.carrier_docked(40.0, a.task_id, "block_0")
    assert ops.free_in_s(45.0, "A") == pytest.approx(5.0)
    # B: block_1 pick-up done, then to crane_0, whose move J1 is ready at 100 s (cycle from J0's start)
    ops.carrier_docked(0.0, b.task_id, "block_1")
    assert ops.leg_done(10.0, b.task_id)
    assert ops.free_in_s(20.0, "B", arrive_in_s=30.0) == pytest.approx(100.0 - 20.0 + 10.0)  # ready, handling
    assert ops.free_in_s(20.0, "B", arrive_in_s=95.0) == pytest.approx(95.0 + 10.0)  # it arrives after ready


def test_assignment_waits_for_a_soon_free_carrier_near_the_pick_up():
    # J0 needed in 100 s at crane_0. A: idle, 900 m away (180 s at 5 m/s, 80 s late); B: free in
    # 30 s at its last leg's point, 100 m from crane_0 (20 s): 50 s, on time. The assignment gives
    # J0 to B, so it waits for B; nearest-first (idle carriers only) sends A
    travel = TravelTime(5.0)
    d = {"A": 900.0, "B": 100.0}
    for policy, expect in ((Assignment(travel), []), (NearestFirst(), [("A",)])):
        ops = TerminalOps(_discharges(1), [CRANE], BLOCKS, "dual", ["A", "B"], policy=policy, travel=travel)
        ops.cranes["crane_0"].ready_s = 100.0  # its next move is ready in 100 s
        tasks = ops.dispatch(0.0, ["A"], lambda c, p: d[c], soon_free={"B": 30.0})
        assert [t.carrier_ids for t in tasks] == expect
    cost = Assignment(travel).cost_matrix([Request("crane_0", 1, 100.0)], ["A", "B"], lambda c, p: d[c], {"B": 30.0})
    assert cost[:, 0].tolist() == [180.0 + 80.0, 50.0]  # arrival + the crane's wait


def test_assignment_takes_the_idle_carrier_when_it_is_better():
    travel = TravelTime(5.0)
    d = {"A": 100.0, "B": 100.0}  # the same distance; B is only free in 60 s
    ops = TerminalOps(_discharges(1), [CRANE], BLOCKS, "dual", ["A", "B"], policy=Assignment(travel), travel=travel)
    assert [t.carrier_ids for t in ops.dispatch(0.0, ["A"], lambda c, p: d[c], soon_free={"B": 60.0})] == [("A",)]


@pytest.mark.parametrize("coupled, dispatched", [({"A": "B"}, True), (None, False)])
def test_a_kept_pair_has_its_own_slack(coupled, dispatched):
    # J1 (40 ft) needed in 100 s at crane_0, A and B 10 s away: 90 s early. Slack 60 s holds a
    # new pair, keep_slack 120 s sends the pair still coupled from its last job
    ops = TerminalOps(_discharges(2, 40), [CRANE], BLOCKS, "dual", ["A", "B", "C", "D"], travel=TravelTime(5.0),
                      slack_s=60.0, keep_slack_s=120.0)
    t = ops.dispatch(0.0, ["C", "D"], lambda c, p: 0.0)
    ops.carrier_docked(0.0, t[0].task_id, "crane_0")
    tasks = ops.dispatch(0.0, ["A", "B"], lambda c, p: 50.0, coupled=coupled)
    assert [x.carrier_ids for x in tasks] == ([("A", "B")] if dispatched else [])


@settings(max_examples=40, deadline=None)
@given(d0=st.floats(0.0, 3000.0), t=st.floats(0.0, 100.0))
def test_a_late_carrier_delays_the_moves_behind_it(d0, t):
    # J0 goes at 0 s to a carrier d0 metres away (ETA d0 / 5 m/s); the crane (cycle 100 s, ready
    # at 0) is then ready for J1 when J0's carrier is there (not before now) plus a cycle, and
    # for J2 a cycle after that
    ops = TerminalOps(_discharges(3), [CRANE], BLOCKS, "dual", ["A", "B"], travel=TravelTime(5.0), horizon_s=50.0)
    assert [x.job_ids for x in ops.dispatch(0.0, ["A"], lambda c, p: d0)] == [("J0",)]
    c = ops.cranes["crane_0"]
    arrive = max(d0 / 5.0, t)
    assert ops._ready_estimate_s(c, t, 1) == pytest.approx(arrive + 100.0)
    assert ops._candidate(t)[1] == pytest.approx(arrive + 100.0)
    assert ops._ready_estimate_s(c, t, 2) == pytest.approx(arrive + 200.0)  # J1 no carrier yet: at the earliest now


def test_the_traffic_factor_is_the_fleets_own_runs_against_their_etas():
    # generated empty runs: ETA d / 5 m/s, taking r times as long; the factor is sum(actual) /
    # sum(ETA) over the last TRAFFIC_WINDOW runs (1 before TRAFFIC_MIN_RUNS), and ETAs are scaled by it
    from portsim.terminal.estimates import TRAFFIC_MIN_RUNS, TRAFFIC_WINDOW

    rng = np.random.default_rng(3)
    n = TRAFFIC_WINDOW + 7
    d, r = rng.uniform(100.0, 1500.0, n), rng.uniform(1.0, 2.0, n)
    cranes = [CraneSpec(f"crane_{k}", 36.0, 10.0) for k in range(n)]
    jobs = [Job(f"J{k}", "discharge", 20, f"crane_{k}", "block_0") for k in range(n)]
    ops = TerminalOps(jobs, cranes, BLOCKS, "dual", [f"C{k}" for k in range(n + 1)], travel=TravelTime(5.0))
    for k in range(n):
        (task,) = ops.dispatch(0.0, [f"C{k}"], lambda c, p: d[k])
        assert ops.jobs_frame().pickup_eta_s[k] == pytest.approx(ops.traffic_factor * d[k] / 5.0)
        ops.carrier_docked(r[k] * d[k] / 5.0, task.task_id, f"crane_{k}")
        last = slice(max(0, k + 1 - TRAFFIC_WINDOW), k + 1)
        expect = 1.0 if k + 1 < TRAFFIC_MIN_RUNS else float(np.sum(r[last] * d[last]) / np.sum(d[last]))
        assert ops.traffic_factor == pytest.approx(expect, rel=1e-12)


def test_a_round_counts_the_etas_of_its_own_earlier_moves():
    # at 0 s crane_0 is ready for J0, whose carrier A is 200 s away: J1 is then needed at 300 s,
    # not at 100 s, so its carrier B (50 s away, slack 60 s) is not sent yet
    from portsim.terminal.dispatch import FirstIdle

    d = {"A": 1000.0, "B": 250.0}
    ops = TerminalOps(_discharges(2), [CRANE], BLOCKS, "dual", ["A", "B"], policy=FirstIdle(),
                      travel=TravelTime(5.0), slack_s=60.0)
    assert [(x.job_ids, x.carrier_ids) for x in ops.dispatch(0.0, ["A", "B"], lambda c, p: d[c])] == [(("J0",), ("A",))]
    assert ops._candidate(0.0)[1] == pytest.approx(300.0)
    assert ops.dispatch(189.9, ["B"], lambda c, p: d[c]) == []  # needed in 110.1 s: 60.1 s early
    assert [x.job_ids for x in ops.dispatch(190.0, ["B"], lambda c, p: d[c])] == [("J1",)]


def test_the_slack_rule_scales_the_eta_by_the_traffic_factor():
    # five empty runs of 100 m (ETA 100 / 5 = 20 s) took 40 s each: traffic factor 200 / 100 = 2.
    # Then crane_t works J0 40..50 s, so J1 is needed at 50 + 90 = 140 s, 100 s after now (40 s).
    # With slack 30 s a carrier goes when 2 x ETA + 30 >= 100, i.e. ETA >= 35 s (175 m or more):
    # at 150 m (ETA 30 s, 60 s with traffic) it waits, at 250 m (ETA 50 s, 100 s) it goes; the
    # raw ETA would have held both (30 + 30 and 50 + 30 < 100)
    n = 5
    cranes = [CraneSpec(f"crane_{k}", 36.0, 10.0) for k in range(n)] + [CraneSpec("crane_t", 36.0, 10.0)]
    jobs = [Job(f"R{k}", "discharge", 20, f"crane_{k}", "block_0") for k in range(n)] + _discharges(2, crane="crane_t")
    ops = TerminalOps(jobs, cranes, BLOCKS, "dual", [f"C{k}" for k in range(n)] + ["A", "B"], travel=TravelTime(5.0),
                      slack_s=30.0)
    runs = [ops.dispatch(0.0, [f"C{k}"], lambda c, p: 100.0)[0] for k in range(n)]
    assert [r.job_ids for r in runs] == [(f"R{k}",) for k in range(n)]
    for k, r in enumerate(runs):
        ops.carrier_docked(40.0, r.task_id, f"crane_{k}")
    assert ops.traffic_factor == pytest.approx((n * 40.0) / (n * 20.0), rel=1e-12)
    (t0,) = ops.dispatch(40.0, ["A"], lambda c, p: 0.0)
    ops.carrier_docked(40.0, t0.task_id, "crane_t")  # handover 40..50; a run of 0 s is no traffic sample
    assert ops.traffic_factor == pytest.approx(2.0, rel=1e-12)
    assert ops._candidate(40.0)[1] == pytest.approx(50.0 + 90.0)
    assert ops.dispatch(40.0, ["B"], lambda c, p: 150.0) == []
    assert ops.dispatch(40.0, ["B"], lambda c, p: 174.0) == []  # ETA 34.8 s: 2 x 34.8 + 30 = 99.6 < 100
    assert [x.job_ids for x in ops.dispatch(40.0, ["B"], lambda c, p: 250.0)] == [("J1",)]
    assert ops.jobs_frame().set_index("job_id").loc["J1", "pickup_eta_s"] == pytest.approx(40.0 + 2.0 * 250.0 / 5.0)


def _waiting_for_b(d):
    """J0 needed at 100 s at crane_0; at 0 s the assignment gives it B (free in 30 s, d["B"] m
    away at 5 m/s) rather than A (idle, d["A"] m), so it waits."""
    travel = TravelTime(5.0)
    ops = TerminalOps(_discharges(1), [CRANE], BLOCKS, "dual", ["A", "B", "C"], policy=Assignment(travel),
                      travel=travel)
    ops.cranes["crane_0"].ready_s = 100.0
    assert ops.dispatch(0.0, ["A"], lambda c, p: d[c], soon_free={"B": 30.0}) == []
    return ops


def test_a_move_keeps_the_soon_free_carrier_it_waits_for():
    # J0 waits for B (100 m: 50 s). At 10 s C (free in 5 s, 50 m: 15 s) would be cheaper, but J0
    # is promised B: it waits on; once B is free, J0 starts with it. Without the promise J0 would
    # move on to C, and to the next carrier about to finish after that, round after round
    d = {"A": 900.0, "B": 100.0, "C": 50.0}
    ops = _waiting_for_b(d)
    assert ops.dispatch(10.0, ["A"], lambda c, p: d[c], soon_free={"B": 20.0, "C": 5.0}) == []
    assert ops.dispatch(15.0, ["A", "C"], lambda c, p: d[c], soon_free={"B": 15.0}) == []
    assert [t.carrier_ids for t in ops.dispatch(30.0, ["A", "B", "C"], lambda c, p: d[c])] == [("B",)]


def test_a_promise_lapses_when_its_carrier_can_no_longer_be_there_in_time():
    # at 10 s B's task runs late: free in 80 s + 20 s drive = 100 s, past J0's lead of 90 s; the
    # round prices J0 again and sends C, idle and 15 s away. Free in 70 s (90 s): kept
    d = {"A": 900.0, "B": 100.0, "C": 75.0}
    late = _waiting_for_b(d).dispatch(10.0, ["A", "C"], lambda c, p: d[c], soon_free={"B": 80.0})
    assert [t.carrier_ids for t in late] == [("C",)]
    assert _waiting_for_b(d).dispatch(10.0, ["A", "C"], lambda c, p: d[c], soon_free={"B": 70.0}) == []


def test_a_finishing_pair_is_one_unit_for_a_pair_move():
    # J0 (40 ft, crane_0) needed at 100 s, J1 (20 ft, crane_1) at 50 s. A+B finish their task in
    # 20 s, 100 m away (40 s), and stay coupled; C, D, E idle, 900 m away (180 s). Split, the
    # cheapest assignment gives A to J1 and B + C to J0 (a new pair); kept as one unit, J0 waits
    # for the pair and J1 takes C now, and J0 then starts with the pair coupled
    travel = TravelTime(5.0)
    d = {"A": 100.0, "B": 100.0, "C": 900.0, "D": 900.0, "E": 900.0}
    jobs = [Job("J0", "discharge", 40, "crane_0", "block_0"), Job("J1", "discharge", 20, "crane_1", "block_0")]
    cranes = [CRANE, CraneSpec("crane_1", 36.0, 10.0)]
    for finishing, j1 in ((None, []), ({"A": "B"}, [("C",)])):
        ops = TerminalOps(jobs, cranes, BLOCKS, "dual", list(d), policy=Assignment(travel), travel=travel)
        ops.cranes["crane_0"].ready_s, ops.cranes["crane_1"].ready_s = 100.0, 50.0
        tasks = ops.dispatch(0.0, ["C", "D", "E"], lambda c, p: d[c], soon_free={"A": 20.0, "B": 20.0},
                             finishing_pairs=finishing)
        assert [t.carrier_ids for t in tasks] == j1
    tasks = ops.dispatch(20.0, ["A", "B", "D", "E"], lambda c, p: d[c], coupled={"A": "B"})
    assert [t.carrier_ids for t in tasks] == [("A", "B")]  # the pair promised to J0 in the last loop
