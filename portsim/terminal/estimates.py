"""The dispatcher's estimates (pure, no SUMO): travel times, the fleet's traffic factor, when a
quay crane will be ready, how long a load takes from its block to its crane, when a busy
carrier will be free, and the ETAs the loop revises. A mixin of `TerminalOps` (the model is in
`portsim.terminal.ops`' docstring): the estimates read its jobs, tasks, cranes, blocks and yard
cranes and write only the jobs' `crane_eta_s` and their own caches.

Attributes read from the ops: `jobs` (job id -> record with `crane_eta_s`), `tasks`, `cranes`
(`QuayCrane`), `blocks` (`BlockSpec`), `yard` (`YardCrane`), `yard_service_s`,
`_carrier_task`, `travel` (`TravelTime` or None), `point_distance_fn`, `point_time_fn`,
`current_leg`.
"""
from __future__ import annotations

import math

from portsim.terminal.cranes import QuayCrane
from portsim.terminal.workload import Job

TRAFFIC_WINDOW = 20  # empty runs the traffic factor is taken over (about 10 minutes of a fleet's work)
TRAFFIC_MIN_RUNS = 5  # fewer: factor 1


class OpsEstimates:
    """The estimates of `TerminalOps` (see the module docstring)."""

    def _init_estimates(self) -> None:
        self._runs_s: list[tuple[float, float]] = []  # (ETA, actual) [s] of the last empty runs
        self._traffic_factor = 1.0  # `traffic_factor` of `_runs_s`, kept: it changes only when a run ends
        self._to_crane: dict[tuple, tuple[float, float]] = {}  # `_blocks_to_crane_s` parts per (stops, crane)

    def _empty_run_ended(self, eta_s: float, actual_s: float) -> None:
        """An empty run took `actual_s` [s] against its ETA `eta_s` (before the factor): the
        traffic factor over the last `TRAFFIC_WINDOW` runs."""
        self._runs_s.append((eta_s, actual_s))
        del self._runs_s[:-TRAFFIC_WINDOW]
        if len(self._runs_s) >= TRAFFIC_MIN_RUNS:
            self._traffic_factor = sum(a for _, a in self._runs_s) / sum(e for e, _ in self._runs_s)

    def _ready_estimate_s(self, c: QuayCrane, t: float, n_ahead: int) -> float:
        """When the crane will be ready for the move behind the first `n_ahead` of its queue [s]:
        from its next ready time (not before now: a waiting crane is ready at the earliest now),
        each move ahead starts when both the crane and its carrier are there (docked, or its
        dispatch ETA at the crane, not before now; a move without a carrier yet: now) and the
        next is ready a cycle later."""
        ready = c.current_end_s + c.rest_s if c.current is not None else max(c.ready_s, t)
        if not n_ahead:
            return ready
        jobs, docked, cycle_s = self.jobs, c.docked, c.spec.cycle_s
        for jid in c.queue[:n_ahead]:  # max() spelled out (the round's hot loop), ties as max() breaks them
            arrive = docked.get(jid)
            if arrive is None:
                eta = jobs[jid].crane_eta_s
                arrive = t if eta != eta or t > eta else eta  # no ETA (nan): now
            ready = (arrive if arrive > ready else ready) + cycle_s
        return ready

    def _pd(self, a: str, b: str) -> float:
        return 0.0 if a == b else float(self.point_distance_fn(a, b))

    def travel_s(self, d_m: float) -> float:
        """[s] for an empty or loaded run of `d_m` metres (the fleet's `TravelTime`; 0 without)."""
        return 0.0 if self.travel is None else float(self.travel(d_m))

    @property
    def traffic_factor(self) -> float:
        """How much longer than their ETAs the fleet's last empty runs took: sum of actual over
        sum of estimated times of the last `TRAFFIC_WINDOW` (1 before `TRAFFIC_MIN_RUNS`). The
        ETAs leave out traffic (queues, yielding at junctions); the dispatcher scales them by it."""
        return self._traffic_factor  # kept by `_empty_run_ended`

    def revise_eta(self, t: float, task_id: str, arrive_in_s: float) -> None:
        """The loop's estimate now: the task's carriers, driving, dock at its current leg's point
        in `arrive_in_s` [s] (without traffic, like the dispatch ETAs: times `traffic_factor`).
        Before the crane's leg, its jobs' ETA at the crane follows (a load still on its way to a
        block: plus the block handovers and loaded runs left, `_blocks_to_crane_s`), and with it
        the crane's ready estimate for the moves behind (`_ready_estimate_s`): a carrier late
        for one move delays the next moves' dispatch instead of having them wait at the crane."""
        ts = self.tasks[task_id]
        if ts.status != "driving" or not math.isfinite(arrive_in_s):
            return
        leg = self.current_leg(task_id)
        if leg is None:
            return
        crane_id = self.jobs[ts.task.job_ids[0]].job.crane_id  # a task's jobs share one crane
        legs = ts.task.legs
        k = ts.leg_k
        arrive_in_s *= self.traffic_factor
        if leg.point_id == crane_id:
            eta_s = t + arrive_in_s
        elif legs[-1].point_id == crane_id:  # a load: block legs still ahead of the crane
            eta_s = t + arrive_in_s + self._blocks_to_crane_s([(lg.point_id, len(lg.job_ids)) for lg in legs[k:-1]], crane_id)
        else:
            return  # a discharge past its crane
        for j in ts.task.job_ids:
            self.jobs[j].crane_eta_s = eta_s

    def _pickup_to_crane_s(self, jobs: list[Job]) -> float:
        """[s] from docking at a task's first pick-up to docking at its crane: 0 for a discharge
        (the crane is the pick-up); for a load the block handovers and the loaded runs between."""
        if jobs[0].kind == "discharge":
            return 0.0
        boxes: dict[str, int] = {}  # block -> containers handed over there, in job order
        for j in jobs:
            boxes[j.block_id] = boxes.get(j.block_id, 0) + 1
        return self._blocks_to_crane_s(list(boxes.items()), jobs[0].crane_id)

    def _blocks_to_crane_s(self, stops: list[tuple[str, int]], crane_id: str) -> float:
        """[s] from docking at the first of `stops` (block, containers handed over there; in the
        order driven) to docking at the crane: the block handovers and the loaded runs between
        (`point_time_s`, times `traffic_factor`)."""
        key = (tuple(stops), crane_id, self.point_time_fn, self.point_distance_fn)
        parts = self._to_crane.get(key)
        if parts is None:  # the handovers and the runs do not change: kept per stops (revised every step)
            route = [b for b, _n in stops] + [crane_id]
            parts = self._to_crane[key] = (sum(self.blocks[b].handover_s * n for b, n in stops),
                                           sum(self.point_time_s(a, b) for a, b in zip(route[:-1], route[1:])))
        return parts[0] + self.traffic_factor * parts[1]

    def point_time_s(self, a: str, b: str) -> float:
        """[s] of the run from point a to point b: the loop's `point_time_fn` when it gives one,
        else `travel_s` of `point_distance_fn`'s route (0 without either)."""
        if a == b:
            return 0.0
        if self.point_time_fn is not None:
            return float(self.point_time_fn(a, b))
        return self.travel_s(self._pd(a, b)) if self.point_distance_fn is not None else 0.0

    def free_in_s(self, t: float, carrier_id: str, arrive_in_s: float = 0.0) -> float:
        """[s] until the carrier's task is over when it is on its last leg (a drop-off), given
        that it docks there in `arrive_in_s` (0 when docked); inf when it has more legs or no
        task. Blocks: the handover; cranes: the crane's estimated ready time for it, handling."""
        tid = self._carrier_task.get(carrier_id)
        if tid is None:
            return math.inf
        ts = self.tasks[tid]
        if ts.leg_k != len(ts.task.legs) - 1:
            return math.inf
        leg = ts.task.legs[ts.leg_k]
        arrive_in_s *= self.traffic_factor
        if leg.point_id in self.blocks:
            if ts.status == "handover":
                return max(0.0, ts.handover_end_s - t)
            # with a yard crane: not before it is free of the carriers served or docked before it
            free_in = 0.0 if self.yard_service_s is None else self.yard[leg.point_id].free_s - t
            return max(arrive_in_s, free_in) + self.blocks[leg.point_id].handover_s * len(leg.job_ids)
        c = self.cranes[leg.point_id]
        ends = [self.jobs[j].crane_done_s for j in leg.job_ids]
        if c.current in leg.job_ids:
            return max(0.0, c.current_end_s - t)
        if all(not math.isnan(e) for e in ends):
            return 0.0
        ahead = min(c.queue.index(j) for j in leg.job_ids if j in c.queue)
        return max(self._ready_estimate_s(c, t, ahead) - t, arrive_in_s) + c.spec.handling_s * len(leg.job_ids)
