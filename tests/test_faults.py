"""Faults in traffic (`portsim.cosim.faults`) in both fleets, and the one emergency-stop rule
(`portsim.core.safety`): a hand-made speed trace, a fault on the straight fixture in SUMO
(braking distance in closed form, the unit behind stops behind it, the task after the fault,
faults.csv), long faults that hand the task to other carriers (small AGVs over the fake bridge,
15 m AGVs in SUMO), and the scenario keys."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fakes import FakeBridge
from fixture_paths import FIXTURE_NETWORKS_DIR, FIXTURE_SCENARIOS_DIR
from portsim.core.kinematics import ActuatorLimits
from portsim.core.safety import EMERGENCY_DECEL_MPS2, emergency_stops
from portsim.cosim.faults import FAULT_COLUMNS, FaultSettings, FaultSpec, braking_distance_m
from portsim.cosim.fleet import FleetSettings
from portsim.cosim.loop import CosimConfig, Cosimulation
from portsim.network.net import load_handover_points, load_net, net_file_of
from portsim.core.vehicle import SMALL_AGV
from portsim.sumo.bridge import SumoBridge
from portsim.terminal.spots import carrier_ids, depot_slots
from portsim.core.vehicle import SINGLE_AGV
from dataclasses import replace
from portsim.terminal.dual_fleet import OpsDirector, slot_front_axle
from portsim.terminal.kpis import fault_kpis
from portsim.terminal.ops import TerminalOps
from portsim.terminal.run import driving_travel
from portsim.cosim.loop import DrivingSettings
from portsim.terminal.scenario import load_terminal_scenario
from portsim.terminal.workload import BlockSpec, CraneSpec, Job
from portsim.util.errors import PortsimInputError

LOOP = FIXTURE_NETWORKS_DIR / "loop"
GAINS = (("eps1", 0.01), ("eps2", 0.01), ("xi1", 0.001), ("xi2", 0.01), ("k1", 1.5), ("k2", 1.5))
DT = 0.1  # [s] SUMO step


# ---------------------------------------------------------------------------- the e-stop rule
def test_emergency_stops_count_exactly_the_hand_made_episodes():
    a = EMERGENCY_DECEL_MPS2
    v = np.zeros((12, 3))
    v[:, 0] = 6.0 - 0.5 * a * DT * np.arange(12)  # braking at half the threshold all along: none
    v[:3, 1] = 6.0
    v[3:, 1] = 6.0 - 1.5 * a * DT * np.arange(1, 10)  # one episode from sample 3 on, 9 samples long
    v[:, 1] = np.maximum(v[:, 1], 0.0)
    v[:, 2] = [5, 5, 5 - 2 * a * DT, 5 - 2 * a * DT, 5 - 2 * a * DT - 1.01 * a * DT, 4, 4, 4 - 3 * a * DT, 3, 3,
               3 - 0.99 * a * DT, 3]  # two episodes (samples 2 and 4 are one: 3 brakes less; 7 another), 10 below
    k, i = emergency_stops(v, DT)
    assert list(zip(k.tolist(), i.tolist())) == [(2, 2), (3, 1), (4, 2), (7, 2)]
    # the same trace at a threshold above all of them: none; the sample-3-only ramp of column 1 ends
    # where the speed hits 0, so its episode does not split in two
    assert emergency_stops(v, DT, 3.1 * a)[0].size == 0


# ---------------------------------------------------------------------------- a fault in SUMO
@pytest.fixture(scope="module")
def straight_fault():
    config, net, _ = load_terminal_scenario(FIXTURE_SCENARIOS_DIR / "straight_fault.toml")
    poses = []
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, seed=config.seed) as bridge:
        sim = Cosimulation(config, net, bridge)
        result = sim.run(record_poses=poses)
    return config, sim, result, poses


def test_fault_row_and_no_collision(straight_fault):
    config, sim, r, _ = straight_fault
    (_, spec), = config.faults
    assert r.collisions.empty
    assert list(r.faults.columns) == FAULT_COLUMNS and len(r.faults) == 1
    row = r.faults.iloc[0]
    assert (row.agv, row.start_s, row.end_s, row["where"], row.task, row.outcome) == (
        "P1.F", spec.start_s, spec.end_s, "road_0", "P1", "resumed")
    # where it was when the fault began: the follower's rear axle, on the lane (y = 0)
    assert row.y_m == pytest.approx(0.0, abs=0.01)
    assert r.emergency_stops.empty  # a fault stop is a smooth stop, not an emergency


def test_faulty_pair_stops_within_the_braking_distance(straight_fault):
    config, sim, r, poses = straight_fault
    (_, spec), = config.faults
    a = config.fault_settings.decel_mps2
    x = np.array([p[0] for p in poses])  # front bumpers along the straight (+x)
    v = np.array([p[3] for p in poses])
    k0 = int(round(spec.start_s / DT))  # poses[k] are placed for t = (k + 1) dt: k0 is the first under the fault
    lead, fol = sim.index["P1.L"], sim.index["P1.F"]
    v0 = v[k0 - 1, lead]
    assert v0 > 5.0  # at cruise
    k_stop = k0 + int(np.argmax(v[k0:, lead] <= 1e-9))
    travel = x[k_stop, lead] - x[k0 - 1, lead]
    # closed form v0^2 / 2a, to within what one 0.1 s step of the reference's cap update gives
    assert travel == pytest.approx(braking_distance_m(v0, a), abs=v0 * DT)
    assert (k_stop - k0 + 1) * DT == pytest.approx(v0 / a, abs=2 * DT)
    # smoothly: the cap falls once a SUMO step and the reference follows it at its soft braking,
    # so no step brakes harder than that (1.2 m/s^2) and none near the e-stop threshold
    decel = -np.diff(v[k0 - 1:k_stop + 1, [lead, fol]], axis=0) / DT
    assert decel.max() <= 1.01 * max(a, config.fleet.cap_soft_brake_mps2)
    # it stands until the fault ends, the follower its spacing behind
    k_end = int(round(spec.end_s / DT)) - 1
    assert np.all(v[k_stop:k_end, [lead, fol]] <= 1e-9)


def test_the_one_behind_stops_behind_and_the_task_completes_after(straight_fault):
    config, sim, r, poses = straight_fault
    (_, spec), = config.faults
    x = np.array([p[0] for p in poses])
    v = np.array([p[3] for p in poses])
    fol, lone = sim.index["P1.F"], sim.index["L1"]
    k_end = int(round(spec.end_s / DT)) - 1
    gap = (x[:, fol] - config.geometry.length_m) - x[:, lone]  # follower's rear bumper to L1's front bumper
    assert gap.min() > 0.0
    assert v[k_end - 10:k_end, lone].max() <= 1e-9  # L1 stands behind it before the fault ends
    # the standstill gap of the yielding rule, to the half sample of its look-ahead
    assert gap[k_end - 1] == pytest.approx(config.yielding.standstill_gap_m, abs=config.yielding.sample_step_m)
    d = r.dockings
    assert list(d.leader_id) == ["P1.L"] and d.time_s.iloc[0] > spec.end_s and bool(d.within_tol.iloc[0])


# ---------------------------------------------------------------------------- long faults reassign
def _ops_run(fault: FaultSpec, reassign_after_s: float, n_agvs: int = 6, duration_s: float = 600.0):
    net = load_net(net_file_of(LOOP))
    points = {p.point_id: p for p in load_handover_points(LOOP, net)}
    jobs = [Job("J1", "discharge", 40, "crane_0", "block_0"), Job("J2", "load", 20, "crane_0", "block_0")]
    ids = [f"A{i:02d}" for i in range(1, n_agvs + 1)]
    ops = TerminalOps(jobs, [CraneSpec("crane_0", 36.0, 15.0)], [BlockSpec("block_0", 10.0)], "dual", ids,
                      travel=driving_travel(DrivingSettings()))
    slots = depot_slots(net, points, len(ids), SMALL_AGV.length_m)
    fs = FaultSettings(1.0, reassign_after_s)
    config = CosimConfig(net_file_of(LOOP), points, duration_s=duration_s,
                         fleet=FleetSettings(controller="smc", gains=GAINS, limits=ActuatorLimits(ang_accel_max_radps2=5.0)),
                         faults=(("dual", fault),), fault_settings=fs)
    director = OpsDirector(ops, slot_front_axle(slots, config.geometry.front_overhang_m), reassign_after_s=reassign_after_s)
    result = Cosimulation(config, net, FakeBridge(), director=director).run()
    return ops, director, result


def test_long_fault_of_a_coupled_pair_reassigns_the_task_without_sumo():
    # T0001 (J1, 40 ft) goes to A06 leading A04 (nearest first); A04 is coupled from 8.9 s
    fault = FaultSpec("A04", 20.0, 100.0)
    ops, director, r = _ops_run(fault, reassign_after_s=30.0)
    t = ops.tasks_frame().set_index("task_id")
    assert "A04" not in t.loc["T0001", "carrier_ids"].split() and "A06" not in t.loc["T0001", "carrier_ids"].split()
    assert ops.all_done() and r.collisions.empty
    f = r.faults.iloc[0]
    assert (f.agv, f.start_s, f.end_s, f.task, f.outcome) == ("A04", 20.0, 120.0, "T0001", "reassigned")
    forms = director.formations_frame()
    assert list(forms.failed) == ["reassigned: a carrier in a fault", ""]
    # handed over as soon as the fault had lasted reassign_after_s (the pair stood still by then)
    assert forms.start_s.iloc[1] == pytest.approx(fault.start_s + 30.0)
    # the J1 dockings are the new pair's, after the handover; the repaired A04 went home
    d = r.dockings[r.dockings.follower_id != ""]
    assert set(d.leader_id) == {t.loc["T0001", "leader_id"]} and (d.time_s > fault.start_s + 30.0).all()
    assert {c.state for c in director.carriers.values()} == {"parked"}
    assert fault_kpis(r.faults, r.sim_time_s) == {"n_faults": 1.0, "fault_downtime_s": 100.0, "reassigned": 1.0}


def test_short_fault_resumes_the_same_carriers_without_sumo():
    ops, director, r = _ops_run(FaultSpec("A04", 20.0, 20.0), reassign_after_s=30.0)
    t = ops.tasks_frame().set_index("task_id")
    assert t.loc["T0001", "carrier_ids"] == "A06 A04" and ops.all_done()
    assert list(r.faults.outcome) == ["resumed"] and list(director.formations_frame().failed) == [""]


@pytest.mark.parametrize("duration_s, outcome", [(20.0, "resumed"), (100.0, "reassigned")])
def test_a_15m_agv_fault_brakes_at_the_fault_rate_and_resumes_or_reassigns(duration_s, outcome):
    """The 15 m fleet on the same loop and director: its faulty AGV brakes to a stop at the
    fault deceleration (never harder than the e-stop rule), stands, and resumes or hands over."""
    net = load_net(net_file_of(LOOP))
    points = {p.point_id: p for p in load_handover_points(LOOP, net)}
    jobs = [Job("J1", "discharge", 40, "crane_0", "block_0"), Job("J2", "load", 20, "crane_0", "block_0")]
    ids = carrier_ids("single", 3)
    ops = TerminalOps(jobs, [CraneSpec("crane_0", 36.0, 15.0)], [BlockSpec("block_0", 10.0)], "single", ids,
                      travel=driving_travel(DrivingSettings()))
    slots = depot_slots(net, points, len(ids), SINGLE_AGV.length_m)
    a = 1.0
    fault = FaultSpec("S02", 20.0, duration_s)
    lim = ActuatorLimits(wheelbase_m=SINGLE_AGV.body.wheelbase_m, ang_accel_max_radps2=5.0)
    config = CosimConfig(net_file_of(LOOP), points, duration_s=600.0, vehicle=SINGLE_AGV,
                         fleet=FleetSettings(controller="smc", gains=GAINS, limits=lim),
                         faults=(("single", fault),), fault_settings=FaultSettings(a, 30.0))
    director = OpsDirector(ops, slot_front_axle(slots, SINGLE_AGV.body.front_overhang_m), reassign_after_s=30.0)
    sim = Cosimulation(config, net, FakeBridge(), director=director)
    r = sim.run()
    t, v = sim.recorder.speed_trace()
    v = v[:, ids.index("S02")]
    k0 = int(round(fault.start_s / DT))
    v0 = v[k0]
    assert v0 > 1.0  # on its way when the fault strikes
    k_stop = k0 + int(np.argmax(v[k0:] <= 1e-3))
    # a ramp at a: stopped within v0 / a plus the controller's lag (the kernel tracks a braking reference)
    assert (k_stop - k0) * DT == pytest.approx(v0 / a, abs=1.0)
    assert (-np.diff(v[k0:k_stop + 1]) / DT).max() <= 1.3 * a
    assert np.all(v[k_stop:int(round(fault.end_s / DT)) - 1] <= 1e-2)
    assert ops.all_done() and r.collisions.empty and r.emergency_stops.empty
    f = r.faults.iloc[0]
    assert (f.agv, f.start_s, f.end_s, f.task, f.outcome) == ("S02", 20.0, 20.0 + duration_s, "T0001", outcome)
    task_carriers = ops.tasks_frame().set_index("task_id").loc["T0001", "carrier_ids"]
    assert (task_carriers == "S02") == (outcome == "resumed")


# ---------------------------------------------------------------------------- scenario keys
def _scenario(tmp_path, faults: str, fault_handling: str = ""):
    src = (FIXTURE_SCENARIOS_DIR / "single_lane_ops.toml").read_text()
    src = src.replace('network = "../networks/single_lane_terminal"',
                      f'network = "{(FIXTURE_NETWORKS_DIR / "single_lane_terminal").as_posix()}"')
    p = tmp_path / "s.toml"
    p.write_text(src + fault_handling + faults)
    return p


def test_faults_in_a_terminal_scenario_are_drawn_by_the_seed(tmp_path):
    p = _scenario(tmp_path, '[[faults]]\nagv = "random"\nstart_s = 100.0\nduration_s = 30.0\n'
                            '[[faults]]\nagv = "S03"\nstart_s = 5.0\nduration_s = 1.0\n',
                  "[fault_handling]\ndecel_mps2 = 2.0\nreassign_after_s = 60.0\n")
    config, _, _ = load_terminal_scenario(p)
    assert [fl for fl, _ in config.faults] == ["dual", "single", "single"]
    (_, d), (_, s), (_, named) = config.faults
    assert d.agv_id.startswith("A") and s.agv_id.startswith("S") and named == FaultSpec("S03", 5.0, 1.0)
    assert config.fault_settings == FaultSettings(2.0, 60.0)
    assert load_terminal_scenario(p)[0].faults == config.faults  # same seed, same draw
    draws = {load_terminal_scenario(p, seed=k)[0].faults[0][1].agv_id for k in range(1, 9)}
    assert len(draws) > 1  # another seed, another AGV
    # a --duration the faults fall in keeps them; one that ends before a fault's start is refused
    # (docs/terminal.md: a start outside the run exits 2)
    assert load_terminal_scenario(p, duration_s=150.0)[0].faults == config.faults
    with pytest.raises(PortsimInputError, match=r"\[faults.0\] start_s: must be in \[0, --duration 50\)"):
        load_terminal_scenario(p, duration_s=50.0)


@pytest.mark.parametrize("faults, key, words", [
    ('[[faults]]\nagv = "A99"\nstart_s = 1.0\nduration_s = 1.0\n', "[faults.0] agv", "no AGV 'A99'"),
    ('[[faults]]\nagv = "S01"\nfleet = "dual"\nstart_s = 1.0\nduration_s = 1.0\n', "[faults.0] agv", "no AGV 'S01' in the dual fleet"),
    ('[[faults]]\nagv = "random"\nfleet = "all"\nstart_s = 1.0\nduration_s = 1.0\n', "[faults.0] fleet", "'both'"),
    ('[[faults]]\nagv = "A01"\nstart_s = 4000.0\nduration_s = 1.0\n', "[faults.0] start_s", "duration_s"),
    ('[[faults]]\nagv = "A01"\nstart_s = 1.0\nduration_s = 0.0\n', "[faults.0] duration_s", "in (0, 1e+06]"),
    ('[[faults]]\nagv = "A01"\nstart_s = 1.0\nduration_s = 1.0\nwhen = 3\n', "[faults.0] when", "unknown key"),
    ('[fault_handling]\ndecel_mps2 = 7.0\n', "[fault_handling] decel_mps2", "accel_min_mps2"),
])
def test_bad_fault_keys_name_the_file_and_key(tmp_path, faults, key, words):
    p = _scenario(tmp_path, faults)
    with pytest.raises(PortsimInputError) as e:
        load_terminal_scenario(p)
    msg = str(e.value)
    assert msg.startswith(str(p)) and key in msg and words in msg and "\n" not in msg


def test_fault_kpis_count_open_faults_up_to_the_end():
    import pandas as pd
    f = pd.DataFrame([["A01", 10.0, 40.0, "w", 0, 0, "T1", "resumed"], ["A02", 90.0, math.nan, "w", 0, 0, "", "open"]],
                     columns=FAULT_COLUMNS)
    assert fault_kpis(f, 100.0) == {"n_faults": 2.0, "fault_downtime_s": 40.0, "reassigned": 0.0}
