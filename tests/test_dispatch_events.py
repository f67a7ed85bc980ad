"""Dispatch rounds on events (`TerminalOps.round_needed`, the director's round key): a round
skipped because nothing happened and nothing came due would have started nothing.

A pure harness drives `TerminalOps` without SUMO: carriers stand at stations, a task's carriers
reach each leg's point after the route's time at a fixed speed, dock, wait for the handover and
move on; ETAs are revised every step. The same generated terminal runs twice, with a round every
step and with rounds only on events: both must start the same tasks at the same times with the
same carriers. For `NearestFirst` (by route length from where the carriers stand) that is exact by
construction; `Assignment`'s costs may drift with the leads and the soon-free times between
events (`round_needed` does not re-check its choice): on these generated terminals they did not,
in terminal_a's default hour some tasks start a few steps apart (docs/performance.md).
"""
from __future__ import annotations

import math
import random

import pytest

from portsim.terminal.dispatch import Assignment, NearestFirst, TravelTime
from portsim.terminal.ops import TerminalOps
from portsim.terminal.workload import BlockSpec, CraneSpec, Job

STEP_S = 0.5
TRAVEL = TravelTime(6.0, 1.0, 0.5)


def _terminal(seed: int):
    rng = random.Random(seed)
    cranes = [CraneSpec(f"crane_{k}", rng.choice([30.0, 36.0, 40.0]), 15.0) for k in range(rng.randint(1, 3))]
    blocks = [BlockSpec(f"block_{k}", 10.0) for k in range(rng.randint(1, 3))]
    stations = [c.point_id for c in cranes] + [b.point_id for b in blocks]
    xy = {s: (rng.uniform(0, 600), rng.uniform(0, 300)) for s in stations}
    dist = {(a, b): 0.0 if a == b else math.dist(xy[a], xy[b]) * rng.uniform(1.1, 1.6) for a in stations for b in stations}
    jobs = [Job(f"J{k:03d}", rng.choice(["discharge", "load"]), rng.choice([20, 20, 40]), rng.choice(cranes).point_id,
                rng.choice(blocks).point_id) for k in range(40)]
    carriers = [f"A{k:02d}" for k in range(rng.randint(3, 9))]
    start = {c: rng.choice(stations) for c in carriers}
    slack_s = rng.choice([20.0, 60.0, 150.0])
    horizon_s = rng.choice([60.0, 150.0, 400.0])
    return cranes, blocks, dist, jobs, carriers, start, slack_s, horizon_s


def _run(seed: int, policy, events: bool, duration_s: float = 1800.0):
    """(tasks started as (t, carriers, jobs), rounds run) of the harness."""
    cranes, blocks, dist, jobs, carriers, start, slack_s, horizon_s = _terminal(seed)
    ops = TerminalOps(jobs, cranes, blocks, "dual", carriers, policy=policy, travel=TRAVEL, slack_s=slack_s,
                      horizon_s=horizon_s, point_distance_fn=lambda a, b: dist[(a, b)])
    at = dict(start)  # where each idle carrier stands
    arrive: dict[str, float] = {}  # task -> when its carriers dock at the current leg's point
    started, rounds, key_last = [], 0, None

    def where(c: str) -> str:  # an idle carrier's station, a busy one's last leg's
        tid = ops.carrier_task(c)
        return at[c] if tid is None else ops.task(tid).legs[-1].point_id
    for n in range(int(duration_s / STEP_S)):
        t = n * STEP_S
        ops.step(t)
        for tid in list(arrive):
            leg = ops.current_leg(tid)
            if arrive[tid] <= t + 1e-9 and ops.tasks[tid].status == "driving":
                ops.carrier_docked(t, tid, leg.point_id)
            elif ops.tasks[tid].status == "driving":
                ops.revise_eta(t, tid, arrive[tid] - t)
            if ops.leg_done(t, tid):
                nxt = ops.current_leg(tid)
                if nxt is None:
                    ops.task_done(t, tid)
                    for c in ops.task(tid).carrier_ids:
                        at[c] = leg.point_id
                    del arrive[tid]
                else:
                    arrive[tid] = t + TRAVEL(dist[(leg.point_id, nxt.point_id)])
        idle = [c for c in carriers if ops.carrier_task(c) is None]
        if not idle or not ops.has_pending():
            continue
        key = (tuple(idle), tuple(at[c] for c in idle), ops.epoch)
        if events and key == key_last and not ops.round_needed(t, idle):
            continue
        rounds += 1
        soon = None
        if ops.policy.uses_soon_free:  # carriers on their last leg, from where they will be free
            soon = {c: ops.free_in_s(t, c, max(0.0, arrive[tid] - t)) for tid in arrive
                    for c in ops.task(tid).carrier_ids}
        tasks = ops.dispatch(t, idle, lambda c, p: dist[(where(c), p)], soon_free=soon)
        key_last = None if tasks else key[:2] + (ops.epoch,)
        for task in tasks:
            started.append((t, task.carrier_ids, task.job_ids))
            first = task.legs[0].point_id
            arrive[task.task_id] = t + max(TRAVEL(dist[(at[c], first)]) for c in task.carrier_ids)  # idle ones only
    return started, rounds


@pytest.mark.parametrize("policy", ["nearest", "assignment"])
@pytest.mark.parametrize("seed", range(8))
def test_rounds_on_events_start_the_same_tasks_as_a_round_every_step(seed, policy):
    make = (lambda: NearestFirst()) if policy == "nearest" else (lambda: Assignment(TRAVEL))
    every, n_every = _run(seed, make(), events=False)
    evented, n_events = _run(seed, make(), events=True)
    assert len(every) >= 10  # the harness does work (measured: 12-40 tasks)
    assert evented == every
    assert n_events < 0.08 * n_every  # measured: 2-7% of the steps with idle carriers and work
