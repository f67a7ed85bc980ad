"""The yard crane at each block (`[yard_crane]`, `TerminalOps` with `yard_service_s`): closed forms
of its queue, the sampled service times against their parameters, and the scenario section."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fixture_paths import FIXTURE_SCENARIOS_DIR
from portsim.terminal.dispatch import FirstIdle, TravelTime
from portsim.terminal.ops import TerminalOps
from portsim.terminal.scenario import load_terminal_scenario
from portsim.terminal.workload import BlockSpec, CraneSpec, Job, YardCraneSettings, yard_service_s
from portsim.util import streams
from portsim.util.errors import PortsimInputError

HANDOVER_S = 10.0
TRAVEL = TravelTime(6.0, 1.0, 0.5)


def ops_with(jobs, n_carriers, service_s, blocks=("block_0",)):
    ids = [f"S{k + 1:02d}" for k in range(n_carriers)]
    ops = TerminalOps(jobs, [CraneSpec("crane_0", 35.0, 15.0)], [BlockSpec(b, HANDOVER_S) for b in blocks], "single",
                      ids, policy=FirstIdle(), travel=TRAVEL, yard_service_s=service_s)
    tasks = ops.dispatch(0.0, ids, lambda c, p: 100.0)
    return ops, tasks


@pytest.mark.parametrize("k_agvs", [1, 2, 3, 5])
@pytest.mark.parametrize("service", [30.0, 80.0, 137.5])
def test_kth_agv_in_the_queue_waits_k_minus_1_services(k_agvs, service):
    """Deterministic service S, k carriers docked at one block at t0 in order: the k-th one's
    handover starts at t0 + (k-1) S and its box is done h later; the crane free at t0 + k S."""
    jobs = [Job(f"J{k}", "load", 40, "crane_0", "block_0") for k in range(k_agvs)]
    ops, tasks = ops_with(jobs, k_agvs, {j.job_id: service for j in jobs})
    assert len(tasks) == k_agvs
    t0 = 12.3
    for task in tasks:
        ops.carrier_docked(t0, task.task_id, "block_0")
    for k, task in enumerate(tasks):
        start = t0 + k * service
        ops.step(start - 0.05)
        assert ops.task_status(task.task_id) == ("handover" if k == 0 else "waiting")
        ops.step(start)
        assert ops.task_status(task.task_id) == "handover"
        assert ops.jobs[task.job_ids[0]].pickup_done_s == pytest.approx(start + HANDOVER_S)
        assert not ops.leg_done(start + HANDOVER_S - 0.05, task.task_id)
        assert ops.leg_done(start + HANDOVER_S, task.task_id)
    assert ops.yard["block_0"].free_s == pytest.approx(t0 + k_agvs * service)
    # the carrier states: waiting the (k-1) S, then the handover
    cf = ops.carrier_frame(t0 + k_agvs * service + 100.0)
    waited = cf[cf.state == "waiting"].groupby("carrier_id").apply(lambda g: (g.end_s - g.start_s).sum())
    for k, task in enumerate(tasks):
        assert waited.get(task.carrier_ids[0], 0.0) == pytest.approx(k * service)


def test_two_boxes_on_one_carrier_wait_for_the_crane_between_them():
    """A 15 m AGV with two 20 ft boxes for one block: the second handover begins when the crane
    is back from the first (its service), not at once."""
    jobs = [Job("J1", "discharge", 20, "crane_0", "block_0"), Job("J2", "discharge", 20, "crane_0", "block_0")]
    s1, s2 = 50.0, 70.0
    ops, tasks = ops_with(jobs, 1, {"J1": s1, "J2": s2})
    (task,) = tasks
    assert task.job_ids == ("J1", "J2")
    ts = ops.tasks[task.task_id]
    ts.leg_k = 1  # the crane leg done: both boxes on board, the block leg now
    ts.status = "driving"
    ops.carrier_docked(100.0, task.task_id, "block_0")
    assert ops.jobs["J1"].dropoff_done_s == pytest.approx(100.0 + HANDOVER_S)
    assert ops.jobs["J2"].dropoff_done_s == pytest.approx(100.0 + s1 + HANDOVER_S)
    assert ops.yard["block_0"].free_s == pytest.approx(100.0 + s1 + s2)
    # between the two handovers the carrier waits for the crane (waits.csv: crane_busy)
    for t, status in ((105.0, "handover"), (100.0 + HANDOVER_S + 1.0, "waiting"), (100.0 + s1 + 1.0, "handover")):
        assert ops.task_status(task.task_id, t) == status


def test_without_a_yard_crane_blocks_serve_everyone_at_once():
    jobs = [Job(f"J{k}", "load", 40, "crane_0", "block_0") for k in range(3)]
    ops, tasks = ops_with(jobs, 3, None)
    for task in tasks:
        ops.carrier_docked(5.0, task.task_id, "block_0")
    assert all(ops.jobs[t.job_ids[0]].pickup_done_s == pytest.approx(5.0 + HANDOVER_S) for t in tasks)


def test_blocks_queue_apart():
    """Two blocks, each its own crane: a carrier at block_1 does not wait for block_0's."""
    jobs = [Job("J0", "load", 40, "crane_0", "block_0"), Job("J1", "load", 40, "crane_0", "block_1")]
    ops, (a, b) = ops_with(jobs, 2, {"J0": 90.0, "J1": 90.0}, blocks=("block_0", "block_1"))
    ops.carrier_docked(0.0, a.task_id, "block_0")
    ops.carrier_docked(0.0, b.task_id, "block_1")
    assert ops.task_status(a.task_id) == ops.task_status(b.task_id) == "handover"


