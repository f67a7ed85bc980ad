"""Terminal operations: jobs, tasks, carriers and dispatch rounds (pure, no SUMO).
The cranes' own rules (a quay crane's queue and sequence, a block's stacking crane) are in
`portsim.terminal.cranes`; the dispatch policies and the task types in `portsim.terminal.dispatch`;
the estimates the rounds use (travel, traffic factor, crane ready times, ETAs, when a carrier is
free) in `portsim.terminal.estimates`.

Fleet-agnostic and event-driven: the fleet loop (`portsim.cosim.loop`, both fleets) calls it at
its own rate through the director and reports what its vehicles do. The loop owns vehicles and
physics; `TerminalOps` owns jobs, crane timers, who carries what and every time stamp.

Per loop step, in this order::

    ops.step(t)                                   # crane timers
    ops.carrier_state(t, cid, "docking")          # optional: a carrier begins its final approach
    ops.carrier_docked(t, task_id, point_id)      # a task's carrier(s) stand at the leg's point
    if ops.leg_done(t, task_id):                  # handover finished: the carrier may leave
        leg = ops.current_leg(task_id)            # next leg, or None: then
        ops.task_done(t, task_id)                 #   the task is over, its carriers are free
    for task in ops.dispatch(t, idle_ids, distance_fn): ...   # drive task.carrier_ids to task.legs[0]

A loop may skip the dispatch round of a step when nothing happened since the last one that
started nothing: the same idle carriers where they were, the same `epoch` (it counts the ops'
events: task, carrier and crane states) and `round_needed(t, idle_ids)` False (the round's batch
unchanged and none of its moves that waited for the slack rule due yet, with the ETAs revised
since). `OpsDirector` does (rounds on events, `tests/test_dispatch_events.py`).

Model
-----
* **Crane.** Each crane works its own queue (the job list filtered by crane, in list order).
  Its cycle is `3600 / gross_rate_moves_per_h` from one handover start to the next, handover
  (`handling_s`) included, so a crane that never waits does exactly its gross rate. Move m is
  *ready* `cycle - handling_s` after move m-1's handover ended (move 0 at `start_s`); a
  discharge move then waits for the carrier assigned to that box to be docked at the crane's
  point, a load move for the carrier bringing that container. Handover starts at
  max(ready, docked) and takes `handling_s`. Crane **waiting** time: ready, no carrier docked;
  **busy**: handover start to next ready (the cycle); **idle**: the rest (its queue is done).
* **Sequence.** Strictly in queue order, with two exceptions that keep a one-lane apron from
  deadlocking when carriers arrive out of order (the carrier of a later move standing on the
  point blocks the one behind it): (1) *category stowage*: a docked carrier whose job has the
  same kind and size as the crane's next move is served in its place at once (counted as
  `resequenced`; the two jobs swap queue positions, jobs keep their carriers and blocks);
  (2) if only carriers of other categories are docked, the earliest of them in queue order is
  served after the crane has waited `resequence_after_s` with it docked (`out_of_sequence`).
  With in-order arrivals neither happens.
* **Block.** With a yard crane (`yard_service_s`: each job's service time, scenario
  `[yard_crane]`, on by default) each block's stacking crane serves one container at a time, in
  docking order: a docked carrier waits (status waiting) until the crane is free, then its
  handover takes `handover_s` per container; the crane is free again the container's service
  time after its handover began (two boxes on one carrier: the second once the crane is back).
  Without one, handover takes `handover_s` per container as soon as the carrier is docked and
  blocks serve any number of carriers at once.
* **Dispatch.** Candidates are the next undispatched job of each crane, taken in order of the
  crane's estimated ready time for that job (`_ready_estimate_s`, ties by crane order): earliest first, so cranes get carriers round-robin
  by urgency. Strict priority: if the first candidate needs more idle carriers than there are,
  dispatch stops for this step (a 40 ft job is not starved by 20 ft jobs).
  - dual fleet (small AGVs): 20 ft -> one carrier; 40/45 ft -> two, chosen by the policy; the
    one nearer to the pick-up point is the **leader** (it reaches the pick-up first; the other
    forms up behind it during the empty run).
  - single fleet (15 m AGVs): one carrier per task; a 20 ft job and the next job of the same
    crane's queue ride together when that one is also 20 ft and of the same kind (two pick-ups at
    blocks then one crane drop-off for loads; one crane pick-up then the block drop-offs for
    discharges; one leg when both use the same block; two block legs are ordered by the shorter
    route when `point_distance_fn` is given, else in job order).
  - policy (`DispatchPolicy`, scenario `[dispatch] policy`): the round's tasks (in urgency
    order, as many as the free carriers cover) get their carriers from `NearestFirst` (default:
    task by task, the smallest `distance_fn(carrier, point)` to the pick-up, ties by the order
    of the idle list), `Assignment` (all at once, least empty drive plus crane wait, scipy's
    linear_sum_assignment) or `FirstIdle` (the idle list's order; tests). Given the loop's
    `unit_fn`, both choose a new pair by when it would reach the pick-up as a pair (its
    formation included, `_soonest_pair`), not by its two members' distances apart.
  - horizon (`horizon_s`, scenario `[dispatch] horizon_s`): a move is a candidate only once its
    crane's estimated ready time is at most that far ahead.
  - slack (`slack_s`, scenario `[dispatch] slack_s`): a candidate is dispatched only once its
    carriers' estimated arrival at the pick-up (`travel`, or the loop's `unit_fn`: a new pair's
    formation included; times `traffic_factor`, the fleet's last empty runs against their
    ETAs) is at most `slack_s` before they are needed there (a load: the crane's
    ready time less the block handover and the loaded run, `_pickup_to_crane_s`); until then it
    waits, and so do its crane's later moves. Carriers sent earlier would stand at (or queue
    for) the crane's spots, and a move dispatched long before its crane is ready would not be
    finished by a run's end. The crane's ready estimate (`_ready_estimate_s`) runs its queue
    forward from its next ready time (not before now): each move ahead starts when its carrier
    is there (docked, or its dispatch ETA) and the next is ready a cycle later, so a late carrier
    delays the moves behind it.
  - soon-free carriers: a policy that uses them (`Assignment`) is also offered the carriers on
    their task's last leg with the seconds until they are free (`free_in_s`); a task given one
    waits for it, and the carriers it was given are promised to it: later rounds give it the
    same carriers, not priced again, until they are free and it starts (or they are neither
    free nor finishing, their ETA is past the move's lead, or the move left the round's batch).
    A pair finishing its task that stays coupled is one unit: offered to pair moves only, as a
    kept pair. Without the promise a move could wait round after round for one finishing
    carrier after another, each taken elsewhere (a kept pair's pair task, the buffer) the moment
    it was free (issue 22: a load waited 245 s so, with 48 carriers idle, and made its crane late).
  - kept pairs: a pair still coupled from its last 40/45 ft job (`coupled` in `dispatch`) takes
    the round's next pair task before single carriers are paired for it.
  - **reassignment** (`reassign`): a task whose carriers have no box on board (a carrier out of
    service by a fault, `portsim.cosim.faults`) goes to other idle carriers chosen by the same
    policy; it keeps its id, legs, jobs and the spots it holds; the old carriers become idle.
* **Carrier states** (carrier_frame): idle (no task), empty / loaded (driving with a task,
  without / with a container), docking (final approach, reported by the loop), waiting (docked,
  handover not started), handover (being served). The ops sets all but docking itself:
  dispatch -> empty, carrier_docked -> waiting (handover when served at once), leg_done ->
  loaded / empty, task_done -> idle. The loop may override any state with `carrier_state`.
* **Queues** (queue_frame): per handover point, the number of tasks (a pair counts once) whose
  current leg is that point and that are docking or docked-and-waiting (not yet served).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import pandas as pd

from portsim.core.vehicle import DEFAULT_TYPES, VehicleType
from portsim.terminal.cranes import EPS_S, QuayCrane, YardCrane
from portsim.terminal.estimates import OpsEstimates
from portsim.terminal.dispatch import (DispatchPolicy, DistanceFn, Leg, NearestFirst, PointDistanceFn, Request, Task,
                                      TravelTime, UnitFn)
from portsim.terminal.workload import BlockSpec, CraneSpec, Job

FLEETS = ("dual", "single")
CARRIER_STATES = ("idle", "empty", "loaded", "docking", "waiting", "handover")
JOB_COLUMNS = ["job_id", "kind", "size_ft", "teu", "crane_id", "block_id", "fleet", "task_id", "carrier_ids",
               "assigned_s", "pickup_docked_s", "pickup_done_s", "dropoff_docked_s", "dropoff_done_s",
               "crane_seq", "crane_ready_s", "crane_start_s", "crane_done_s", "pickup_eta_s"]
CRANE_COLUMNS = ["crane_id", "moves", "teu", "work_start_s", "work_end_s", "busy_s", "wait_s", "idle_s",
                 "resequenced", "out_of_sequence", "moves_left"]
CARRIER_COLUMNS = ["carrier_id", "state", "start_s", "end_s"]
TASK_COLUMNS = ["task_id", "carrier_ids", "leader_id", "job_ids", "n_legs", "assigned_s", "done_s"]
QUEUE_COLUMNS = ["time_s", "point_id", "queue"]

@dataclass
class _JobRec:
    job: Job
    task_id: str = ""
    carrier_ids: tuple[str, ...] = ()
    assigned_s: float = math.nan
    pickup_docked_s: float = math.nan
    pickup_done_s: float = math.nan
    dropoff_docked_s: float = math.nan
    dropoff_done_s: float = math.nan
    crane_seq: int = -1  # 0-based order in which the crane handled it
    crane_ready_s: float = math.nan
    crane_start_s: float = math.nan
    crane_done_s: float = math.nan
    pickup_eta_s: float = math.nan  # the dispatcher's estimate of pickup_docked_s
    crane_eta_s: float = math.nan  # and of the carrier's docking at the crane (the pick-up, or a load's drop-off)


@dataclass
class _TaskState:
    task: Task
    assigned_s: float
    leg_k: int = 0
    status: str = "driving"  # driving | approach | waiting | handover | done
    docked_s: float = math.nan
    handover_end_s: float = math.nan  # block legs
    handover_windows: tuple[tuple[float, float], ...] = ()  # block legs: (start, end) [s] of each box's handover
    done_s: float = math.nan
    raw_eta_s: float = math.nan  # [s] the loop's ETA for the empty run, before `traffic_factor`


class TerminalOps(OpsEstimates):
    """Jobs, cranes, blocks and dispatch for one fleet. See the module docstring for the model.

    fleet: "dual" (small AGVs: lone for 20 ft, pairs for 40/45 ft) or "single" (15 m AGVs).
    carrier_ids: every carrier of the fleet (vehicle ids; all idle at `start_s`).
    """

    def __init__(self, jobs: Sequence[Job], cranes: Sequence[CraneSpec], blocks: Sequence[BlockSpec], fleet: str,
                 carrier_ids: Sequence[str], policy: DispatchPolicy | None = None, start_s: float = 0.0,
                 point_distance_fn: PointDistanceFn | None = None, resequence_after_s: float = 60.0,
                 max_in_flight_per_crane: int | None = None, horizon_s: float = math.inf,
                 travel: TravelTime | None = None, slack_s: float = math.inf, keep_slack_s: float | None = None,
                 vehicle: VehicleType | None = None, yard_service_s: Mapping[str, float] | None = None):
        if fleet not in FLEETS:
            raise ValueError(f"fleet must be one of {FLEETS}, got {fleet!r}")
        if not carrier_ids:
            raise ValueError("a fleet needs at least one carrier")
        if len(set(carrier_ids)) != len(carrier_ids):
            raise ValueError("duplicate carrier ids")
        self.fleet = fleet  # a label of the outputs; the rules read the vehicle type
        self.vehicle = DEFAULT_TYPES[fleet] if vehicle is None else vehicle  # what one carrier takes
        self.policy = policy or NearestFirst()
        self.start_s = float(start_s)
        self.point_distance_fn = point_distance_fn
        self.point_time_fn: PointDistanceFn | None = None  # (from point, to point) -> [s], set by a loop that knows better
        self.resequence_after_s = float(resequence_after_s)
        self.max_in_flight_per_crane = max_in_flight_per_crane
        self.horizon_s = float(horizon_s)  # [s] dispatch a move only this long before its crane is ready
        if math.isfinite(slack_s) and travel is None:
            raise ValueError("a finite slack_s needs the fleet's travel times (travel=)")
        self.travel = travel  # the fleet's ETAs (the slack rule, loads' time from block to crane)
        self.slack_s = float(slack_s)  # [s] a task's carriers are sent at most this early for it
        self.keep_slack_s = self.slack_s if keep_slack_s is None else float(keep_slack_s)  # [s] a kept pair's
        self.carrier_ids = tuple(carrier_ids)
        self.cranes: dict[str, QuayCrane] = {}
        for k, spec in enumerate(cranes):
            mine = [j.job_id for j in jobs if j.crane_id == spec.point_id]
            self.cranes[spec.point_id] = QuayCrane(spec, k, mine, list(mine), ready_s=self.start_s)
        self.blocks = {b.point_id: b for b in blocks}
        # the yard crane of each block: each job's service time [s] (None: no yard crane, a block
        # serves any number of carriers at once), when it is free, who is docked waiting for it
        self.yard_service_s = None if yard_service_s is None else dict(yard_service_s)
        self.yard = {b.point_id: YardCrane(b, self.yard_service_s, free_s=self.start_s) for b in blocks}
        self.jobs: dict[str, _JobRec] = {}
        for j in jobs:
            if j.job_id in self.jobs:
                raise ValueError(f"duplicate job id {j.job_id!r}")
            if j.crane_id not in self.cranes:
                raise ValueError(f"job {j.job_id}: unknown crane {j.crane_id!r}")
            if j.block_id not in self.blocks:
                raise ValueError(f"job {j.job_id}: unknown block {j.block_id!r}")
            if self.carriers_for(j) > len(carrier_ids):
                raise ValueError(f"job {j.job_id}: a {j.size_ft} ft job needs a pair, the fleet has one AGV")
            self.jobs[j.job_id] = _JobRec(j)
        self.tasks: dict[str, _TaskState] = {}
        self._carrier_task: dict[str, str] = {}
        self._carrier_load: dict[str, int] = {c: 0 for c in self.carrier_ids}
        self._carrier_boxes: dict[str, list[str]] = {c: [] for c in self.carrier_ids}  # jobs on board
        self._carrier_state: dict[str, tuple[str, float]] = {c: ("idle", self.start_s) for c in self.carrier_ids}
        self._carrier_rows: list[tuple[str, str, float, float]] = []
        self._queue_len: dict[str, int] = {}
        self._queue_rows: list[tuple[float, str, int]] = []
        self._n_pending = len(self.jobs)  # jobs without a task (`has_pending`)
        self._init_estimates()
        self._t_s = self.start_s
        self.epoch = 0  # counts the ops' events (states of tasks, carriers, cranes): a round's inputs changed
        self._stepped = (math.nan, -1)  # (t, epoch) after the last `step`
        self._memo: list[tuple[str, str, int, float | None]] | None = None  # the last round (`round_needed`)
        # a waiting move's first job id -> the carriers the policy gave it, one still on its task
        # (`dispatch`: kept for it until they are free, not priced again each round)
        self._promised: dict[str, tuple[str, ...]] = {}

    # ------------------------------------------------------------------ queries
    def task(self, task_id: str) -> Task:
        return self.tasks[task_id].task

    def current_leg(self, task_id: str) -> Leg | None:
        """The leg the task's carriers drive to / stand at; None when all legs are done."""
        ts = self.tasks[task_id]
        return ts.task.legs[ts.leg_k] if ts.leg_k < len(ts.task.legs) else None

    def carrier_payload_kg(self, carrier_id: str, mass_by_size_kg) -> float:
        """[kg] of the containers on the carrier now; a pair's carriers each bear half of theirs."""
        tid = self._carrier_task.get(carrier_id)
        share = 1.0 / len(self.tasks[tid].task.carrier_ids) if tid is not None else 1.0
        return share * sum(mass_by_size_kg[self.jobs[j].job.size_ft] for j in self._carrier_boxes[carrier_id])

    def on_duty(self, carrier_id: str) -> bool:
        """The carrier has a task (idle carriers are off duty, wherever they stand)."""
        return carrier_id in self._carrier_task

    def task_status(self, task_id: str, t: float | None = None) -> str:
        """driving | approach | waiting (docked, not served yet) | handover | done. With `t`: a
        block leg between two boxes' handovers (the yard crane away with the first) is waiting."""
        ts = self.tasks[task_id]
        if t is not None and ts.status == "handover" and len(ts.handover_windows) > 1:
            if not any(a < t <= b + EPS_S for a, b in ts.handover_windows):
                return "waiting"
        return ts.status

    def carrier_task(self, carrier_id: str) -> str | None:
        return self._carrier_task.get(carrier_id)

    def pending(self) -> tuple[str, ...]:
        """Job ids not yet assigned to a task, in job-list order."""
        return tuple(j for j, r in self.jobs.items() if not r.task_id)

    def has_pending(self) -> bool:
        """Any job not yet assigned to a task (`pending()` not empty), counted, not searched."""
        return self._n_pending > 0

    def all_done(self) -> bool:
        """Every job dropped off and every task reported done."""
        return all(not math.isnan(r.dropoff_done_s) for r in self.jobs.values()) and \
            all(ts.status == "done" for ts in self.tasks.values())

    # ------------------------------------------------------------------ carrier states
    def _set_carrier(self, t: float, cid: str, state: str) -> None:
        old, since = self._carrier_state[cid]
        if old == state:
            return
        self.epoch += 1
        if t > since:
            self._carrier_rows.append((cid, old, since, t))
        self._carrier_state[cid] = (state, max(t, since))

    def carrier_state(self, t: float, carrier_id: str, state: str) -> None:
        """The loop reports a state change (chiefly "docking": final approach to the leg's point)."""
        if state not in CARRIER_STATES:
            raise ValueError(f"carrier state must be one of {CARRIER_STATES}, got {state!r}")
        if carrier_id not in self._carrier_state:
            raise ValueError(f"unknown carrier {carrier_id!r}")
        tid = self._carrier_task.get(carrier_id)
        if state == "docking" and tid is not None and self.tasks[tid].status == "driving":
            self._set_status(self.tasks[tid], "approach", t)
        self._set_carrier(t, carrier_id, state)

    def _set_status(self, ts: _TaskState, status: str, t: float) -> None:
        self.epoch += 1
        leg = self.current_leg(ts.task.task_id)
        before = ts.status in ("approach", "waiting")
        ts.status = status
        after = status in ("approach", "waiting")
        if leg is not None and before != after:
            n = self._queue_len.get(leg.point_id, 0) + (1 if after else -1)
            self._queue_len[leg.point_id] = n
            self._queue_rows.append((t, leg.point_id, n))

    # ------------------------------------------------------------------ cranes
    def step(self, t: float) -> None:
        """Advance crane timers to time t [s] (non-decreasing; repeated calls are harmless)."""
        if t == self._stepped[0] and self.epoch == self._stepped[1]:
            return  # advanced to t already, and every change to a crane or a yard bumps `epoch`
        self._t_s = max(self._t_s, t)
        for crane in self.cranes.values():
            self._advance_crane(crane, t)
        for b, yard in self.yard.items():
            if yard.queue:
                self._advance_yard(b, t)
        self._stepped = (t, self.epoch)

    def _category(self, job_id: str) -> tuple[str, int]:
        j = self.jobs[job_id].job
        return j.kind, j.size_ft

    def _advance_crane(self, c: QuayCrane, t: float) -> None:
        """The crane's moves done and started by t (`QuayCrane.advance`), in the jobs and tasks."""
        for event in c.advance(t, self._category, self.resequence_after_s):
            rec = self.jobs[event[1]]
            if event[0] == "done":
                end_s = event[2]
                rec.crane_done_s = end_s
                if rec.job.kind == "discharge":
                    rec.pickup_done_s = end_s
                else:
                    rec.dropoff_done_s = end_s
                self.epoch += 1
                continue
            _, _jid, seq, ready_s, start = event
            rec.crane_seq, rec.crane_ready_s, rec.crane_start_s = seq, ready_s, start
            ts = self.tasks[rec.task_id]
            if ts.status != "handover":
                self._set_status(ts, "handover", start)
                for cid in ts.task.carrier_ids:
                    self._set_carrier(start, cid, "handover")

    # ------------------------------------------------------------------ loop events
    def carrier_docked(self, t: float, task_id: str, point_id: str) -> None:
        """The task's carrier(s) stand at `point_id`, the point of its current leg, ready for the
        handover (a pair: both halves docked). Blocks start the handover at once; a crane when
        its move is ready (now or later, see `step`)."""
        ts = self.tasks[task_id]
        leg = self.current_leg(task_id)
        if leg is None or leg.point_id != point_id:
            raise ValueError(f"task {task_id}: docked at {point_id!r}, its current leg is "
                             f"{None if leg is None else leg.point_id!r}")
        if ts.status not in ("driving", "approach"):
            raise ValueError(f"task {task_id}: docked twice at {point_id!r}")
        ts.docked_s = t
        if ts.leg_k == 0 and ts.raw_eta_s > 0.0:  # an empty run ends: its time against its ETA
            self._empty_run_ended(ts.raw_eta_s, t - ts.assigned_s)
        for jid in leg.job_ids:
            rec = self.jobs[jid]
            if leg.action == "pickup":
                rec.pickup_docked_s = t
            else:
                rec.dropoff_docked_s = t
        self._set_status(ts, "waiting", t)
        for cid in ts.task.carrier_ids:
            self._set_carrier(t, cid, "waiting")
        if point_id in self.cranes:
            crane = self.cranes[point_id]
            for jid in leg.job_ids:
                crane.docked[jid] = t
            self._advance_crane(crane, t)
        elif self.yard_service_s is None:
            self._block_handover(point_id, task_id, t)
        else:  # the block's crane serves in docking order
            self.yard[point_id].queue.append(task_id)
            self._advance_yard(point_id, t)

    def _advance_yard(self, block_id: str, t: float) -> None:
        """Start the handovers of the carriers docked at the block whose crane is free by t."""
        yard = self.yard[block_id]
        while (tid := yard.due(t)) is not None:
            self._block_handover(block_id, tid, max(yard.free_s, self.tasks[tid].docked_s))

    def _block_handover(self, block_id: str, task_id: str, start: float) -> None:
        """The task's leg at the block from `start` [s]: its boxes one after another, each
        `handover_s` for the carrier; with a yard crane the next box (and the next carrier) only
        once the crane is back from the last one (its service time, at least the handover)."""
        ts, leg = self.tasks[task_id], self.current_leg(task_id)
        ts.handover_windows = self.yard[block_id].serve(leg.job_ids, start)
        for jid, (_s, done) in zip(leg.job_ids, ts.handover_windows):
            if leg.action == "pickup":
                self.jobs[jid].pickup_done_s = done
            else:
                self.jobs[jid].dropoff_done_s = done
        ts.handover_end_s = ts.handover_windows[-1][1]
        self._set_status(ts, "handover", start)
        for cid in ts.task.carrier_ids:
            self._set_carrier(start, cid, "handover")

    def leg_done(self, t: float, task_id: str) -> bool:
        """True, once per leg, when the current leg's handover has finished by time t: the leg is
        then complete, `current_leg` moves to the next one and the carriers may leave."""
        self.step(t)
        ts = self.tasks[task_id]
        if ts.status != "handover":  # the common answer, before the leg is looked up
            return False
        leg = self.current_leg(task_id)
        if leg is None:
            return False
        if leg.point_id in self.cranes:
            ends = [self.jobs[j].crane_done_s for j in leg.job_ids]
            if any(math.isnan(e) for e in ends):
                return False
            end = max(ends)
        else:
            end = ts.handover_end_s
        if t + EPS_S < end:
            return False
        delta = len(leg.job_ids) if leg.action == "pickup" else -len(leg.job_ids)
        self.epoch += 1
        ts.leg_k += 1
        ts.status = "driving"
        for cid in ts.task.carrier_ids:
            self._carrier_load[cid] += delta
            if leg.action == "pickup":
                self._carrier_boxes[cid] += list(leg.job_ids)
            else:
                self._carrier_boxes[cid] = [j for j in self._carrier_boxes[cid] if j not in leg.job_ids]
            self._set_carrier(end, cid, "loaded" if self._carrier_load[cid] > 0 else "empty")
        return True

    def task_done(self, t: float, task_id: str) -> None:
        """All legs are done: the task ends and its carriers become idle."""
        ts = self.tasks[task_id]
        if ts.status == "done":
            raise ValueError(f"task {task_id}: reported done twice")
        if ts.leg_k < len(ts.task.legs):
            raise ValueError(f"task {task_id}: {len(ts.task.legs) - ts.leg_k} legs not done")
        ts.status, ts.done_s = "done", t
        for cid in ts.task.carrier_ids:
            self._carrier_task.pop(cid, None)
            self._set_carrier(t, cid, "idle")

    # ------------------------------------------------------------------ dispatch
    def _in_flight(self, c: QuayCrane) -> int:
        return sum(1 for j in c.queue if self.jobs[j].task_id)

    def _candidate(self, t: float, keys: dict[str, tuple[float, int] | None] | None = None
                   ) -> tuple[QuayCrane, float] | tuple[None, float]:
        """The crane whose next undispatched job is most urgent and that job's estimated ready
        time [s] (`_ready_estimate_s`). `keys`: the cranes' `_candidate_key`s already priced
        (`_round_batch` prices again only the crane it took); default: priced now."""
        if keys is None:
            keys = {c.spec.point_id: self._candidate_key(c, t) for c in self.cranes.values()}
        best_key, crane = None, None
        for crane_id, c in self.cranes.items():  # the least key (unique: the crane order breaks ties)
            k = keys[crane_id]
            if k is not None and (best_key is None or k < best_key):
                best_key, crane = k, c
        if crane is None:
            return None, math.nan
        return crane, best_key[0]

    def _candidate_key(self, c: QuayCrane, t: float) -> tuple[float, int] | None:
        """(ready estimate [s], crane order) of the crane's next undispatched job; None: none to dispatch."""
        if c.next_dispatch >= len(c.jobs):
            return None
        if self.max_in_flight_per_crane is not None and self._in_flight(c) >= self.max_in_flight_per_crane:
            return None
        jid = c.jobs[c.next_dispatch]
        try:
            n_ahead = c.queue.index(jid)
        except ValueError:  # not in the crane's queue
            n_ahead = 0
        return self._ready_estimate_s(c, t, n_ahead), c.order

    def next_pickups(self) -> list[str]:
        """The pick-up station of each crane's next undispatched job: where idle carriers will be
        wanted next (the buffer bay they wait in is chosen by it)."""
        return [self.jobs[c.jobs[c.next_dispatch]].job.pickup_point for c in self.cranes.values()
                if c.next_dispatch < len(c.jobs)]

    def carriers_for(self, job: Job) -> int:
        """AGVs a job takes: a pair for a 40/45 ft box where one AGV does not carry it, else one."""
        return 1 if job.size_ft == 20 or self.vehicle.carries_40ft else 2

    def _jobs_of_next_task(self, c: QuayCrane) -> list[Job]:
        first = self.jobs[c.jobs[c.next_dispatch]].job
        out = [first]
        if self.vehicle.twin_20ft and first.size_ft == 20 and c.next_dispatch + 1 < len(c.jobs):
            nxt = self.jobs[c.jobs[c.next_dispatch + 1]].job
            if nxt.size_ft == 20 and nxt.kind == first.kind:
                out.append(nxt)
        return out

    def _legs(self, jobs: list[Job], carrier: str, distance_fn: DistanceFn) -> tuple[Leg, ...]:
        crane = jobs[0].crane_id
        ids = tuple(j.job_id for j in jobs)
        if len(jobs) == 1:
            j = jobs[0]
            return (Leg(j.pickup_point, "pickup", ids), Leg(j.dropoff_point, "dropoff", ids))
        a, b = jobs
        if a.block_id == b.block_id:
            block_legs = [(a.block_id, ids)]
        else:
            first, second = (a, b), (b, a)
            if self.point_distance_fn is not None:
                if a.kind == "discharge":
                    cost = lambda p, q: self._pd(crane, p.block_id) + self._pd(p.block_id, q.block_id)
                else:
                    cost = lambda p, q: (float(distance_fn(carrier, p.block_id)) + self._pd(p.block_id, q.block_id)
                                         + self._pd(q.block_id, crane))
                if cost(*second) < cost(*first):
                    first = second
            block_legs = [(first[0].block_id, (first[0].job_id,)), (first[1].block_id, (first[1].job_id,))]
        if a.kind == "discharge":
            return (Leg(crane, "pickup", ids),) + tuple(Leg(p, "dropoff", js) for p, js in block_legs)
        return tuple(Leg(p, "pickup", js) for p, js in block_legs) + (Leg(crane, "dropoff", ids),)

    def _round_batch(self, t: float, budget: int) -> tuple[list[tuple[QuayCrane, list[Job]]], list[Request]]:
        """The round's tasks in urgency order, strict priority: stop at the first one `budget`
        free carriers cannot cover (a 40 ft job is not starved by 20 ft jobs). Each crane's
        `next_dispatch` is left past the batch's moves (`dispatch` takes back those that wait)."""
        batch: list[tuple[QuayCrane, list[Job]]] = []
        requests: list[Request] = []
        # `_candidate` each time, with only the crane just taken priced again (the others' keys stand)
        keys = {c.spec.point_id: self._candidate_key(c, t) for c in self.cranes.values()} if budget else {}
        while budget:
            crane, ready_s = self._candidate(t, keys)
            if crane is None or ready_s - t > self.horizon_s + EPS_S:
                break
            jobs = self._jobs_of_next_task(crane)
            n = self.carriers_for(jobs[0])
            if n > budget:
                break
            crane.next_dispatch += len(jobs)
            budget -= n
            batch.append((crane, jobs))
            requests.append(Request(jobs[0].pickup_point, n, ready_s - t - self._pickup_to_crane_s(jobs)))
            keys[crane.spec.point_id] = self._candidate_key(crane, t)
        return batch, requests

    def round_needed(self, t: float, idle_ids: Sequence[str]) -> bool:
        """Whether a dispatch round at t could start a task that the last round (`dispatch`)
        did not, with the same carriers idle and no ops event since (the caller checks those:
        `epoch`, its own idle carriers): True when the round's batch differs (a move entered the
        horizon, the urgency order changed) or a move that waited for the slack rule is now
        due (its lead down to its unit's ETA plus the slack, with the ETAs revised since).
        A move that waited behind its crane's earlier move, or for a carrier finishing its
        task, waits for an event. Not re-checked: which carriers the policy would choose now
        (its costs drift with the leads and the soon-free times between events)."""
        if self._memo is None:
            return True
        batch, requests = self._round_batch(t, sum(1 for c in idle_ids if c not in self._carrier_task))
        for crane, jobs in batch:
            crane.next_dispatch -= len(jobs)
        if len(batch) != len(self._memo):
            return True
        for (crane, jobs), r, (crane_id, job_id, n, due_at) in zip(batch, requests, self._memo):
            if (crane.spec.point_id, jobs[0].job_id, r.n) != (crane_id, job_id, n):
                return True
            if due_at is not None and r.lead_s <= due_at:
                return True
        return False

    def dispatch(self, t: float, idle_ids: Sequence[str], distance_fn: DistanceFn,
                 coupled: Mapping[str, str] | None = None, unit_fn: UnitFn | None = None,
                 soon_free: Mapping[str, float] | None = None,
                 finishing_pairs: Mapping[str, str] | None = None) -> list[Task]:
        """Assign jobs to idle carriers. `idle_ids`: carriers the loop can send now, in a
        deterministic order (carriers the ops knows to be busy are skipped). `coupled`: idle
        pairs still coupled from their last 40/45 ft job (leader -> follower, both in idle_ids):
        the round's pair tasks, in urgency order, take the coupled pair whose leader is nearest
        to the pick-up (ties: the mapping's order) before the policy pairs single carriers; a
        coupled pair not taken is two single carriers to the policy.

        Timing (`slack_s`): a task is started only when its carriers would reach the pick-up at
        most `slack_s` (a kept pair: `keep_slack_s`, it saves a formation) before they are
        needed there (`Request.lead_s`); else it waits, and so do its crane's later moves
        (cranes work in order). `unit_fn(carriers, point)` gives the
        loop's (carriers leader first, ETA [s]) of a unit made of the chosen carriers (a new
        pair forms before it drives); default: the nearer leads, ETA = the longer `travel_s`.
        `soon_free` (carrier -> seconds until it is free, see `free_in_s`; `distance_fn` then
        measures from its last leg's point) is offered to a policy that uses it: a task given a
        soon-free carrier waits for it, and keeps the carriers it was given (the promise, before
        kept pairs and the policy) while they are free or finishing and their ETA is within the
        move's lead. `finishing_pairs` (leader -> follower, both soon-free): pairs on their last
        leg that stay coupled after it; each is offered as a kept pair to the round's pair moves
        (if it can be there in time), never split for a lone carrier's move. Returns the new
        tasks, in dispatch order; each task's carriers are busy until `task_done`."""
        self.step(t)
        unknown = [c for c in idle_ids if c not in self._carrier_state]
        if unknown:
            raise ValueError(f"unknown carrier {unknown[0]!r}")
        free = [c for c in idle_ids if c not in self._carrier_task]
        batch, requests = self._round_batch(t, len(free))
        self._memo = [(crane.spec.point_id, jobs[0].job_id, r.n, None) for (crane, jobs), r in zip(batch, requests)]
        if not batch:
            return []
        assigned: list[tuple[str, ...] | None] = [None] * len(requests)
        soon = ({c: float(s) for c, s in (soon_free or {}).items() if c not in free and math.isfinite(s)}
                if self.policy.uses_soon_free else {})
        offered = set(free) | set(soon)
        # a pair finishing its task stays coupled (`finishing_pairs`): one unit, for pair moves only
        finishing = {a: b for a, b in (finishing_pairs or {}).items() if a in soon and b in soon}
        in_pairs = set(finishing) | set(finishing.values())
        # promises first: a move that waited for a carrier finishing its task takes it now it is free
        # (or keeps waiting for it), so the move does not chase the next soon-free carrier each round
        taken: set[str] = set()
        for k, ((_crane, jobs), r) in enumerate(zip(batch, requests)):
            p = self._promised.get(jobs[0].job_id)
            if (p is not None and len(p) == r.n and offered.issuperset(p) and not taken.intersection(p)
                    and max(soon.get(c, 0.0) + self.travel_s(distance_fn(c, r.point_id)) for c in p) <= r.lead_s):
                assigned[k] = p
                taken.update(p)
        pool = [c for c in free if c not in taken]
        # kept pairs: (leader, follower, seconds until free); a finishing one only if in time for the move
        pairs = ([(a, b, 0.0) for a, b in (coupled or {}).items() if a in pool and b in pool]
                 + [(a, b, max(soon[a], soon[b])) for a, b in finishing.items() if a not in taken and b not in taken])
        soon = {c: s for c, s in soon.items() if c not in taken and c not in in_pairs}
        for k, r in enumerate(requests):
            if r.n != 2 or not pairs or assigned[k] is not None:
                continue
            options = []  # (ETA [s], leader's distance [m], index): the least wins, ties by the list's order
            for i, (leader, _follower, wait_s) in enumerate(pairs):
                d_m = float(distance_fn(leader, r.point_id))
                eta_s = wait_s + self.travel_s(d_m)
                if wait_s == 0.0 or eta_s <= r.lead_s:
                    options.append((eta_s, d_m, i))
            if options:
                assigned[k] = pairs.pop(min(options)[2])[:2]
                pool = [c for c in pool if c not in assigned[k]]
        rest = [k for k, a in enumerate(assigned) if a is None]
        if rest:
            for k, chosen in zip(rest, self.policy.assign([requests[k] for k in rest], pool, distance_fn, soon or None,
                                                          unit_fn=unit_fn)):
                assigned[k] = chosen
        flat = [c for chosen in assigned for c in chosen]
        if (len(assigned) != len(requests) or any(len(a) != r.n for a, r in zip(assigned, requests))
                or len(set(flat)) != len(flat) or any(c not in offered for c in flat)):
            raise ValueError(f"policy {self.policy.name!r} chose {assigned} out of {free} (needed {[r.n for r in requests]})")
        self._promised = {jobs[0].job_id: tuple(chosen) for (_crane, jobs), chosen in zip(batch, assigned)
                          if not all(c in free for c in chosen)}
        out: list[Task] = []
        factor = self.traffic_factor
        waiting: set[str] = set()  # cranes whose next move waits this round
        for k, ((crane, jobs), chosen, r) in enumerate(zip(batch, assigned, requests)):
            key = crane.spec.point_id
            if key not in waiting and all(c in free for c in chosen):
                if unit_fn is not None:
                    ordered, eta_s = unit_fn(tuple(chosen), r.point_id)
                    if sorted(ordered) != sorted(chosen):
                        raise ValueError(f"unit_fn turned carriers {chosen} into {ordered}")
                    chosen = ordered
                else:
                    eta_s = max(self.travel_s(distance_fn(c, r.point_id)) for c in chosen)
                kept = r.n == 2 and (coupled or {}).get(chosen[0]) == chosen[1]
                # needed when: again, with the ETAs of this round's earlier moves of the crane
                lead_s = (self._ready_estimate_s(crane, t, crane.queue.index(jobs[0].job_id)) - t
                          - self._pickup_to_crane_s(jobs))
                due_at = eta_s * factor + (self.keep_slack_s if kept else self.slack_s) + EPS_S
                if lead_s <= due_at:
                    out.append(self._start_task(t, jobs, tuple(chosen), distance_fn, eta_s, factor))
                    continue
                self._memo[k] = (*self._memo[k][:3], due_at)  # due once its lead is down to this
            waiting.add(key)
            crane.next_dispatch -= len(jobs)  # not yet: this move and the crane's later ones
        return out

    def _start_task(self, t: float, jobs: list[Job], chosen: tuple[str, ...], distance_fn: DistanceFn,
                    raw_eta_s: float, factor: float) -> Task:
        legs = self._legs(jobs, chosen[0], distance_fn)
        task = Task(f"T{len(self.tasks) + 1:04d}", chosen, chosen[0], legs)
        self.tasks[task.task_id] = _TaskState(task, t, raw_eta_s=raw_eta_s)
        eta_s = t + raw_eta_s * factor
        self._n_pending -= len(jobs)
        for j in jobs:
            rec = self.jobs[j.job_id]
            rec.task_id, rec.carrier_ids, rec.assigned_s, rec.pickup_eta_s = task.task_id, chosen, t, eta_s
            rec.crane_eta_s = eta_s + self._pickup_to_crane_s(jobs)
        for cid in chosen:
            self._carrier_task[cid] = task.task_id
            self._set_carrier(t, cid, "empty")
        return task

    def can_reassign(self, task_id: str) -> bool:
        """The task is on its way and none of its carriers has a box on board (a box stays with
        its carrier: a loaded carrier's task waits for it)."""
        ts = self.tasks[task_id]
        return ts.status in ("driving", "approach") and all(self._carrier_load[c] == 0 for c in ts.task.carrier_ids)

    def reassign(self, t: float, task_id: str, idle_ids: Sequence[str], distance_fn: DistanceFn) -> Task | None:
        """Hand the task to as many idle carriers as it has (chosen by the policy for its current
        leg's point; the first leads); None when there are not enough idle ones yet. The old
        carriers become idle. Only when `can_reassign`."""
        if not self.can_reassign(task_id):
            raise ValueError(f"task {task_id}: cannot be reassigned (done, at a handover, or a box on board)")
        ts = self.tasks[task_id]
        old = ts.task.carrier_ids
        free = [c for c in idle_ids if c not in self._carrier_task and c not in old]
        if len(free) < len(old):
            return None
        leg = self.current_leg(task_id)
        chosen = tuple(self.policy.assign([Request(leg.point_id, len(old), 0.0)], free, distance_fn)[0])
        if len(chosen) != len(old) or len(set(chosen)) != len(old) or any(c not in free for c in chosen):
            raise ValueError(f"policy {self.policy.name!r} chose {chosen} out of {free} (needed {len(old)})")
        self.epoch += 1
        if ts.status == "approach":
            self._set_status(ts, "driving", t)  # the new carriers start their run: out of the point's queue
        ts.task = Task(task_id, chosen, chosen[0], ts.task.legs)
        for jid in ts.task.job_ids:
            self.jobs[jid].carrier_ids = chosen
        for cid in old:
            self._carrier_task.pop(cid, None)
            self._set_carrier(t, cid, "idle")
        for cid in chosen:
            self._carrier_task[cid] = task_id
            self._set_carrier(t, cid, "empty")
        return ts.task

    # ------------------------------------------------------------------ logs
    def jobs_frame(self) -> pd.DataFrame:
        """One row per job, in job-list order (the same rows for every fleet on one job list)."""
        rows = []
        for r in self.jobs.values():
            j = r.job
            rows.append([j.job_id, j.kind, j.size_ft, j.teu, j.crane_id, j.block_id, self.fleet, r.task_id,
                         " ".join(r.carrier_ids), r.assigned_s, r.pickup_docked_s, r.pickup_done_s, r.dropoff_docked_s,
                         r.dropoff_done_s, r.crane_seq, r.crane_ready_s, r.crane_start_s, r.crane_done_s,
                         r.pickup_eta_s])
        return pd.DataFrame(rows, columns=JOB_COLUMNS)

    def crane_frame(self, t_end: float) -> pd.DataFrame:
        """Per crane over [start_s, t_end]: moves and TEU handled, the working period (start to the
        end of the last move's cycle, or t_end while moves remain), busy / wait / idle seconds."""
        rows = []
        t0 = self.start_s
        for cid, c in self.cranes.items():
            busy = wait = 0.0
            teu = 0
            for ready, start, end, next_ready in c.moves:
                wait += max(0.0, min(start, t_end) - ready)
                busy += max(0.0, min(next_ready, t_end) - start)
            for jid in c.jobs:
                if self.jobs[jid].crane_done_s <= t_end:
                    teu += self.jobs[jid].job.teu
            moves = sum(1 for m in c.moves if m[2] <= t_end + EPS_S)
            if c.current is not None:
                wait += max(0.0, min(c.current_start_s, t_end) - c.ready_s)
                busy += max(0.0, t_end - c.current_start_s)
            elif c.queue:
                wait += max(0.0, t_end - c.ready_s)
            left = len(c.jobs) - moves
            work_end = t_end if left or not c.moves else min(t_end, c.moves[-1][3])
            rows.append([cid, moves, teu, t0, work_end, busy, wait, max(0.0, (t_end - t0) - busy - wait),
                         c.resequenced, c.out_of_sequence, left])
        return pd.DataFrame(rows, columns=CRANE_COLUMNS)

    def carrier_frame(self, t_end: float) -> pd.DataFrame:
        """State intervals of every carrier, the open ones closed at t_end; by carrier, then time."""
        rows = list(self._carrier_rows)
        for cid, (state, since) in self._carrier_state.items():
            if t_end > since:
                rows.append((cid, state, since, t_end))
        order = {c: k for k, c in enumerate(self.carrier_ids)}
        rows.sort(key=lambda r: (order[r[0]], r[2]))
        return pd.DataFrame(rows, columns=CARRIER_COLUMNS)

    def tasks_frame(self) -> pd.DataFrame:
        rows = [[ts.task.task_id, " ".join(ts.task.carrier_ids), ts.task.leader_id, " ".join(ts.task.job_ids),
                 len(ts.task.legs), ts.assigned_s, ts.done_s] for ts in self.tasks.values()]
        return pd.DataFrame(rows, columns=TASK_COLUMNS)

    def queue_frame(self) -> pd.DataFrame:
        """(time_s, point_id, queue) at every change of a point's queue length."""
        return pd.DataFrame(self._queue_rows, columns=QUEUE_COLUMNS)
