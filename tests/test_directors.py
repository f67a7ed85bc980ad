"""Directors on the real co-simulation loop over a fake bridge: no SUMO.

The director protocol (`portsim.cosim.director`) is what the loop calls; these tests check the
directors' decisions (where AGVs go, in which order, when they dock, pair and split), the
dockings they log, and that the loop's fake SUMO saw exactly the vehicles the directors put on
the road.
"""
from __future__ import annotations

from dataclasses import replace

import pytest

from fakes import FakeBridge
from loop_ops import GAINS, LOOP, dual_ops_on_loop
from fixture_paths import FIXTURE_SCENARIOS_DIR
from portsim.core.kinematics import ActuatorLimits
from portsim.cosim.director import Director
from portsim.cosim.fleet import FleetSettings
from portsim.cosim.loop import CosimConfig, Cosimulation, DrivingSettings, MissionDirector, UnitSpec
from portsim.network.net import HandoverPoint, load_handover_points, load_net, net_file_of
from portsim.terminal.spots import depot_slots
from portsim.terminal.dual_fleet import OpsDirector, slot_front_axle
from portsim.terminal.ops import TerminalOps
from portsim.terminal.run import driving_travel
from portsim.terminal.scenario import load_terminal_scenario
from portsim.terminal.workload import BlockSpec, CraneSpec, Job
from portsim.core.vehicle import SMALL_AGV



def test_directors_implement_the_protocol():
    for cls in (MissionDirector, OpsDirector):
        for name in ("agv_layout", "parked_at_start", "update", "stats"):
            assert callable(getattr(cls, name, None)), (cls.__name__, name)
    assert set(Director.__dict__) >= {"agv_layout", "parked_at_start", "update", "stats"}


def test_mission_pair_docks_on_the_straight_fixture_without_sumo():
    config, net, _ = load_terminal_scenario(FIXTURE_SCENARIOS_DIR / "straight_pair.toml")
    bridge = FakeBridge()
    result = Cosimulation(config, net, bridge).run()
    assert [vid for vid, _ in bridge.added] == ["P1.L", "P1.F"] and bridge.removed == []
    assert len(result.dockings) == 1
    row = result.dockings.iloc[0]
    assert (row.point_id, row.leader_id, row.follower_id, row.approach) == ("end", "P1.L", "P1.F", "straight")
    # same controller and path as with SUMO (tests/test_cosim.py): the same few millimetres
    assert row.pos_err_m <= 0.0045 and bool(row.within_tol)
    assert bridge.steps == round(config.duration_s / config.sumo_step_s) + 1


def test_mission_to_a_parking_spot_waits_there_without_a_handover_time():
    config, net, _ = load_terminal_scenario(FIXTURE_SCENARIOS_DIR / "straight_pair.toml")
    end = config.points["end"]
    spot = HandoverPoint("spot", "parking", end.edge_id, end.lane_index, end.pos_m, end.x_m, end.y_m, end.heading_rad)
    unit = UnitSpec("P1", True, config.units[0].start_edge, config.units[0].start_pos_m, ("spot",))
    config = replace(config, points={**config.points, "spot": spot}, units=(unit,))
    director = MissionDirector(config.units, config.docking.dwell_s)
    result = Cosimulation(config, net, FakeBridge(), director=director).run()
    assert list(result.dockings.point_id) == ["spot"]
    assert director.units[0].state == "finished"  # dwelt 0 s, then found itself already there


@pytest.fixture(scope="module")
def ops_run():
    jobs = [Job("J1", "discharge", 40, "crane_0", "block_0"), Job("J2", "load", 20, "crane_0", "block_0")]
    net, ops, slots, config = dual_ops_on_loop(jobs, 700.0)
    director = OpsDirector(ops, slot_front_axle(slots, config.geometry.front_overhang_m))
    bridge = FakeBridge()
    result = Cosimulation(config, net, bridge, director=director).run()
    return ops, director, result, bridge


def test_ops_director_dispatches_pairs_and_lone_agvs(ops_run):
    ops, director, result, bridge = ops_run
    t = ops.tasks_frame().set_index("task_id")
    assert t.loc["T0001", "carrier_ids"] == "A04 A02" and t.loc["T0001", "leader_id"] == "A04"
    assert t.loc["T0002", "carrier_ids"] == "A03"
    assert ops.all_done()
    f = director.formations_frame()
    assert list(f.leader_id) == ["A04"] and list(f.follower_id) == ["A02"] and f.formed_s.notna().all()
    # two dockings per job (pick-up, drop-off); the 40 ft ones by the pair
    d = result.dockings
    assert len(d) == 4 and (d.follower_id == "A02").sum() == 2 and d.within_tol.all()
    # AGVs left their slots onto the road and came back off it: the fake SUMO saw exactly that
    assert sorted(v for v, _ in bridge.added) == ["A02", "A03", "A04"]
    assert sorted(bridge.removed) == ["A02", "A03", "A04"] and bridge.vehicles == {}