@pytest.mark.parametrize("mean_s, cv", [(80.0, 0.43), (45.0, 1.0), (120.0, 0.2)])
def test_sampled_service_times_have_their_mean_and_cv(mean_s, cv):
    n = 40000
    s = YardCraneSettings(mean_s=mean_s, cv=cv).draw_s(n, streams.rng(7, streams.YARD_CRANE))
    se = mean_s * cv / math.sqrt(n)  # standard error of the mean
    assert abs(s.mean() - mean_s) < 4.0 * se
    assert s.std() / s.mean() == pytest.approx(cv, rel=0.03)
    assert (s > 0).all()


def test_deterministic_and_off():
    jobs = [Job(f"J{k}", "load", 40, "crane_0", "block_0") for k in range(4)]
    d = yard_service_s(jobs, YardCraneSettings(distribution="deterministic", mean_s=61.0), seed=1)
    assert d == {j.job_id: 61.0 for j in jobs}
    assert yard_service_s(jobs, YardCraneSettings(enabled=False), seed=1) is None
    # the same jobs and seed: the same draws (both fleets get the same crane)
    assert yard_service_s(jobs, YardCraneSettings(), 3) == yard_service_s(jobs, YardCraneSettings(), 3)
    assert yard_service_s(jobs, YardCraneSettings(), 3) != yard_service_s(jobs, YardCraneSettings(), 4)


def scenario_with(tmp_path, section: str):
    """The loop fixture scenario with `section` appended, its network given as an absolute path."""
    text = (FIXTURE_SCENARIOS_DIR / "loop_ops.toml").read_text()
    net = (FIXTURE_SCENARIOS_DIR / "../networks/loop").resolve()
    dst = tmp_path / "s.toml"
    dst.write_text(text.replace('network = "../networks/loop"', f'network = "{net}"') + "\n" + section + "\n")
    return dst


def test_the_scenario_section(tmp_path):
    cfg, _net, _id = load_terminal_scenario(FIXTURE_SCENARIOS_DIR / "loop_ops.toml")
    assert cfg.workload.yard_crane == YardCraneSettings()  # on by default
    path = scenario_with(tmp_path, '[yard_crane]\ndistribution = "deterministic"\nmean_s = 42.0')
    cfg, _net, _id = load_terminal_scenario(path)
    assert cfg.workload.yard_crane == YardCraneSettings(True, "deterministic", 42.0, YardCraneSettings().cv)
    for bad, key in (("cv = -0.1", "cv"), ("mean_s = 0", "mean_s"), ('distribution = "uniform"', "distribution"),
                     ("service_s = 3", "service_s")):
        with pytest.raises(PortsimInputError, match=f"yard_crane.*{key}"):
            load_terminal_scenario(scenario_with(tmp_path, f"[yard_crane]\n{bad}"))
