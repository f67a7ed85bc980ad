"""Either fleet on terminal work: jobs from `TerminalOps`, lone AGVs and small-AGV pairs.

The director (`OpsDirector`) for `portsim.cosim.loop.Cosimulation`, the same for both fleets.
`TerminalOps` dispatches the jobs: for the small AGVs (fleet "dual") a 20 ft job to one, a
40/45 ft job to two (who leads: where the pair meets, below); for the 15 m AGVs (fleet "single")
every task to one lone AGV, which never pairs.

No depot trips
--------------
A carrier that finishes a task is offered to the dispatcher where it stands (at the drop-off
spot) in the same step; only when there is no work for it does it drive to the nearest free
buffer bay, park there off the road and wait to be dispatched from the bay. Lone AGVs (either
fleet) and pairs kept coupled set off from the drop-off spot.

Dispatch estimates. The dispatcher (`TerminalOps.dispatch`) sends a task only when its unit
would reach the pick-up at most `slack_s` before it is needed there; the director gives it the
unit's ETA (`_unit`): the reference speed profile of the drive (`DirectorHost.drive_time_s`:
curves, acceleration, braking; not traffic) for a lone AGV or a kept pair, and for a new pair
the formation below. It also fills in the station-to-station times of loads (`point_time_fn`)
and, for the assignment policy, the carriers about to finish (`_soon_free`).

Rounds on events. The ETAs of the units on their way are revised every step; a dispatch round
runs only when the idle carriers (who, their states, where they rest, the bays, spots and kept
pairs: `_units_valid`) or the ops' state (`TerminalOps.epoch`) changed since the last round that
started nothing, or when `TerminalOps.round_needed` says a move came due (the clock, revised
ETAs). About 1000 rounds in an hour instead of one in nearly every step. What a skipped round
does not re-check is the policy's choice among carriers: the assignment's costs drift with the
leads and the soon-free times between events, so a task may start a few steps apart from a
round every step (docs/performance.md).

Life of a pair task
-------------------
1. **Formation in the buffer, where the pair reaches the pick-up soonest** (`_meeting`). A new
   pair forms at a buffer bay: its leader parks there (or stays in the bay it is parked in),
   then its follower drives from its bay or from where it stands on the road to the pose right
   behind the bay (rear axle L_lvf behind the leader's front axle). When it has settled there,
   the leader comes out onto the lane in front of it and the two couple: the pair is *formed*
   (the follower's control point moves to its rear axle and it tracks P_vf from then on). Of
   every choice of leader (either carrier) and bay (the leader's own if it is parked, else any
   free one) the director takes the one with the earliest arrival at the pick-up: leader to the
   bay + follower to the pose behind it + pair from the bay to the pick-up. A follower waiting
   on the road for its leader to park must not stand on the leader's way there (a pair split at
   a block spot: only the front one may lead, `DirectorHost.stands_in_way`). The leader off the
   road while the follower closes up is what keeps this safe: a pair meeting on the apron would
   stand on a handover lane sticking into the crane road's merge for as long as the later one
   needs to arrive (measured on terminal_a: every crane road jammed within minutes, no job
   done), and a follower blind to its leader on the way (the joining rule) ran into it when the
   leader slowed. Here the follower sets off only once its leader is parked, off the road.
2. **Loaded run.** Coupled: the leader drives to the pick-up, then the drop-off, the follower
   by the formation controller, the supervisor active; formation dockings at both.
3. **After the drop-off** the pair stays coupled (`keep_pairs`, on by default) and is offered
   to the dispatcher as a pair: when the round has a 40/45 ft task it takes it coupled, from
   where it stands (`TerminalOps.dispatch`, `coupled`); otherwise the two split where they
   stand and are two single carriers (a 20 ft job, or the buffer).

Lone AGVs (20 ft) drive from where they stand to the pick-up, then the drop-off.

Buffer. Idle AGVs of both fleets stand *off the road* in buffer bays: a parked AGV is taken out
of SUMO and out of the traffic checks, and
put back on the lane when it leaves, once no other AGV is within `unpark_clearance_m` of its bay.

Faults (`portsim.cosim.faults`; the loop brakes the unit). A carrier in a fault is not
dispatched, does not leave a bay, a handover point or the formation pose, and is not sent home;
its run goes on when the fault ends. When the fault has lasted `reassign_after_s` on the empty
run (join, leader_out, to_pick: no box on board, `TerminalOps.can_reassign`) and the task's
carriers stand still, the task goes to other parked carriers: the old pair splits where it
stands, the carriers in service go home, the faulty one stands ("faulted") until repaired, then
goes home too.

formations.csv: pairing_id, task_id, leader_id, follower_id, start_s (dispatch), formed_s,
formed_distance_m (the follower's distance driven from dispatch to formed), docked_s (pick-up
docking logged), failed (why, when it did not form within `formation_timeout_s`). A pair kept
coupled for its next job keeps its pairing (no new row; `kept_pair_tasks` in the stats).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from portsim.core.docking import leader_stop_offset
from portsim.cosim.director import DirectorHost
from portsim.cosim.loop import ROUTE_MIN_AHEAD_M
from portsim.terminal.energy import CONTAINER_MASS_KG, SMALL_AGV_ENERGY, EnergyMeter, EnergySpec
from portsim.terminal.ops import TerminalOps
from portsim.terminal.dispatch import StationDistances, Task
from portsim.terminal.spots import BufferBays, SpotBook, StandstillMeter
from portsim.terminal.waits import WaitMeter, Wait

FORMATION_COLUMNS = ["pairing_id", "task_id", "leader_id", "follower_id", "start_s", "formed_s", "formed_distance_m",
                     "docked_s", "failed"]


@dataclass
class _Carrier:
    agv: int
    state: str = "parked"  # parked | home | free | held | held_road | waiting | unparking | driving | coupled | faulted
    task_id: str = ""
    t_state_s: float = 0.0
    bay: tuple[str, float] | None = None  # the bay it holds (parked or heading there)


@dataclass
class _TaskRun:
    task: Task
    phase: str  # to_bay | join | leader_out | to_pick | pick_settle | pick_wait | to_drop | drop_settle | drop_wait
    leader: int
    follower: int | None
    t_phase_s: float
    formation_row: dict | None = None
    follower_odo0_m: float = 0.0
    docking_reported: bool = False


class OpsDirector:
    """Drives the AGVs of one `TerminalOps` through `Cosimulation`: the small AGVs (fleet "dual",
    lone and paired) or the 15 m AGVs (fleet "single", every task one carrier). One director, so
    both fleets live by the same rules: buffer bays, spots, dispatch rounds, docking and settling,
    faults and reassignment, energy and standstill meters."""

    def __init__(self, ops: TerminalOps, slots: list[tuple[str, float]], unpark_clearance_m: float = 25.0,
                 formation_timeout_s: float = 900.0, approach_zone_m: float = 40.0, points=None,
                 energy: EnergySpec = SMALL_AGV_ENERGY, container_mass_kg=CONTAINER_MASS_KG, keep_pairs: bool = True,
                 reassign_after_s: float = 120.0):
        """slots: the buffer bays (edge, front-axle position), at least one per carrier; points:
        the network's handover points ({id: HandoverPoint}) when legs name stations; keep_pairs:
        a pair stays coupled after its job while the next work it gets is 40/45 ft."""
        if ops.travel is None:
            raise ValueError("OpsDirector needs the fleet's travel times (TerminalOps travel=): pairs meet by them")
        self.ops = ops
        self.buffer = BufferBays(slots, "small" if ops.fleet == "dual" else "single", len(ops.carrier_ids))
        self.slots = self.buffer.assign_in_order(ops.carrier_ids)
        self.spots = SpotBook(points) if points is not None else None
        self.energy = EnergyMeter(energy, len(ops.carrier_ids))
        self.standstill = StandstillMeter(len(ops.carrier_ids), ids=ops.carrier_ids)
        self.waits = WaitMeter(ops.fleet, len(ops.carrier_ids))  # where the fleet loses time (waits.csv)
        self.container_mass_kg = dict(container_mass_kg)
        self._agvs = None  # AGV index of each carrier, in `ops.carrier_ids` order (set at the first update)
        self._order: list[_Carrier] = []  # the carriers in that order
        self._odo_prev = np.zeros(len(ops.carrier_ids))  # [m] odometers at the last update
        self._t_prev_s = 0.0
        # payload and duty of each carrier for the energy meter (`EnergyMeter.set_load`): they
        # change only when the ops loads, unloads or (re)assigns carriers (leg_done, task_done,
        # dispatch, reassign), so they are read again only after one of those, not every step
        self._ops_changed = True
        self._in_fault: set[int] = set()  # AGVs in a fault during this update (`DirectorHost.agvs_in_fault`)
        self.unpark_clearance_m = unpark_clearance_m
        self.formation_timeout_s = formation_timeout_s
        self.approach_zone_m = approach_zone_m  # [m] before the stop: "docking", the same for both fleets
        self.keep_pairs = keep_pairs
        self.reassign_after_s = reassign_after_s  # [s] of a fault before an empty carrier's task goes to others
        self.carriers: dict[str, _Carrier] = {}
        self.runs: dict[str, _TaskRun] = {}
        self.coupled: dict[str, str] = {}  # idle pairs still coupled: leader id -> follower id
        self.formation_rows: list[dict] = []
        self.kept_pair_tasks = 0
        self._meetings: dict = {}  # `_meeting` plans by (pair, station, buffer epoch, where they stand)
        self._pair_runs_s: dict[tuple[int, str], float] = {}  # (bay, station) -> a pair's run [s] (`_meeting`)
        self._stations = None  # (station -> index, route table of the stations' first spots [m])
        self._station_times: dict[tuple[str, str], float] = {}  # `_point_time_s` [s]
        self._units: dict = {}  # `_unit` by (carriers, station), valid for `_units_sig`
        self._units_sig = None
        self._point_col = None  # spot -> its column in `dispatch_distances_m`
        self._rows: dict = {}  # idle carriers -> their `dispatch_distances_m` rows, valid for `_units_sig`
        self._round_key = None  # (idle carriers' signature, ops epoch) of the last round that started nothing
        self.rounds = 0  # dispatch rounds run

    # ------------------------------------------------------------------ layout
    def agv_layout(self, spacing_m: float, wheelbase_m: float = 5.0):
        starts = []
        for k, (cid, bay) in enumerate(zip(self.ops.carrier_ids, self.slots)):
            starts.append((cid, *bay))
            self.carriers[cid] = _Carrier(k, bay=bay)
        return starts, ()

    def parked_at_start(self) -> list[int]:
        return [c.agv for c in self.carriers.values()]

    # ------------------------------------------------------------------ helpers
    def _spots(self, sim: DirectorHost) -> SpotBook:
        if self.spots is None:
            self.spots = SpotBook(sim.points)
        return self.spots

    def _send(self, sim: DirectorHost, run: _TaskRun, t_s: float) -> None:
        """Send the task's leader (alone, as a pair's leader to the meeting, or the formed pair)
        to its spot of the current leg's station; a pair's leader stops at the pair's stop."""
        leg = self.ops.current_leg(run.task.task_id)
        offset = leader_stop_offset(run.follower is not None, sim.geometry, sim.spacing_m)
        point = self._spots(sim).take(leg.point_id, run.task.task_id,
                                      lambda p: sim.dispatch_distance_m(run.leader, p.point_id, offset))
        if not sim.drive(run.leader, point, offset, t_s):
            raise RuntimeError(f"task {run.task.task_id}: no route to {leg.point_id}")
        self.carriers[sim.ids[run.leader]].state = "driving"

    def _send_follower_to_join(self, sim: DirectorHost, run: _TaskRun, t_s: float) -> None:
        """The follower to the pose behind its parked leader's bay (front axle to front axle)."""
        edge, pos = self.carriers[sim.ids[run.leader]].bay
        back = sim.spacing_m - sim.geometry.wheelbase_m
        if not sim.drive(run.follower, None, 0.0, t_s, edge_id=edge, pos_m=pos - back):
            raise RuntimeError(f"task {run.task.task_id}: {sim.ids[run.follower]} cannot reach its leader")
        sim.join(run.follower, run.leader)  # the leader is off the road: nothing to run into
        self.carriers[sim.ids[run.follower]].state = "driving"

    def _send_to_buffer(self, sim: DirectorHost, agv: int, t_s: float, task_id: str = "",
                        bay: int | None = None) -> None:
        """To the free buffer bay nearest to it and its next work (`BufferBays.nearest_free`) when
        there is no work, or to bay number `bay`, where a new pair (`task_id`) meets."""
        cid = sim.ids[agv]
        c = self.carriers[cid]
        spots = self._spots(sim)

        def onward_m(edge: str, pos: float, station: str) -> float:
            spot = spots.first(station)
            return sim.route_m(edge, pos, spot.edge_id, spot.pos_m)

        c.bay = (self.buffer.take(cid, bay) if bay is not None
                 else self.buffer.nearest_free(cid, lambda edge, pos: sim.distance_to_m(agv, edge, pos),
                                               self.ops.next_pickups(), onward_m))
        if not sim.drive(agv, None, 0.0, t_s, edge_id=c.bay[0], pos_m=c.bay[1]):
            raise RuntimeError(f"{cid}: no route to buffer bay {c.bay}")
        c.state, c.t_state_s, c.task_id = "home", t_s, task_id

    @staticmethod
    def _in_bay(c: _Carrier) -> bool:
        """Parked in a buffer bay (idle, held for a pair, or about to leave it)."""
        return c.bay is not None and c.state in ("parked", "held", "waiting", "unparking")

    def _split_kept(self, sim: DirectorHost, leader_id: str) -> None:
        follower_id = self.coupled.pop(leader_id)
        sim.split(sim.index[leader_id], sim.index[follower_id])

    def _idle(self, sim: DirectorHost) -> list[str]:
        """Carriers the dispatcher may send: in a bay or where their task ended, not in a fault."""
        in_fault = self._in_fault
        return [cid for cid, c in self.carriers.items() if c.state in ("parked", "free") and c.agv not in in_fault]

    def task_of(self, agv_id: str) -> str:
        return self.ops.carrier_task(agv_id) or ""

    def _faulty(self, sim: DirectorHost, *agvs) -> bool:
        """Any of `agvs` in a fault (the set read once per update: faults change between updates
        only). For one carrier in a per-step loop: `agv in self._in_fault`, the same test."""
        return bool(self._in_fault) and any(a in self._in_fault for a in agvs if a is not None)

    def _reassign_faulty(self, sim: DirectorHost, t_s: float) -> None:
        """Tasks on their empty run with a carrier in a fault longer than `reassign_after_s`."""
        if not self._in_fault:
            return
        for tid, run in list(self.runs.items()):
            agvs = [a for a in (run.leader, run.follower) if a is not None]
            since = [sim.fault_since_s(a) for a in agvs]
            if not any(s is not None and t_s - s >= self.reassign_after_s for s in since):
                continue
            if run.phase not in ("to_bay", "join", "leader_out", "to_pick") or not self.ops.can_reassign(tid):
                continue
            if not all(sim.stopped(a) for a in agvs):
                continue
            idle = self._idle(sim)
            task = self.ops.reassign(t_s, tid, idle, lambda cid, pid: sim.dispatch_distance_m(
                self.carriers[cid].agv, self._spots(sim).first(pid).point_id))
            if task is None:
                continue  # not enough parked carriers yet
            self._ops_changed = True
            coupled = run.follower is not None and self.carriers[sim.ids[run.follower]].state == "coupled"
            in_bay = {a: self._in_bay(self.carriers[sim.ids[a]]) for a in agvs}
            if coupled:
                sim.halt(run.leader)
                sim.split(run.leader, run.follower)
            else:
                for a in agvs:
                    if not in_bay[a] and self.carriers[sim.ids[a]].state in ("driving", "home"):
                        sim.halt(a)
                if run.follower is not None:
                    sim.join(run.follower, None)
            for a in agvs:
                c = self.carriers[sim.ids[a]]
                c.task_id, c.t_state_s = "", t_s
                if in_bay[a]:
                    c.state = "parked"  # it never left its bay (and still holds it)
                else:
                    c.state = "faulted" if self._faulty(sim, a) else "free"
                if self._faulty(sim, a):
                    sim.log_fault_reassigned(a)
            if run.formation_row is not None and math.isnan(run.formation_row["docked_s"]):
                run.formation_row["failed"] = "reassigned: a carrier in a fault"
            del self.runs[tid]
            self._start(sim, task, t_s)

    # ------------------------------------------------------------------ dispatch estimates
    def _point_distance_m(self, sim: DirectorHost, a: str, b: str) -> float:
        """Route length from station a's first spot to station b's [m] (container centres): the
        router's table of the stations' first spots (`DirectorHost.stop_distances_m`)."""
        if self._stations is None:
            spots = self._spots(sim)
            names = tuple(spots.spots)
            self._stations = ({st: k for k, st in enumerate(names)},
                              sim.stop_distances_m(tuple((spots.first(st).edge_id, spots.first(st).pos_m) for st in names)))
        index, table = self._stations
        return float(table[index[a], index[b]])

    def _point_time_s(self, sim: DirectorHost, a: str, b: str) -> float:
        """Seconds of the drive from station a's first spot to station b's (`drive_time_s`), kept
        per pair of stations (the spots do not move)."""
        t = self._station_times.get((a, b))
        if t is None:
            pa, pb = self._spots(sim).first(a), self._spots(sim).first(b)
            t = self._station_times[(a, b)] = sim.drive_time_s(pa.edge_id, pa.pos_m, pb.edge_id, pb.pos_m)
        return t

    def _stop_at(self, sim: DirectorHost, cid: str, station: str) -> tuple[int, str, float]:
        """(agv, spot id, stop offset [m]) of an idle carrier (a lone one or a kept pair's leader)
        at the station: the spot `SpotBook.take` would give it (`SpotBook.nearest`)."""
        agv = self.carriers[cid].agv
        offset = leader_stop_offset(cid in self.coupled, sim.geometry, sim.spacing_m)
        spot = self._spots(sim).nearest(station, lambda p: sim.dispatch_distance_m(agv, p.point_id, offset))
        return agv, spot.point_id, offset

    def _eta_s(self, sim: DirectorHost, cid: str, station: str) -> float:
        """Seconds an idle carrier needs from where it stands to its stop at the station, by the
        reference profile it will drive."""
        agv, pid, offset = self._stop_at(sim, cid, station)
        spot = sim.points[pid]
        return sim.drive_time_to_s(agv, spot.edge_id, spot.pos_m + offset)

    def _distance_m(self, sim: DirectorHost, cid: str, station: str) -> float:
        """The dispatcher's route length [m]: from where an idle carrier stands to its stop at
        the station, or, for one about to finish its task (soon-free), from the station of its
        last leg."""
        task_id = self.ops.carrier_task(cid)
        if task_id is not None:
            return self.ops.point_distance_fn(self.ops.task(task_id).legs[-1].point_id, station)
        return sim.dispatch_distance_m(*self._stop_at(sim, cid, station))

    def _distance_matrix(self, sim: DirectorHost, carriers, stations) -> np.ndarray:
        """`_distance_m` of every carrier (rows) to every station (columns) at once, the same
        figures: an idle carrier's row of route lengths to every spot (`dispatch_distances_m`,
        the rows of a round's idle carriers kept while `_units_valid` holds), per station the
        least of the spots `SpotBook.nearest` chooses among; a soon-free one's from the
        stations' table."""
        spots = self._spots(sim)
        if self._point_col is None:
            self._point_col = {pid: k for k, pid in enumerate(sim.points)}
        least = [np.array([self._point_col[p] for p in spots.least_used(st)], dtype=np.int64) for st in stations]
        out = np.empty((len(carriers), len(stations)))
        idle = tuple(k for k, cid in enumerate(carriers) if self.ops.carrier_task(cid) is None)
        if idle:
            need = tuple(sorted({int(k) for cols in least for k in cols}))
            key = (tuple(carriers[k] for k in idle), need)
            d = self._rows.get(key)
            if d is None:  # carrier by carrier, as the round asked before (`dispatch_distances_m`)
                lone, paired = (leader_stop_offset(p, sim.geometry, sim.spacing_m) for p in (False, True))
                d = self._rows[key] = np.vstack([sim.dispatch_distances_m(
                    self.carriers[cid].agv, paired if cid in self.coupled else lone, need) for cid in key[0]])
            for j, cols in enumerate(least):
                out[idle, j] = d[:, cols].min(axis=1)
        for k, cid in enumerate(carriers):
            if not idle or k not in idle:
                last = self.ops.task(self.ops.carrier_task(cid)).legs[-1].point_id
                out[k] = [self._point_distance_m(sim, last, st) for st in stations]
        return out

    def _soon_free(self, sim: DirectorHost, t_s: float) -> dict[str, float]:
        """Carriers on their task's last leg (a drop-off) -> seconds until they are free; not a
        unit in a fault (its drop-off waits for the repair)."""
        out = {}
        for tid, run in self.runs.items():
            if self.ops.current_leg(tid) is not run.task.legs[-1] or self._faulty(sim, run.leader, run.follower):
                continue
            # left of its drive: the remaining reference at cruise speed (it is on its way)
            arrive_s = self.ops.travel_s(sim.remaining_m(run.leader)) if run.phase == "to_drop" else 0.0
            for cid in run.task.carrier_ids:
                out[cid] = self.ops.free_in_s(t_s, cid, arrive_s)
        return out

    def _unit(self, sim: DirectorHost, chosen: tuple[str, ...], station: str) -> tuple[tuple[str, ...], float]:
        """(carriers leader first, ETA at the station's first spot [s]) of the unit the chosen
        carriers make: a lone carrier or a kept pair drives there; a new pair meets first
        (`_meeting`). Kept until the idle carriers, the bays, the spots or the kept pairs change
        (`_units_valid`): a round asks for the same units step after step."""
        key = (chosen, station)
        unit = self._units.get(key)
        if unit is None:
            unit = self._units[key] = self._unit_now(sim, chosen, station)
        return unit

    def _units_valid(self, sim: DirectorHost, idle: list[str]) -> tuple:
        """Forget the kept units when anything they depend on changed since the last round: which
        carriers are idle, their states and where they rest, the buffer bays, the spots taken,
        the kept pairs."""
        carriers = self.carriers
        sig = (tuple([(c, carriers[c].state, sim.resting_at(carriers[c].agv)) for c in idle]), self.buffer.epoch,
               None if self.spots is None else self.spots.epoch, tuple(self.coupled.items()))
        if sig != self._units_sig:
            self._units.clear()
            self._rows.clear()
            self._units_sig = sig
        return self._units_sig  # an equal one: the kept object, so the round's key compares by identity

    def _unit_now(self, sim: DirectorHost, chosen: tuple[str, ...], station: str) -> tuple[tuple[str, ...], float]:
        if len(chosen) == 1 or self.coupled.get(chosen[0]) == chosen[1]:
            return chosen, self._eta_s(sim, chosen[0], station)
        if self.coupled.get(chosen[1]) == chosen[0]:
            return chosen[::-1], self._eta_s(sim, chosen[1], station)
        leader, follower, *_bays, eta_s = self._meeting(sim, chosen, station)
        return (leader, follower), eta_s

    def _meeting(self, sim: DirectorHost, pair: tuple[str, str], station: str, fixed: bool = False):
        """Where and how a new pair meets so that it reaches the pick-up soonest: (leader id,
        follower id, the leader's bay, the follower's bay or None, ETA [s]); bays by index.

        The pair forms at a buffer bay, off the road (module docstring). The leader's bay: the
        one it is parked in, or, on the road, any free one; either carrier may lead. The
        follower, when it is on the road and the bay right behind the leader's is free, parks
        there meanwhile (both drive at once, each to its own bay: neither stands on the lane
        waiting) and then closes up the last metre: ETA = the longer of the two runs + the pair's
        run from the bay to the pick-up. Otherwise it sets off once its leader is parked: ETA =
        leader's run + the follower's to the pose behind the bay + the pair's run; a follower
        holding on the road meanwhile must not stand on its leader's way there. Runs by
        `drive_time_s` (the reference profiles they will drive). `fixed`: the first of `pair`
        leads. Cached until a carrier moves or a bay changes hands."""
        spot = self._spots(sim).first(station)
        pair = pair if fixed else tuple(sorted(pair))
        coupled = set(self.coupled) | set(self.coupled.values())  # a split moves a follower's resting place
        key = (pair, fixed, station, self.buffer.epoch,
               tuple((sim.odometer_m(self.carriers[c].agv), c in coupled) for c in pair))
        if key in self._meetings:
            return self._meetings[key]
        back = sim.spacing_m - sim.geometry.wheelbase_m  # [m] the follower's front axle behind its leader's
        margin = sim.spacing_m + sim.geometry.front_overhang_m + sim.geometry.rear_overhang_m  # [m] a pair's length
        free = self.buffer.free()
        free_set = set(free)
        bays = self.buffer.bays
        pair_s = self._pair_runs_s  # (bay, station) -> the pair's run [s]: for either leader, bays and spots stay put
        best = blocked = None
        for leader, follower in ((pair,) if fixed else (pair, pair[::-1])):
            lc, fc = self.carriers[leader], self.carriers[follower]
            for k in ([self.buffer.bay_of(leader)] if lc.state == "parked" else free):
                edge, pos = bays[k]
                t_lead = 0.0 if lc.state == "parked" else sim.drive_time_to_s(lc.agv, edge, pos)
                t_pair = pair_s.get((k, station))
                if t_pair is None:
                    t_pair = pair_s[(k, station)] = sim.drive_time_s(edge, pos, spot.edge_id, spot.pos_m, paired=True)
                kb = self.buffer.behind(k)
                if (lc.state != "parked" and fc.state == "free" and kb is not None and kb in free_set
                        and pos - back - bays[kb][1] >= ROUTE_MIN_AHEAD_M - 1e-6):
                    plan = (leader, follower, k, kb,
                            max(t_lead, sim.drive_time_to_s(fc.agv, *bays[kb])) + t_pair)
                else:
                    plan = (leader, follower, k, None, t_lead + sim.drive_time_to_s(fc.agv, edge, pos - back) + t_pair)
                    if lc.state != "parked" and sim.stands_in_way(lc.agv, edge, pos, fc.agv, margin):
                        if blocked is None or plan[4] < blocked[4] - 1e-9:
                            blocked = plan
                        continue
                if best is None or plan[4] < best[4] - 1e-9:
                    best = plan
        best = best or blocked  # every way blocked (roles fixed): the leader waits for its follower to leave
        if len(self._meetings) > 4096:
            self._meetings.clear()
        self._meetings[key] = best
        return best

    # ------------------------------------------------------------------ per step
    def update(self, sim: DirectorHost, t_s: float) -> None:
        ops = self.ops
        ops.step(t_s)
        ids = self.ops.carrier_ids
        self._in_fault = sim.agvs_in_fault()
        if self._agvs is None:
            self._order = [self.carriers[c] for c in ids]
            self._agvs = np.array([c.agv for c in self._order], dtype=np.int64)
        odo = sim.odometers_m(self._agvs)
        dt_s = t_s - self._t_prev_s
        if dt_s > 0.0:  # one meter step per loop step, speeds from the AGVs' own odometers
            speeds = (odo - self._odo_prev) / dt_s
            if self._ops_changed:
                self.energy.set_load([ops.carrier_payload_kg(c, self.container_mass_kg) for c in ids],
                                     [ops.on_duty(c) for c in ids])
                self._ops_changed = False
            self.energy.advance(speeds, dt_s)
            in_bay = self._in_bay
            self.standstill.step(t_s, speeds, [in_bay(c) for c in self._order])
            self._meter_waits(sim, t_s, dt_s)
        self._odo_prev, self._t_prev_s = odo, t_s
        in_fault = self._in_fault  # `_faulty` of one carrier, in the loops over all of them
        for c in self.carriers.values():  # AGVs with a task leave their bay when the lane is clear
            if c.state == "unparking" and c.agv not in in_fault and sim.clear_to_unpark(c.agv, self.unpark_clearance_m):
                sim.unpark(c.agv)
                self.buffer.release(sim.ids[c.agv])
                c.state, c.bay = "waiting", None
                self._go(sim, self.runs[c.task_id], c.agv, t_s)
        self._reassign_faulty(sim, t_s)
        for run in list(self.runs.values()):
            self._advance(sim, run, t_s)
        for c in self.carriers.values():
            if c.state == "home":  # at its bay: parks
                if not c.task_id and sim.arrived(c.agv) and sim.settled(c.agv, c.t_state_s, t_s):
                    sim.park_here(c.agv)
                    sim.park(c.agv)
                    c.state = "parked"
            elif c.state == "faulted" and c.agv not in in_fault:  # repaired after its task went to others
                c.state = "free"
        # dispatched where they stand: in a bay, or at the spot where their task just ended
        idle = self._idle(sim)
        if idle and ops.has_pending():
            if ops.point_distance_fn is None:
                ops.point_distance_fn = lambda a, b: self._point_distance_m(sim, a, b)
                ops.point_time_fn = lambda a, b: self._point_time_s(sim, a, b)
            revise_eta, travel_s, remaining_m = ops.revise_eta, ops.travel_s, sim.remaining_m
            for tid, run in self.runs.items():  # the cranes' ready estimates with the units on their way
                if run.phase in ("to_pick", "to_drop"):
                    revise_eta(t_s, tid, travel_s(remaining_m(run.leader)))
            # a round only on an event (the ops' or the idle carriers'), or when the last round's
            # waiting moves may be due by the clock or the revised ETAs (`TerminalOps.round_needed`)
            key = (self._units_valid(sim, idle), ops.epoch)
            if key != self._round_key or ops.round_needed(t_s, idle):
                self.rounds += 1
                soon = self._soon_free(sim, t_s) if ops.policy.uses_soon_free else None
                finishing = ({sim.ids[run.leader]: sim.ids[run.follower] for run in self.runs.values()
                              if run.follower is not None and sim.ids[run.leader] in soon}
                             if soon is not None and self.keep_pairs else None)
                distances = StationDistances(lambda cid, pid: self._distance_m(sim, cid, pid),
                                             lambda cids, pids: self._distance_matrix(sim, cids, pids))
                tasks = ops.dispatch(t_s, idle, distances, coupled=self.coupled,
                                     unit_fn=lambda chosen, pid: self._unit(sim, chosen, pid), soon_free=soon,
                                     finishing_pairs=finishing)
                self._round_key = None if tasks else (key[0], ops.epoch)  # new tasks: the next step's round sees them
                self._ops_changed |= bool(tasks)
                for task in tasks:
                    self._start(sim, task, t_s)
        for leader_id in list(self.coupled):  # kept pairs without pair work: two single carriers
            self._split_kept(sim, leader_id)
        for c in self.carriers.values():
            if c.state == "free" and c.agv not in in_fault:
                self._send_to_buffer(sim, c.agv, t_s)

    # ------------------------------------------------------------------ waits
    _AT_SPOT = ("pick_settle", "pick_wait", "drop_settle", "drop_wait")

    def _meter_waits(self, sim: DirectorHost, t_s: float, dt_s: float) -> None:
        """The step's wait of every AGV standing or crawling (`portsim.terminal.waits`), read
        before this update changes any state: the states it stood in during the step."""
        slow = self.waits.slow(sim.speeds_mps(self._agvs)).tolist()
        if not slow:
            self.waits.add(dt_s, {})
            return
        spots = self._spots(sim)
        occupied = {spots.held_by(tid): tid for tid, r in self.runs.items() if r.phase in self._AT_SPOT}
        ids, wait_of = self.ops.carrier_ids, self._wait_of
        self.waits.add(dt_s, {k: wait_of(sim, k, ids[k], occupied, t_s) for k in slow})

    def _spot_place(self, sim: DirectorHost, tid: str) -> tuple[str, str]:
        pid = self._spots(sim).held_by(tid)
        return ("crane_spot" if sim.points[pid].kind == "crane" else "block_spot"), pid

    def _wait_of(self, sim: DirectorHost, k: int, cid: str, occupied: dict[str, str], t_s: float) -> Wait:
        """The one (place, id, cause) of carrier `cid` (meter index k), slow in the step to `t_s`."""
        c = self.carriers[cid]
        run = self.runs.get(c.task_id) if c.task_id else None
        faulty = c.agv in self._in_fault
        if (run is not None and run.phase in self._AT_SPOT and c.state not in ("faulted", "held", "held_road", "unparking")
                and not faulty):  # at a spot: the spot is where it stands
            if run.phase in ("pick_settle", "drop_settle"):
                return (*self._spot_place(sim, run.task.task_id), "settling")
            status = self.ops.task_status(run.task.task_id, t_s)
            return (*self._spot_place(sim, run.task.task_id), "handover" if status == "handover" else "crane_busy")
        edge = sim.where_is(c.agv)  # (place, id) where it stands: its bay's buffer edge when parked, else its lane
        here = ("buffer", c.bay[0] if c.bay is not None else "") if edge == "buffer" else ("lane", edge)
        if c.state == "faulted" or faulty:
            return (*here, "fault")
        if run is None:  # no task: idle, or settling into the bay it goes to
            if c.state == "home":
                return (*here, "settling") if sim.arrived(c.agv) else self._traffic_wait(sim, k, c, None, here)
            return (*here, "idle")
        pair_forming = run.phase in ("to_bay", "join", "leader_out")
        if c.state in ("held", "held_road") or (pair_forming and c.state in ("waiting", "unparking")):
            return (*here, "forming")
        if c.state == "unparking":
            return (*here, "leaving_bay")
        if run.phase == "leader_out":
            return (*here, "forming")
        if c.state in ("home", "driving") and pair_forming:  # to the meeting bay, or the follower closing up
            return (*here, "forming") if sim.arrived(c.agv) else self._traffic_wait(sim, k, c, None, here)
        return self._traffic_wait(sim, k, c, run, here, occupied)

    def _traffic_wait(self, sim: DirectorHost, k: int, c: _Carrier, run: _TaskRun | None, here: tuple[str, str],
                      occupied: dict[str, str] | None = None) -> Wait:
        """On the road: the traffic hold binding its unit now (a cap below the crawl speed), else
        the last one of this slow spell (the restart), else its own profile's start or stop."""
        cap_mps, junction = sim.traffic_hold(c.agv)
        if cap_mps < self.waits.crawl_speed_mps:
            if junction:
                w = ("junction", junction, "junction_held")
            else:
                tid = run.task.task_id if run is not None else ""
                spot = self._spots(sim).held_by(tid) if run is not None and run.phase in ("to_pick", "to_drop") else None
                if spot is not None and occupied and occupied.get(spot, tid) != tid:
                    w = (*self._spot_place(sim, tid), "spot_occupied")
                else:
                    w = (*here, "car_following")
            self.waits.hold(k, w)
            return w
        return self.waits.held(k) or (*here, "ramp")

    def waits_frame(self) -> pd.DataFrame:
        return self.waits.frame()

    def _go(self, sim: DirectorHost, run: _TaskRun, agv: int, t_s: float) -> None:
        """A carrier of the task, on the road and at rest, sets off."""
        if run.phase == "join":
            self._send_follower_to_join(sim, run, t_s)
        else:
            self._send(sim, run, t_s)

    def _start(self, sim: DirectorHost, task: Task, t_s: float) -> None:
        leader = sim.index[task.leader_id]
        follower = sim.index[task.follower_id] if task.follower_id else None
        kept = follower is not None and self.coupled.get(task.leader_id) == task.follower_id
        for cid in task.carrier_ids:  # a kept pair split up by this round's tasks
            for lead_id, fol_id in list(self.coupled.items()):
                if cid in (lead_id, fol_id) and not kept:
                    self._split_kept(sim, lead_id)
        new_pair = follower is not None and not kept
        bays = (None, None)
        if new_pair:  # the meeting bays, with the roles the dispatcher was given
            bays = self._meeting(sim, (task.leader_id, task.follower_id), task.legs[0].point_id, fixed=True)[2:4]
        run = _TaskRun(task, "to_bay" if new_pair else "to_pick", leader, follower, t_s)
        self.runs[task.task_id] = run
        for agv in (leader, follower):
            if agv is not None:
                c = self.carriers[sim.ids[agv]]
                c.task_id = task.task_id
                if new_pair:  # held until the leader is parked in a bay, where the pair forms
                    if agv == leader and c.state != "parked":
                        self._send_to_buffer(sim, agv, t_s, task_id=task.task_id, bay=bays[0])
                    elif agv == follower and bays[1] is not None:  # meanwhile in the bay behind
                        self._send_to_buffer(sim, agv, t_s, task_id=task.task_id, bay=bays[1])
                    else:
                        c.state = "held" if c.state == "parked" else "held_road"
                else:
                    c.state = "unparking" if c.state == "parked" else "waiting"
        if kept:
            del self.coupled[task.leader_id]
            self.kept_pair_tasks += 1
            self.carriers[task.follower_id].state = "coupled"
            self._send(sim, run, t_s)
            return
        if new_pair:
            run.follower_odo0_m = sim.odometer_m(follower)
            run.formation_row = {"pairing_id": f"F{len(self.formation_rows) + 1:04d}", "task_id": task.task_id,
                                 "leader_id": task.leader_id, "follower_id": task.follower_id, "start_s": round(t_s, 3),
                                 "formed_s": math.nan, "formed_distance_m": math.nan, "docked_s": math.nan, "failed": ""}
            self.formation_rows.append(run.formation_row)
            self._advance(sim, run, t_s)  # both parked already: the follower sets off now
        elif self.carriers[task.leader_id].state == "waiting":  # on the road already: off at once
            self._send(sim, run, t_s)

    def _approaching(self, sim: DirectorHost, run: _TaskRun, t_s: float) -> bool:
        """Report the final approach once (the point's queue counts it); True once arrived."""
        leader, follower = run.leader, run.follower
        if not run.docking_reported and sim.remaining_m(leader) <= self.approach_zone_m:
            for agv in (leader, follower):
                if agv is not None:
                    self.ops.carrier_state(t_s, sim.ids[agv], "docking")
            run.docking_reported = True
        return sim.arrived(leader)

    def _dock(self, sim: DirectorHost, run: _TaskRun, t_s: float) -> None:
        tid = run.task.task_id
        leg = self.ops.current_leg(tid)
        sim.log_docking(run.leader, self._spots(sim).take(leg.point_id, tid), t_s)
        if run.phase == "pick_settle" and run.formation_row is not None and math.isnan(run.formation_row["docked_s"]):
            run.formation_row["docked_s"] = round(t_s, 3)
        self.ops.carrier_docked(t_s, tid, leg.point_id)
        run.phase, run.t_phase_s = ("drop_wait" if run.phase == "drop_settle" else "pick_wait"), t_s

    def _advance(self, sim: DirectorHost, run: _TaskRun, t_s: float) -> None:
        ops, tid = self.ops, run.task.task_id
        leader, follower = run.leader, run.follower
        phase = run.phase  # each branch below returns once it has moved the run on
        if phase == "to_bay":  # a new pair: its leader (and its follower, if it can) parked in bays
            lc, fc = self.carriers[sim.ids[leader]], self.carriers[sim.ids[follower]]
            for agv, c in ((leader, lc), (follower, fc)):
                if c.state == "home" and sim.arrived(agv) and sim.settled(agv, c.t_state_s, t_s):
                    sim.park_here(agv)
                    sim.park(agv)
                    c.state = "held"
            if lc.state == "held" and fc.state != "home":
                lc.state = "waiting"  # in its bay, for its follower
                run.phase, run.t_phase_s = "join", t_s
                if fc.state == "held":  # parked: out when the lane is clear
                    fc.state = "unparking"
                else:  # on the road (where its last task ended): straight to its leader
                    fc.state = "waiting"
                    self._send_follower_to_join(sim, run, t_s)
            return
        if phase == "join":
            fc = self.carriers[sim.ids[follower]]
            if fc.state == "driving" and sim.arrived(follower) and sim.stopped(follower):
                sim.park_here(follower)
                run.phase, run.t_phase_s = "leader_out", t_s
            elif t_s - run.t_phase_s > self.formation_timeout_s and not run.formation_row["failed"]:
                run.formation_row["failed"] = f"follower did not reach its leader within {self.formation_timeout_s:g} s"
            return
        if phase == "leader_out":
            if not self._faulty(sim, leader, follower) and sim.clear_to_unpark(leader, self.unpark_clearance_m, shield=follower):
                sim.unpark(leader)
                self.buffer.release(sim.ids[leader])
                self.carriers[sim.ids[leader]].bay = None
                sim.couple(leader, follower)
                row = run.formation_row
                row["formed_s"] = round(t_s, 3)
                row["formed_distance_m"] = sim.odometer_m(follower) - run.follower_odo0_m
                self.carriers[sim.ids[follower]].state = "coupled"
                run.phase, run.t_phase_s = "to_pick", t_s
                self._send(sim, run, t_s)
            return
        if phase in ("to_pick", "to_drop"):
            if self.carriers[sim.ids[leader]].state != "driving":
                return
            if self._approaching(sim, run, t_s):
                run.phase, run.t_phase_s = ("pick_settle" if run.phase == "to_pick" else "drop_settle"), t_s
                run.docking_reported = False
            return
        if phase in ("pick_settle", "drop_settle"):
            if sim.settled(leader, run.t_phase_s, t_s):
                self._dock(sim, run, t_s)
            return
        if phase in ("pick_wait", "drop_wait") and not self._faulty(sim, leader, follower) and ops.leg_done(t_s, tid):
            self._ops_changed = True  # a box loaded or unloaded
            self._spots(sim).release(tid)
            sim.park_here(leader)
            if ops.current_leg(tid) is not None:
                run.phase, run.t_phase_s = "to_drop", t_s
                self._send(sim, run, t_s)
                return
            ops.task_done(t_s, tid)
            self._ops_changed = True
            if follower is not None:
                if self.keep_pairs:
                    self.coupled[sim.ids[leader]] = sim.ids[follower]
                else:
                    sim.split(leader, follower)
            for agv in (leader, follower):
                if agv is not None:
                    c = self.carriers[sim.ids[agv]]
                    c.state, c.t_state_s, c.task_id = "free", t_s, ""
            del self.runs[tid]

    def formations_frame(self) -> pd.DataFrame:
        return pd.DataFrame(self.formation_rows, columns=FORMATION_COLUMNS)

    def stats(self) -> dict:
        return {"formations": len(self.formation_rows),
                "formed": int(sum(not math.isnan(r["formed_s"]) for r in self.formation_rows)),
                "kept_pair_tasks": self.kept_pair_tasks, **self.standstill.totals(), **self.energy.totals()}


def slot_front_axle(slots, front_overhang_m: float) -> list[tuple[str, float]]:
    """Depot slots give the vehicle's front bumper position; the small AGV's control point is its
    front axle."""
    return [(edge, pos - front_overhang_m) for edge, pos in slots]


__all__ = ["OpsDirector", "FORMATION_COLUMNS", "slot_front_axle"]