# ---------------------------------------------------------------- where a new pair meets
def _meeting_host():
    net = load_net(net_file_of(LOOP))
    points = {p.point_id: p for p in load_handover_points(LOOP, net)}
    ids = ["A01", "A02", "A03", "A04"]
    ops = TerminalOps([Job("J1", "discharge", 40, "crane_0", "block_0")], [CraneSpec("crane_0", 36.0, 15.0)],
                      [BlockSpec("block_0", 10.0)], "dual", ids, travel=driving_travel(DrivingSettings()))
    slots = depot_slots(net, points, len(ids), SMALL_AGV.length_m)
    config = CosimConfig(net_file_of(LOOP), points, duration_s=10.0)
    director = OpsDirector(ops, slot_front_axle(slots, config.geometry.front_overhang_m))
    return director, Cosimulation(config, net, FakeBridge(), director=director)


def _brute_force(director, sim, pair, station):
    """Every role and candidate bay (the loop's depot slots are never one behind the other: the
    follower comes once its leader is parked), ETA by the same drive times: (ETA, leader, bay) sorted."""
    spot = sim.points[station]
    back = sim.spacing_m - sim.geometry.wheelbase_m
    out = []
    for lead, fol in (pair, pair[::-1]):
        lc, fc = director.carriers[lead], director.carriers[fol]
        for k in ([director.buffer.bay_of(lead)] if lc.state == "parked" else director.buffer.free()):
            edge, pos = director.buffer.bays[k]
            t_lead = 0.0 if lc.state == "parked" else sim.drive_time_to_s(lc.agv, edge, pos)
            out.append((t_lead + sim.drive_time_to_s(fc.agv, edge, pos - back)
                        + sim.drive_time_s(edge, pos, spot.edge_id, spot.pos_m, paired=True), lead, (edge, pos)))
    return sorted(out)


def test_a_parked_pair_meets_at_the_bay_nearer_the_pick_up():
    # A02 in west 15.6, A04 in west 35.6 (the west lane runs south into the quay lane): A04 leads
    # from its bay and A02 closes up 12.8 m behind it; the other way round A04 would drive the loop
    director, sim = _meeting_host()
    leader, follower, k, k_follower, eta = director._meeting(sim, ("A02", "A04"), "crane_0")
    assert (leader, follower, director.buffer.bays[k], k_follower) == ("A04", "A02", ("west", 35.6), None)
    best = _brute_force(director, sim, ("A02", "A04"), "crane_0")
    assert eta == pytest.approx(best[0][0], rel=1e-12) and best[1][0] > eta + 60.0
    assert eta == pytest.approx(sim.drive_time_s("west", 15.6, "west", 28.4)
                                + sim.drive_time_s("west", 35.6, "quay", 150.0, paired=True), rel=1e-12)


def test_a_road_carrier_meets_a_parked_one_at_its_bay_or_the_best_free_one():
    director, sim = _meeting_host()
    # A04 leaves its bay: on the road at the block (yard 150); A02 parked in west 15.6
    director.buffer.release("A04")
    director.carriers["A04"].state, director.carriers["A04"].bay = "free", None
    sim.where[3] = ("yard", 150.0)
    sim.parked[3] = False
    leader, follower, k, _, eta = director._meeting(sim, ("A02", "A04"), "crane_0")
    bay = director.buffer.bays[k]
    best = _brute_force(director, sim, ("A02", "A04"), "crane_0")
    # the parked A02 leads from its bay; A04 comes down the west lane to close up behind it
    assert (leader, follower, bay) == ("A02", "A04", ("west", 15.6)) and (leader, bay) == best[0][1:]
    assert eta == pytest.approx(best[0][0], rel=1e-12)
    # with the roles fixed, the road carrier leads to the free bay that is best for the pair
    fixed = director._meeting(sim, ("A04", "A02"), "crane_0", fixed=True)
    assert fixed[:2] == ("A04", "A02")
    assert fixed[4] == pytest.approx(min(e for e, lead, _ in best if lead == "A04"), rel=1e-12)


