"""The single 15 m AGV fleet on the loop fixture (one crane point, one block point), in SUMO,
through the same loop and director as the small AGVs (`Cosimulation`, `OpsDirector`)."""
from __future__ import annotations

import pytest

from portsim.core.kinematics import ActuatorLimits
from portsim.core.vehicle import SINGLE_AGV
from portsim.cosim.fleet import FleetSettings
from portsim.cosim.loop import CosimConfig, Cosimulation, DrivingSettings
from portsim.cosim.recorder import DOCKING_COLUMNS
from portsim.util.errors import PortsimInputError
from portsim.network.zones import network_lanes
from portsim.terminal.dual_fleet import OpsDirector, slot_front_axle
from portsim.terminal.kpis import compute_kpis
from portsim.terminal.run import driving_travel
from portsim.terminal.spots import carrier_ids, depot_slots
from fixture_paths import FIXTURE_NETWORKS_DIR
from portsim.network.net import load_handover_points, load_net, net_file_of
from portsim.util.output import write_csv
from portsim.sumo.bridge import SumoBridge
from portsim.terminal.ops import TerminalOps
from portsim.terminal.workload import BlockSpec, CraneSpec, Job, generate_jobs

LOOP = FIXTURE_NETWORKS_DIR / "loop"
CRANES = [CraneSpec("crane_0", 36.0, 15.0)]
BLOCKS = [BlockSpec("block_0", 10.0)]
LIMITS = ActuatorLimits(wheelbase_m=SINGLE_AGV.body.wheelbase_m)  # the printed 0.25 rad/s^2, with the rac


@pytest.fixture(scope="module")
def loop():
    net = load_net(net_file_of(LOOP))
    return net, {p.point_id: p for p in load_handover_points(LOOP, net)}


def run(loop, jobs, n_agvs, duration_s=900.0):
    net, points = loop
    ids = carrier_ids("single", n_agvs)
    ops = TerminalOps(jobs, CRANES, BLOCKS, "single", ids, travel=driving_travel(DrivingSettings()))
    cfg = CosimConfig(net_file_of(LOOP), points, duration_s=duration_s, vehicle=SINGLE_AGV,
                      fleet=FleetSettings(controller="rac", limits=LIMITS),
                      driving=DrivingSettings(yaw_accel_radps2=0.125))
    slots = slot_front_axle(depot_slots(net, points, n_agvs, SINGLE_AGV.length_m), SINGLE_AGV.body.front_overhang_m)
    with SumoBridge(cfg.net_file, step_length_s=cfg.sumo_step_s, seed=1, vehicle_types=(SINGLE_AGV,)) as bridge:
        result = Cosimulation(cfg, net, bridge, director=OpsDirector(ops, slots, points=points)).run()
    return ops, result


def test_a_15m_agv_completes_a_job_without_collisions(loop):
    ops, r = run(loop, [Job("J1", "discharge", 40, "crane_0", "block_0")], 1)
    assert ops.all_done()
    assert r.collisions.empty and len(r.emergency_stops) == 0
    j = ops.jobs_frame().iloc[0]
    assert j.carrier_ids == "S01" and j.fleet == "single"
    assert 0 < j.pickup_docked_s <= j.crane_start_s < j.pickup_done_s < j.dropoff_docked_s < j.dropoff_done_s
    assert j.pickup_done_s == pytest.approx(j.crane_start_s + 15.0)
    assert j.dropoff_done_s == pytest.approx(j.dropoff_docked_s + 10.0)
    d = r.dockings
    assert list(d.columns) == DOCKING_COLUMNS and list(d.point_id) == ["crane_0", "block_0"]
    assert (d.fleet == "single").all() and (d.follower_id == "").all() and d.within_tol.all()
    assert d.pos_err_m.max() < 0.02 and d.heading_err_rad.abs().max() < 0.035
    assert r.road_area_m2s > 0 and not r.lanes.empty
    c = ops.carrier_frame(r.sim_time_s)
    assert set(c.state) >= {"empty", "loaded", "docking", "handover"}  # idle from t = 0 has zero length


def test_two_20ft_ride_one_15m_agv(loop):
    jobs = [Job("J1", "load", 20, "crane_0", "block_0"), Job("J2", "load", 20, "crane_0", "block_0")]
    ops, r = run(loop, jobs, 2)
    j = ops.jobs_frame()
    assert list(j.carrier_ids) == ["S01", "S01"] or list(j.carrier_ids) == ["S02", "S02"]
    assert j.dropoff_done_s.notna().all() and r.collisions.empty
    assert list(j.crane_seq) == [0, 1]
    assert j.pickup_done_s.iloc[1] == pytest.approx(j.pickup_docked_s.iloc[0] + 20.0)  # one block leg, 2 x 10 s
    assert len(ops.tasks_frame()) == 1


def test_same_seed_same_jobs_csv_bytes(loop, tmp_path):
    outs = []
    for k in range(2):
        jobs = generate_jobs(8, None, 0.5, CRANES, BLOCKS, seed=5)
        ops, r = run(loop, jobs, 3, duration_s=1500.0)
        assert r.collisions.empty and ops.all_done()
        path = tmp_path / f"jobs_{k}.csv"
        write_csv(ops.jobs_frame(), path)
        write_csv(r.dockings, tmp_path / f"dockings_{k}.csv")
        outs.append(path)
    assert outs[0].read_bytes() == outs[1].read_bytes()
    net, _ = loop
    lengths = network_lanes(net)[0]  # every lane the loop samples, junction lanes included
    k = compute_kpis("single", ops.jobs_frame(), ops.crane_frame(r.sim_time_s), ops.carrier_frame(r.sim_time_s),
                     ops.tasks_frame(), ops.queue_frame(), r.lanes, lengths, r.dockings, r.collisions, r.sim_time_s,
                     emergency_stops=len(r.emergency_stops), road_area_m2s=r.road_area_m2s)["metrics"]
    assert k["jobs_completed"] == 8 and k["collisions"] == 0 and k["moves_per_hour"] > 0
    assert 0 < k["agv_utilization"] <= 1 and k["docking_within_tol"] == 1.0
    assert (tmp_path / "dockings_0.csv").read_bytes() == (tmp_path / "dockings_1.csv").read_bytes()


def test_depot_slots(loop):
    net, points = loop
    slots = depot_slots(net, points, 4, 15.0)
    assert slots == [("east", 25.0), ("west", 25.0), ("east", 45.0), ("west", 45.0)]
    with pytest.raises(PortsimInputError, match="do not fit in the depot"):
        depot_slots(net, points, 100, 15.0)
    with pytest.raises(PortsimInputError, match="n_agvs must be >= 1"):
        carrier_ids("single", 0)
