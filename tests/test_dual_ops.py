"""The small-AGV fleet on jobs (dispatch, pairing, formation, split) on the loop fixture."""
from __future__ import annotations

import pytest

from portsim.cosim.loop import Cosimulation
from portsim.terminal.dual_fleet import OpsDirector, slot_front_axle
from portsim.sumo.bridge import SumoBridge
from portsim.terminal.workload import Job
from loop_ops import AGV_IDS, dual_ops_on_loop



@pytest.fixture(scope="module", params=[True, False], ids=["keep_pairs", "split_pairs"])
def run(request):
    jobs = [Job("J1", "discharge", 40, "crane_0", "block_0"), Job("J2", "load", 20, "crane_0", "block_0"),
            Job("J3", "discharge", 40, "crane_0", "block_0")]
    net, ops, slots, config = dual_ops_on_loop(jobs, 900.0)
    director = OpsDirector(ops, slot_front_axle(slots, config.geometry.front_overhang_m), keep_pairs=request.param)
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, seed=1) as bridge:
        result = Cosimulation(config, net, bridge, director=director).run()
    return ops, director, result, slots


def test_depot_layout(run):
    # two equal point-free edges, taken round-robin, ties by id: east, west, east, west
    *_, slots = run
    assert [e for e, _ in slots] == ["east", "west", "east", "west"]


def test_assignments_and_order(run):
    ops, _, _, _ = run
    t = ops.tasks_frame().set_index("task_id")
    # J1 (40 ft, pick-up at crane_0 on the quay): the two west-lane AGVs are nearest (the west lane
    # runs south into the quay lane); A04 stands further down it, so it is nearer and leads
    assert t.loc["T0001", "job_ids"] == "J1" and t.loc["T0001", "carrier_ids"] == "A04 A02"
    assert t.loc["T0001", "leader_id"] == "A04"
    # J2 (20 ft load, pick-up at block_0 on the yard lane): one of the east-lane AGVs, the one
    # further up the east lane (A03) is nearer to the yard lane
    assert t.loc["T0002", "job_ids"] == "J2" and t.loc["T0002", "carrier_ids"] == "A03"
    # J3 (40 ft) needs two: it waits for two free AGVs, and takes them where they stand as the
    # J1 pair finishes (no trip to the buffer in between)
    assert t.loc["T0003", "job_ids"] == "J3" and t.loc["T0003", "assigned_s"] >= t.loc["T0001", "done_s"] - 1e-9
    assert len(t.loc["T0003", "carrier_ids"].split()) == 2
    assert t.loc["T0003", "assigned_s"] == min(t.loc["T0001", "done_s"], t.loc["T0002", "done_s"]) or \
        t.loc["T0003", "assigned_s"] == max(t.loc["T0001", "done_s"], t.loc["T0002", "done_s"])


def test_all_jobs_done_docked_and_formed(run):
    ops, director, result, _ = run
    assert ops.all_done()
    assert result.collisions.empty
    d = result.dockings
    assert len(d) == 6 and d.within_tol.all()  # pick-up and drop-off of each job
    pairs = d[d.follower_id != ""]
    assert len(pairs) == 4  # J1 and J3 by pairs, J2 alone
    assert (pairs.leader_id.iloc[0], pairs.follower_id.iloc[0]) == ("A04", "A02")
    assert (d.gap_err_m.abs().dropna() <= 0.02).all()  # the 1.0 m between the bodies, to docking accuracy
    f = director.formations_frame()
    t = ops.tasks_frame().set_index("task_id")
    if director.keep_pairs and t.loc["T0003", "carrier_ids"] == t.loc["T0001", "carrier_ids"]:
        # the J1 pair, still coupled, takes J3 as it is: no new formation
        assert list(f.task_id) == ["T0001"] and director.stats()["kept_pair_tasks"] == 1
    else:
        assert list(f.task_id) == ["T0001", "T0003"] and director.stats()["kept_pair_tasks"] == 0
    assert f.formed_s.notna().all() and (f.failed == "").all()
    assert (f.start_s <= f.formed_s).all() and (f.formed_s <= f.docked_s).all()
    assert (f.formed_distance_m > 0).all()


def test_energy_meter_gets_the_ops_payloads_of_every_step():
    """The director reads payloads and duties from the ops only after the ops loaded, unloaded or
    (re)assigned a carrier; the meter must still get, at every step, what the ops says then."""
    jobs = [Job("J1", "discharge", 40, "crane_0", "block_0"), Job("J2", "load", 20, "crane_0", "block_0")]
    net, ops, slots, config = dual_ops_on_loop(jobs, 600.0)
    ids = AGV_IDS
    steps = []

    class Checked(OpsDirector):
        def update(self, sim, t_s):
            self.ops.step(t_s)  # as update does first (idempotent)
            fresh = ([self.ops.carrier_payload_kg(c, self.container_mass_kg) for c in ids], [self.ops.on_duty(c) for c in ids])
            meter, advance = self.energy, self.energy.advance
            meter.advance = lambda v, dt: (steps.append((fresh, meter.payload_kg.tolist(), meter.on_duty.tolist())),
                                           advance(v, dt))
            super().update(sim, t_s)
            del meter.advance

    director = Checked(ops, slot_front_axle(slots, config.geometry.front_overhang_m))
    with SumoBridge(config.net_file, step_length_s=config.sumo_step_s, seed=1) as bridge:
        Cosimulation(config, net, bridge, director=director).run()
    assert len(steps) == 6000
    assert all(fresh == (payload, duty) for fresh, payload, duty in steps)
    loaded = sum(max(payload) > 0.0 for _, payload, _ in steps)
    assert 0 < loaded < len(steps) and any(any(d) for *_, d in steps) and not all(all(d) for *_, d in steps)