def test_a_follower_holding_on_the_road_is_never_in_its_leaders_way():
    # a pair split at the block: A04 (front axle yard 156.1) ahead of A02 (yard 148.9), both on
    # the road. A02 leading would have to pass A04 standing still: only A04 may lead
    director, sim = _meeting_host()
    for cid, agv, pos in (("A02", 1, 148.9), ("A04", 3, 156.1)):
        director.buffer.release(cid)
        director.carriers[cid].state, director.carriers[cid].bay = "free", None
        sim.where[agv], sim.parked[agv] = ("yard", pos), False
    margin = sim.spacing_m + 1.2
    for edge, pos in (director.buffer.bays[k] for k in director.buffer.free()):
        assert sim.stands_in_way(1, edge, pos, 3, margin) and not sim.stands_in_way(3, edge, pos, 1, margin)
    assert director._meeting(sim, ("A02", "A04"), "crane_0")[:2] == ("A04", "A02")


@pytest.mark.parametrize("start, target", [(("west", 15.6), "crane_0"), (("east", 35.6), "block_0"),
                                           (("quay", 160.0), "crane_0")])
def test_drive_time_is_when_a_lone_agv_docks(start, target):
    # the dispatcher's ETA of a small AGV (the reference profile it will be given) against the
    # docking time of one alone on the loop, SMC driving it: within 3 s (measured 0.8-2.5 s early:
    # the docking is logged once the AGV has settled, the profile's last metres are the slowest)
    net = load_net(net_file_of(LOOP))
    points = {p.point_id: p for p in load_handover_points(LOOP, net)}
    cfg = CosimConfig(net_file_of(LOOP), points, duration_s=200.0, units=(UnitSpec("U1", False, *start, (target,)),),
                      fleet=FleetSettings(controller="smc", gains=GAINS, limits=ActuatorLimits(ang_accel_max_radps2=5.0)))
    sim = Cosimulation(cfg, net, FakeBridge())
    p = points[target]
    eta = sim.drive_time_s(*start, p.edge_id, p.pos_m)
    docked = sim.run().dockings.time_s.iloc[0]
    assert abs(docked - eta) <= 3.0


def test_drive_times_on_kept_route_paths_equal_paths_built_anew():
    """`Cosimulation._route_path` builds a route's path and bound once: every drive time priced on
    it, from generated stops along terminal_a's handover points, is the one a path built anew for
    that trip gives, bit for bit; the kept arrays are read-only (no trip can bend another's)."""
    import numpy as np

    from portsim.core.paths import profile_time_s, speed_bound, speed_profile
    from portsim.cosim.loop import ROUTE_MIN_AHEAD_M
    from portsim.network.routes import route_path
    from portsim.terminal.scenario import resolve_scenario

    config, net, _ = load_terminal_scenario(resolve_scenario("terminal_a"))
    c = config.of_fleet("dual")
    sim = Cosimulation(c, net, FakeBridge())
    d, limits = c.driving, c.fleet.limits
    v_max = min(d.cruise_speed_mps, limits.speed_max_mps)
    rng = np.random.default_rng(3)
    points = sorted(c.points.values(), key=lambda p: p.point_id)
    priced = 0
    for k in range(60):
        a, b = rng.choice(len(points), 2, replace=False)
        start, end = points[a], points[b]
        from_pos = start.pos_m + float(rng.uniform(-3.0, 3.0))  # a few metres around the point: other trips, same route
        paired = bool(k % 2)
        t = sim.drive_time_s(start.edge_id, from_pos, end.edge_id, end.pos_m, paired=paired)
        routed = sim.router.route(start.edge_id, from_pos, end.edge_id, end.pos_m, min_ahead_m=ROUTE_MIN_AHEAD_M)
        if routed is None:
            assert t == np.inf
            continue
        rp = route_path(net, routed[0], conflicts=sim.conflicts, extend_m=20.0)
        s_stop = rp.edge_start_s_m[len(routed[0]) - 1] + end.pos_m
        v = speed_profile(rp.path, s_stop, v_max, d.accel_mps2, d.decel_mps2, d.lateral_accel_mps2, s_start_m=from_pos,
                          backend=c.fleet.backend, yaw_accel_radps2=d.yaw_accel_radps2,
                          trailing_m=c.fleet.spacing_m if paired else 0.0,
                          bound_mps=speed_bound(rp.path, v_max, d.lateral_accel_mps2, d.yaw_accel_radps2))
        assert t == profile_time_s(rp.path.s_m, v), (start.point_id, end.point_id, from_pos)
        priced += 1
    kept = list(sim._paths.values())
    assert priced > 40 and len(kept) < priced  # routes were shared between the priced trips
    rp, bound = kept[0]
    with pytest.raises(ValueError, match="read-only"):
        rp.path.x_m[0] = 0.0
    with pytest.raises(ValueError, match="read-only"):
        bound[0] = 0.0
