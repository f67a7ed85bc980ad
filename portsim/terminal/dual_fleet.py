"""The small-AGV fleet on terminal work: jobs from `TerminalOps`, lone AGVs and paired formations.

A director for `portsim.cosim.loop.Cosimulation`. The same `TerminalOps` (fleet "dual") that the
15 m baseline uses dispatches the jobs: a 20 ft job to one small AGV, a 40/45 ft job to two, the
one nearer to the pick-up being the leader.

Life of a pair task
-------------------
1. **Empty run and formation.** The leader (the AGV nearer to the pick-up) stays in its depot
   slot; the follower leaves its own slot and drives to the pose right behind it (rear axle L_lvf
   behind the leader's front axle). When it has settled there, the leader comes out onto the lane
   in front of it and the two couple: the pair is *formed* (the follower's control point moves to
   its rear axle and it tracks P_vf from then on). Forming at the leader's slot, not at the
   pick-up, keeps other traffic from getting between the two on the one-lane apron.
2. **To the pick-up, loaded run.** Coupled: the leader drives to the pick-up, then to the
   drop-off; the follower by the formation controller, the supervisor active. Both dockings are
   formation dockings.
3. **Split.** After the drop-off handover both AGVs drive back to their depot slots.

Lone AGVs (20 ft) leave their slot, drive to the pick-up, the drop-off, and home.

Depot. Idle AGVs stand *off the road* in depot slots, as the baseline's 15 m AGVs do with SUMO's
parking flag (`portsim.terminal.baseline.depot_slots`, the same slots): a parked small AGV is taken out of
SUMO and out of the traffic checks, and put back on the lane when it leaves, once no other AGV is
within `unpark_clearance_m` of its slot (a leader coming out in front of its waiting follower
checks only ahead of it: the follower shields it from behind). Only parked AGVs are offered to
the dispatcher, so every task starts from the depot.

formations.csv: pairing_id, task_id, leader_id, follower_id, start_s (dispatch), formed_s,
formed_distance_m (the follower's distance driven from dispatch to formed), docked_s (pick-up
docking logged), failed (why, when it did not form within `formation_timeout_s`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

from portsim.core.docking import leader_stop_offset
from portsim.cosim.director import DirectorHost
from portsim.terminal.energy import CONTAINER_MASS_KG, SMALL_AGV_ENERGY, EnergyMeter, EnergySpec
from portsim.terminal.ops import Task, TerminalOps
from portsim.terminal.spots import BufferBays, SpotBook

FORMATION_COLUMNS = ["pairing_id", "task_id", "leader_id", "follower_id", "start_s", "formed_s", "formed_distance_m",
                     "docked_s", "failed"]


@dataclass
class _Carrier:
    agv: int
    slot: tuple[str, float]  # depot slot: edge, front-axle position
    state: str = "parked"  # parked | waiting | unparking | driving | coupled | home
    task_id: str = ""
    t_state_s: float = 0.0


@dataclass
class _TaskRun:
    task: Task
    phase: str  # join | leader_out | to_pick | pick_settle | pick_wait | to_drop | drop_settle | drop_wait
    leader: int
    follower: int | None
    t_phase_s: float
    formation_row: dict | None = None
    follower_odo0_m: float = 0.0
    docking_reported: bool = False


class OpsDirector:
    """Drives the small AGVs of one `TerminalOps` (fleet "dual") through `Cosimulation`."""

    def __init__(self, ops: TerminalOps, slots: list[tuple[str, float]], unpark_clearance_m: float = 25.0,
                 formation_timeout_s: float = 900.0, approach_zone_m: float = 40.0, points=None,
                 energy: EnergySpec = SMALL_AGV_ENERGY, container_mass_kg=CONTAINER_MASS_KG):
        """slots: the buffer bays (edge, front-axle position), at least one per carrier; points:
        the network's handover points ({id: HandoverPoint}) when legs name stations."""
        if ops.fleet != "dual":
            raise ValueError("OpsDirector drives the dual (small-AGV) fleet")
        self.ops = ops
        self.buffer = BufferBays(slots, "small", len(ops.carrier_ids))
        self.slots = self.buffer.assign_in_order(ops.carrier_ids)
        self.spots = SpotBook(points) if points is not None else None
        self.energy = EnergyMeter(energy, len(ops.carrier_ids))
        self.container_mass_kg = dict(container_mass_kg)
        self._odo_prev: list[float] = [0.0] * len(ops.carrier_ids)
        self._t_prev_s = 0.0
        self.unpark_clearance_m = unpark_clearance_m
        self.formation_timeout_s = formation_timeout_s
        self.approach_zone_m = approach_zone_m  # [m] before the stop: "docking", as in the baseline
        self.carriers: dict[str, _Carrier] = {}
        self.runs: dict[str, _TaskRun] = {}
        self.formation_rows: list[dict] = []

    # ------------------------------------------------------------------ layout
    def agv_layout(self, spacing_m: float, wheelbase_m: float = 5.0):
        starts = []
        for k, (cid, (edge, pos)) in enumerate(zip(self.ops.carrier_ids, self.slots)):
            starts.append((cid, edge, pos))
            self.carriers[cid] = _Carrier(k, (edge, pos))
        return starts, ()

    def parked_at_start(self) -> list[int]:
        return [c.agv for c in self.carriers.values()]

    # ------------------------------------------------------------------ helpers
    def _spots(self, sim: DirectorHost) -> SpotBook:
        if self.spots is None:
            self.spots = SpotBook(sim.points)
        return self.spots

    def _send(self, sim: DirectorHost, run: _TaskRun, t_s: float) -> None:
        """Send the task's driver (lone AGV or formed pair) to a spot of its current leg's station."""
        leg = self.ops.current_leg(run.task.task_id)
        point = self._spots(sim).take(leg.point_id, run.task.task_id)
        offset = leader_stop_offset(run.follower is not None, sim.geometry, sim.spacing_m)
        if not sim.drive(run.leader, point, offset, t_s):
            raise RuntimeError(f"task {run.task.task_id}: no route to {leg.point_id}")
        self.carriers[sim.ids[run.leader]].state = "driving"

    def _send_follower_to_join(self, sim: DirectorHost, run: _TaskRun, t_s: float) -> None:
        edge, pos = self.carriers[sim.ids[run.leader]].slot
        back = sim.spacing_m - sim.geometry.wheelbase_m  # front axle to front axle
        if not sim.drive(run.follower, None, 0.0, t_s, edge_id=edge, pos_m=pos - back):
            raise RuntimeError(f"task {run.task.task_id}: {sim.ids[run.follower]} cannot reach its leader")
        sim.join(run.follower, run.leader)
        self.carriers[sim.ids[run.follower]].state = "driving"

    def _send_home(self, sim: DirectorHost, agv: int, t_s: float) -> None:
        """No work: back to its own buffer bay (the host gives no distance to a bay, so the small
        AGVs keep the bay they started in; the 15 m AGVs take the nearest free one)."""
        c = self.carriers[sim.ids[agv]]
        edge, pos = c.slot
        if not sim.drive(agv, None, 0.0, t_s, edge_id=edge, pos_m=pos):
            raise RuntimeError(f"{sim.ids[agv]}: no route home to {edge}")
        c.state, c.t_state_s, c.task_id = "home", t_s, ""

    # ------------------------------------------------------------------ per step
    def update(self, sim: DirectorHost, t_s: float) -> None:
        ops = self.ops
        ops.step(t_s)
        ids = self.ops.carrier_ids
        odo = [sim.odometer_m(self.carriers[c].agv) for c in ids]
        dt_s = t_s - self._t_prev_s
        if dt_s > 0.0:  # one meter step per loop step, speeds from the AGVs' own odometers
            speeds = [(o - q) / dt_s for o, q in zip(odo, self._odo_prev)]
            self.energy.step(speeds, [ops.carrier_payload_kg(c, self.container_mass_kg) for c in ids],
                             [ops.on_duty(c) for c in ids], dt_s)
        self._odo_prev, self._t_prev_s = odo, t_s
        for c in self.carriers.values():  # AGVs with a task leave their slot when the lane is clear
            if c.state == "unparking" and sim.clear_to_unpark(c.agv, self.unpark_clearance_m):
                run = self.runs[c.task_id]
                sim.unpark(c.agv)
                if run.phase == "join":
                    self._send_follower_to_join(sim, run, t_s)
                else:
                    self._send(sim, run, t_s)
        for run in list(self.runs.values()):
            self._advance(sim, run, t_s)
        for c in self.carriers.values():  # AGVs back home park
            if c.state == "home" and sim.arrived(c.agv) and sim.settled(c.agv, c.t_state_s, t_s):
                sim.park_here(c.agv)
                sim.park(c.agv)
                c.state = "parked"
        # dispatched from their buffer bay. Dispatching from the spot where the last task ended
        # (state "free") is what terminals do, but it collided in test_dual_ops (issue 12, open):
        # a finished carrier first takes the nearest free bay
        idle = [cid for cid, c in self.carriers.items() if c.state == "parked"]
        if idle and ops.pending():
            for task in ops.dispatch(t_s, idle, lambda cid, pid: sim.dispatch_distance_m(
                    self.carriers[cid].agv, self._spots(sim).first(pid).point_id)):
                self._start(sim, task, t_s)
        for c in self.carriers.values():
            if c.state == "free":
                self._send_home(sim, c.agv, t_s)

    def _start(self, sim: DirectorHost, task: Task, t_s: float) -> None:
        leader = sim.index[task.leader_id]
        follower = sim.index[task.follower_id] if task.follower_id else None
        run = _TaskRun(task, "join" if follower is not None else "to_pick", leader, follower, t_s)
        self.runs[task.task_id] = run
        for agv in (leader, follower):
            if agv is not None:
                c = self.carriers[sim.ids[agv]]
                c.task_id, c.state = task.task_id, "waiting"
        mover = follower if follower is not None else leader  # the leader of a pair waits in its bay
        self.carriers[sim.ids[mover]].state = "unparking"
        if follower is not None:
            run.follower_odo0_m = sim.odometer_m(follower)
            run.formation_row = {"pairing_id": f"F{len(self.formation_rows) + 1:04d}", "task_id": task.task_id,
                                 "leader_id": task.leader_id, "follower_id": task.follower_id, "start_s": round(t_s, 3),
                                 "formed_s": math.nan, "formed_distance_m": math.nan, "docked_s": math.nan, "failed": ""}
            self.formation_rows.append(run.formation_row)

    def _advance(self, sim: DirectorHost, run: _TaskRun, t_s: float) -> None:
        ops, tid = self.ops, run.task.task_id
        leader, follower = run.leader, run.follower
        if run.phase == "join":
            fc = self.carriers[sim.ids[follower]]
            if fc.state == "driving" and sim.arrived(follower) and sim.stopped(follower):
                sim.park_here(follower)
                run.phase, run.t_phase_s = "leader_out", t_s
            elif t_s - run.t_phase_s > self.formation_timeout_s and not run.formation_row["failed"]:
                run.formation_row["failed"] = f"follower did not reach its leader within {self.formation_timeout_s:g} s"
            return
        if run.phase == "leader_out":
            if sim.clear_to_unpark(leader, self.unpark_clearance_m, shield=follower):
                sim.unpark(leader)
                sim.couple(leader, follower)
                row = run.formation_row
                row["formed_s"] = round(t_s, 3)
                row["formed_distance_m"] = sim.odometer_m(follower) - run.follower_odo0_m
                self.carriers[sim.ids[follower]].state = "coupled"
                run.phase, run.t_phase_s = "to_pick", t_s
                self._send(sim, run, t_s)
            return
        if run.phase in ("to_pick", "to_drop"):
            if self.carriers[sim.ids[leader]].state != "driving":
                return
            if not run.docking_reported and sim.remaining_m(leader) <= self.approach_zone_m:
                # the final approach, as the baseline reports it (and the point's queue counts it)
                for agv in (leader, follower):
                    if agv is not None:
                        ops.carrier_state(t_s, sim.ids[agv], "docking")
                run.docking_reported = True
            if sim.arrived(leader):
                run.phase, run.t_phase_s = ("pick_settle" if run.phase == "to_pick" else "drop_settle"), t_s
                run.docking_reported = False
            return
        if run.phase in ("pick_settle", "drop_settle"):
            if sim.settled(leader, run.t_phase_s, t_s):
                leg = ops.current_leg(tid)
                sim.log_docking(leader, self._spots(sim).take(leg.point_id, tid), t_s)
                if run.phase == "pick_settle" and run.formation_row is not None:
                    run.formation_row["docked_s"] = round(t_s, 3)
                ops.carrier_docked(t_s, tid, leg.point_id)
                run.phase, run.t_phase_s = ("pick_wait" if run.phase == "pick_settle" else "drop_wait"), t_s
            return
        if run.phase in ("pick_wait", "drop_wait") and ops.leg_done(t_s, tid):
            self._spots(sim).release(tid)
            sim.park_here(leader)
            if ops.current_leg(tid) is not None:
                run.phase, run.t_phase_s = "to_drop", t_s
                self._send(sim, run, t_s)
                return
            ops.task_done(t_s, tid)
            if follower is not None:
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
                "formed": int(sum(not math.isnan(r["formed_s"]) for r in self.formation_rows)), **self.energy.totals()}


def slot_front_axle(slots, front_overhang_m: float) -> list[tuple[str, float]]:
    """Depot slots give the vehicle's front bumper position; the small AGV's control point is its
    front axle."""
    return [(edge, pos - front_overhang_m) for edge, pos in slots]


__all__ = ["OpsDirector", "FORMATION_COLUMNS", "slot_front_axle"]
