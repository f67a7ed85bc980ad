"""The baseline fleet: conventional single 15 m x 3 m AGVs driven by SUMO itself.

Each AGV is a SUMO vehicle of type `SINGLE_AGV` added with `controlled=False`: SUMO's
car-following model (Krauss), right of way and junction model drive it; portsim only gives it
routes and stops. Jobs, crane timers and dispatch are `portsim.terminal.ops.TerminalOps` (fleet
"single"), the same object the small-AGV co-simulation uses, on the same job list.

Design choices
--------------
* **Routes.** A leg's route is the shortest edge path (sumolib) from the edge the AGV is on to
  the leg's edge; when the point lies behind it on its own edge (or too close ahead to brake),
  the AGV goes round the loop. Set with `vehicle.setRoute`.
* **Handover stops.** A SUMO stop on the point's lane with the vehicle's front at
  `pos_m + length/2`, so the AGV's centre, where its container's centre sits (one 40/45 ft, or
  the common centre of two 20 ft), is at the point's `pos_m`; stop window 0.5 m
  (`stop_window_m`), unlimited duration. Docked = `vehicle.isStopped`; the AGV is released with
  `vehicle.resume` after `ops.leg_done`, with its next route and stop already set.
* **Idle AGVs** park *off the road* with SUMO's parking flag (stop `parking=true` on a plain
  lane, no parkingArea needed): they do not block the lane, do not collide and do not count in
  lane occupancy while parked. Each AGV has a depot slot: slots are generated every
  `slot_spacing_m` (20 m) along the longest edges that hold no handover point, round-robin over
  those edges, deterministic (`depot_slots`). AGVs start parked at their slots; an AGV whose
  task ends with no job to take drives back to its slot. Parked AGVs and AGVs on their way home
  (on a normal edge) are offered to the dispatcher.
* **Docking accuracy: the AGV docks like a vehicle.** SUMO's stop placement is exact by
  construction, so it is not reported as a measurement. When SUMO reports the stop reached, its
  placement error (container centre = vehicle centre against the point, heading against the
  point's) is the start of the AGV's own final approach over the last `approach.approach_m`,
  simulated by `portsim.core.approach.final_approach` with the scenario's controller, limits,
  localisation noise, delay and weather (`[noise]`), seeded with the run's seed and the docking's
  number. The row gets the TRUE final errors of that approach; all rows of a run are simulated in
  one vectorised call at its end (each docking has its own noise stream, so this changes no
  number). The SUMO vehicle stays where SUMO stopped it (the difference is centimetres). Rows in
  `cosim.recorder.DOCKING_COLUMNS`, fleet "single", follower fields empty; leader_* = the front
  bumper against its stop pose. Approach (straight / turning) as in the co-simulation: heading
  swing of the route over the last 60 m before the point.
* **Emergency stops.** From the AGVs' own speeds every step, by the same rule as the small AGVs
  (`portsim.core.safety`: braking beyond 4 m/s^2 over a step, one event per episode).
* **Faults** (`portsim.cosim.faults`). From the fault's start the AGV is held by
  `SumoBridge.set_speed` on a ramp down from its speed at `decel_mps2` to 0 (SUMO's own safe
  speed may brake it harder, never softer), and handed back to SUMO when the fault ends; SUMO's
  car-following makes the vehicles behind it wait. It is not dispatched and does not leave a
  handover point while in a fault. On the way to a leg with no box on board, a fault longer than
  `reassign_after_s` gives its task to another idle AGV (`TerminalOps.reassign`); the repaired
  AGV then goes to the nearest free bay like any free one.
* **Junction guard** (`_guard_junctions`). SUMO sets no foe relation between the branches of a
  diverge (eclipse-sumo/sumo#2974) and takes a merge's conflict point as if the lanes met at
  right angles (#3155): a 15 m AGV runs into one that stands in the junction on the other branch
  (its tail where the branches part or join, or its tail back in the junction it has just left).
  Seen on terminal_a at the yard road's diverges into the blocks (`:yin2`, `:yin4`) and the
  bypass's merge into the east lane (`:e_bypass`). An AGV that would enter a branch within its
  braking distance + `GUARD_MARGIN_M` while a vehicle stands (below `GUARD_STANDING_MPS`) with
  its body on a rival branch (`network.routes.rival_branches`: same lane in or same lane out)
  is held before it (`SumoBridge.set_speed` 0: SUMO brakes it at its own deceleration) and
  handed back when that branch is clear (`junction_holds` in the run's stats).
* **Collisions** from `simulation.getCollisions` (bridge options: warn, junctions checked,
  physical contact only), one row per vehicle pair as in the co-simulation.
* **Road area** [m^2 s]: sum over steps of length x width x step of every AGV not parked (AGVs
  parked off-road occupy no road).
* **Carrier states**: the ops sets empty / loaded / waiting / handover / idle; the loop reports
  "docking" when the AGV is within `approach_zone_m` of its stop on the stop's edge (queued
  behind a docked AGV counts: that is the handover point's queue).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from portsim.core.approach import ApproachSettings, final_approach
from portsim.core.controllers import make_controller
from portsim.core.kinematics import ActuatorLimits
from portsim.core.noise import NoiseConfig
from portsim.cosim.faults import FaultSettings, FaultSpec, active_faults
from portsim.cosim.recorder import FleetResult, Recorder
from portsim.util.errors import PortsimInputError
from portsim.core.geometry import wrap_angle
from portsim.network.net import HandoverPoint
from portsim.network.routes import Router, approach_of, conflict_junctions, junction_branches, rival_branches, route_path
from portsim.sumo.bridge import SINGLE_AGV, SumoBridge, VehicleTypeSpec
from portsim.terminal.energy import CONTAINER_MASS_KG, SINGLE_AGV_ENERGY, EnergyMeter, EnergySpec
from portsim.terminal.ops import Task, TerminalOps
from portsim.terminal.spots import BufferBays, SpotBook, StandstillMeter



@dataclass(frozen=True)
class BaselineConfig:
    net_file: Path
    points: Mapping[str, HandoverPoint]
    n_agvs: int
    duration_s: float = 3600.0
    sumo_step_s: float = 0.1
    lane_interval_s: float = 10.0
    vehicle: VehicleTypeSpec = SINGLE_AGV
    id_prefix: str = "S"
    pos_tol_m: float = 0.02  # docking tolerance, as for the small AGVs
    heading_tol_rad: float = 0.035
    stop_window_m: float = 0.5  # [m] SUMO stop reached anywhere in [end - window, end]
    approach_zone_m: float = 40.0  # [m] before the stop: "docking" (and in the point's queue)
    slot_spacing_m: float = 20.0  # [m] between depot slots
    slot_margin_m: float = 10.0  # [m] free at both ends of a depot edge
    depot_edges: tuple[str, ...] | None = None  # None: generated from the longest point-free edges
    bays: tuple[tuple[str, float], ...] | None = None  # buffer bays (edge, front pos); None: depot slots
    stop_when_done: bool = False  # end as soon as every job is done (default: run duration_s)
    energy: EnergySpec = SINGLE_AGV_ENERGY
    container_mass_kg: Mapping[int, float] = field(default_factory=lambda: dict(CONTAINER_MASS_KG))
    faults: tuple[FaultSpec, ...] = ()
    fault_settings: FaultSettings = FaultSettings()
    # the final approach (docking) under the AGV's own control: the scenario's controller and limits
    controller: str = "smc"
    gains: tuple = ()  # ((name, value), ...)
    limits: ActuatorLimits = ActuatorLimits()
    noise: NoiseConfig = NoiseConfig()
    seed: int = 0  # the run's seed (each docking draws from (seed, stream, docking number))
    approach: ApproachSettings = ApproachSettings()


def baseline_carrier_ids(n_agvs: int, prefix: str = "S") -> list[str]:
    """The vehicle ids `run_baseline` uses: S01, S02, ... (build the TerminalOps with these)."""
    if n_agvs < 1:
        raise PortsimInputError(f"single fleet: n_agvs must be >= 1 (got {n_agvs})")
    width = max(2, len(str(n_agvs)))
    return [f"{prefix}{i + 1:0{width}d}" for i in range(n_agvs)]


def depot_slots(net, points: Mapping[str, HandoverPoint], n: int, vehicle_length_m: float, spacing_m: float = 20.0,
                margin_m: float = 10.0, edges: Sequence[str] | None = None, fleet: str = "single") -> list[tuple[str, float]]:
    """n parking slots (edge id, front position [m]): along `edges` (default: every normal edge
    without a handover point, longest first, ties by id), every `spacing_m`, `margin_m` free at
    both ends, taken round-robin over the edges so the fleet is spread out."""
    if edges is None:
        busy = {p.edge_id for p in points.values()}
        cand = [e for e in net.getEdges(withInternal=False) if e.getID() not in busy]
        cand.sort(key=lambda e: (-e.getLength(), e.getID()))
        edges = [e.getID() for e in cand]
    per_edge: list[list[tuple[str, float]]] = []
    for eid in edges:
        length = net.getEdge(eid).getLength()
        pos = margin_m + vehicle_length_m
        row = []
        while pos <= length - margin_m + 1e-9:
            row.append((eid, round(pos, 3)))
            pos += spacing_m
        if row:
            per_edge.append(row)
    slots: list[tuple[str, float]] = []
    k = 0
    while len(slots) < n and any(k < len(r) for r in per_edge):
        slots += [r[k] for r in per_edge if k < len(r)]
        k += 1
    if len(slots) < n:
        raise PortsimInputError(f"{fleet} fleet: {n} AGVs do not fit in the depot ({len(slots)} slots of "
                                f"{spacing_m:g} m on {len(per_edge)} edges)")
    return slots[:n]


GUARD_STANDING_MPS = 1.0  # [m/s] slower than this on a branch: standing in the junction
GUARD_MARGIN_M = 3.0  # [m] held this far beyond its braking distance before the junction
GUARD_HOLD_WINDOW_M = 30.0  # [m] a held AGV stays held while it is this near (it stopped short)


@dataclass
class _Agv:
    veh_id: str
    home: tuple[str, float]
    state: str = "to_depot"  # to_depot | parked | to_leg | docked | free | faulted
    task_id: str | None = None
    stop_edge: str = ""
    stop_end_m: float = 0.0
    point: HandoverPoint | None = None
    approach: str = ""
    docking_reported: bool = False
    fault_since_s: float | None = None  # [s] start of its current fault
    fault_speed_mps: float = 0.0  # [m/s] its speed when the fault began


class Baseline:
    def __init__(self, config: BaselineConfig, net, ops: TerminalOps, bridge: SumoBridge):
        self.cfg, self.net, self.ops, self.bridge = config, net, ops, bridge
        ids = baseline_carrier_ids(config.n_agvs, config.id_prefix)
        if tuple(ids) != tuple(ops.carrier_ids):
            raise ValueError(f"TerminalOps carriers {ops.carrier_ids} are not the baseline's {tuple(ids)} "
                             "(use baseline_carrier_ids)")
        if ops.fleet != "single":
            raise ValueError("the baseline runs the 'single' fleet")
        L = config.vehicle.length_m
        for p in config.points.values():
            lane_len = net.getEdge(p.edge_id).getLane(p.lane_index).getLength()
            if p.pos_m + 0.5 * L > lane_len or p.pos_m + 0.5 * L - config.stop_window_m < 0:
                raise PortsimInputError(f"handover point {p.point_id!r}: a {L:g} m AGV centred at {p.pos_m:g} m "
                                        f"does not fit on lane {p.lane_id} ({lane_len:.1f} m)")
        bays = list(config.bays) if config.bays else depot_slots(
            net, config.points, config.n_agvs, L, config.slot_spacing_m, config.slot_margin_m, config.depot_edges)
        self.buffer = BufferBays(bays, "single", config.n_agvs)
        self.spots = SpotBook(config.points)
        self.agvs = [_Agv(v, slot) for v, slot in zip(ids, self.buffer.assign_in_order(ids))]
        self.by_id = {a.veh_id: a for a in self.agvs}
        self.conflicts = conflict_junctions(net)
        self.lane_ids = [lane.getID() for e in net.getEdges(withInternal=False) for lane in e.getLanes()]
        self.router = Router.for_points(net, config.points.values())
        branches = junction_branches(net)
        self._rivals = rival_branches(branches)
        self._branch_of_internal = {ln: k for k, br in enumerate(branches) for ln in br.internal_lanes}
        self._branches_into: dict[str, list[int]] = {}
        for k, br in enumerate(branches):
            self._branches_into.setdefault(br.target_lane, []).append(k)
        self._lane_len = {ln.getID(): ln.getLength() for e in net.getEdges(withInternal=True) for ln in e.getLanes()}
        self._held: set[str] = set()  # held before a junction by the guard
        self.junction_holds = 0  # times an AGV was held
        self.recorder = Recorder("single", self.lane_ids, config.lane_interval_s, config.sumo_step_s)
        unknown = sorted({f.agv_id for f in config.faults} - set(ids))
        if unknown:
            raise ValueError(f"fault on {unknown[0]!r}: no such single AGV")
        self.energy = EnergyMeter(config.energy, len(self.agvs))
        self.standstill = StandstillMeter(len(self.agvs), ids=[a.veh_id for a in self.agvs])
        self._approaches: list[tuple[dict, tuple[float, float, float]]] = []  # (docking row, SUMO's placement error)

    # ------------------------------------------------------------------ routing
    def _route(self, road: str, pos_m: float, speed_mps: float, to_edge: str, to_pos_m: float):
        """(edge list from `road` to `to_edge`, route length [m]) for a vehicle at `pos_m` with
        `speed_mps`: straight on when the target is beyond its braking distance on the same edge,
        else round (`Router`)."""
        brake_m = speed_mps * speed_mps / (2.0 * self.cfg.vehicle.decel_mps2) + 1.0
        routed = self.router.route(road, pos_m, to_edge, to_pos_m, min_ahead_m=brake_m)
        if routed is None:
            raise PortsimInputError(f"no route from edge {road!r} to edge {to_edge!r}")
        return routed

    def _stop_of(self, point: HandoverPoint) -> float:
        return point.pos_m + 0.5 * self.cfg.vehicle.length_m

    def distance(self, veh_id: str, point_id: str) -> float:
        """Route length [m] from the AGV's front to its stop at the point (the dispatcher's metric);
        0 when it stands at a spot of that station already (it is served there without moving,
        `_send_to_leg`)."""
        if self._at_station(self.by_id[veh_id], point_id):
            return 0.0
        road, _lane, pos = self.bridge.vehicle_lane_position(veh_id)
        for spot in self.spots.spots.get(point_id, ()):  # just leaving it: SUMO stops it there again at once
            q = self.spots.points[spot]
            if road == q.edge_id and abs(pos - self._stop_of(q)) <= self.cfg.stop_window_m:
                return 0.0
        speed = float(self.bridge.speeds([veh_id])[0])
        to_spot = self._spot_distance_fn(road, pos, speed)
        return to_spot(self.spots.nearest(point_id, to_spot))  # the spot `_send_to_leg` would take

    def _spot_distance_fn(self, road: str, pos_m: float, speed_mps: float):
        """point -> route length [m] from there to its stop (`SpotBook.nearest` / `take`)."""
        return lambda p: self._route(road, pos_m, speed_mps, p.edge_id, self._stop_of(p))[1]

    def point_distance(self, a: str, b: str) -> float:
        """Route length [m] from one point's stop to another's (leg ordering of 2 x 20 ft)."""
        pa, pb = self.spots.first(a), self.spots.first(b)
        return self._route(pa.edge_id, self._stop_of(pa), 0.0, pb.edge_id, self._stop_of(pb))[1]

    def _onward_m(self, edge: str, pos_m: float, station: str) -> float:
        """Route length [m] from a buffer bay (front bumper at `pos_m`) to a station's first stop."""
        p = self.spots.first(station)
        return self._route(edge, pos_m, 0.0, p.edge_id, self._stop_of(p))[1]

    # ------------------------------------------------------------------ commands
    def _send(self, agv: _Agv, edge: str, end_pos_m: float, parking: bool, lane_index: int = 0) -> list[str]:
        b = self.bridge
        road, _lane, pos = b.vehicle_lane_position(agv.veh_id)
        speed = float(b.speeds([agv.veh_id])[0])
        stopped = b.is_stopped(agv.veh_id)
        if not stopped:
            b.clear_next_stop(agv.veh_id)
        edges, _ = self._route(road, pos, 0.0 if stopped else speed, edge, end_pos_m)
        b.set_route(agv.veh_id, edges)
        start = None if parking else end_pos_m - self.cfg.stop_window_m
        b.set_stop(agv.veh_id, edge, end_pos_m, lane_index, parking=parking, start_pos_m=start)
        if stopped:
            b.resume(agv.veh_id)
        return edges

    @staticmethod
    def _at_station(agv: _Agv, station: str) -> bool:
        """The AGV stands at a spot of the station (its last leg ended there)."""
        return agv.state in ("free", "docked") and agv.point is not None and agv.point.station_id == station

    def _send_to_leg(self, t_s: float, agv: _Agv, task: Task) -> None:
        leg = self.ops.current_leg(task.task_id)
        self.buffer.release(agv.veh_id)
        if self._at_station(agv, leg.point_id):
            # already standing at this point (e.g. a load drop-off then a discharge pick-up at the
            # same crane): docked again at once, without moving and without a new docking row
            agv.state, agv.task_id = "docked", task.task_id
            self.ops.carrier_docked(t_s, task.task_id, leg.point_id)
            return
        road, _lane, pos = self.bridge.vehicle_lane_position(agv.veh_id)
        to_spot = None if not road or road.startswith(":") else self._spot_distance_fn(road, pos, float(self.bridge.speeds([agv.veh_id])[0]))
        p = self.spots.take(leg.point_id, task.task_id, to_spot)
        end = self._stop_of(p)
        edges = self._send(agv, p.edge_id, end, parking=False, lane_index=p.lane_index)
        agv.state, agv.task_id, agv.point = "to_leg", task.task_id, p
        agv.stop_edge, agv.stop_end_m, agv.docking_reported = p.edge_id, end, False
        agv.approach = self._approach(edges, p)

    def _approach(self, edges: list[str], p: HandoverPoint) -> str:
        rp = route_path(self.net, edges, lane_index=p.lane_index, conflicts=self.conflicts)
        return approach_of(rp.path, rp.edge_start_s_m[len(edges) - 1] + p.pos_m)

    def _log_docking(self, t_s: float, agv: _Agv) -> None:
        """Log the docking; its errors come from the final approach (`_dock_approaches`)."""
        p = agv.point
        L = self.cfg.vehicle.length_m
        fx, fy, fh = (float(a[0]) for a in self.bridge.positions([agv.veh_id]))
        dx, dy = fx - 0.5 * L * math.cos(fh) - p.x_m, fy - 0.5 * L * math.sin(fh) - p.y_m
        ch, sh = math.cos(p.heading_rad), math.sin(p.heading_rad)
        placed = (ch * dx + sh * dy, -sh * dx + ch * dy, float(wrap_angle(fh - p.heading_rad)))  # along, lateral, heading
        row = self.recorder.docking({
            "time_s": round(t_s, 3), "point_id": p.point_id,
            "approach": agv.approach, "leader_id": agv.veh_id, "follower_id": "", "pos_err_m": math.nan,
            "heading_err_rad": math.nan, "leader_pos_err_m": math.nan, "leader_heading_err_rad": math.nan,
            "follower_pos_err_m": math.nan, "follower_heading_err_rad": math.nan, "gap_m": math.nan,
            "gap_err_m": math.nan, "within_tol": False})
        self._approaches.append((row, placed))

    def _dock_approaches(self) -> None:
        """The final approach of every docking of the run, in one vectorised call: the rows get the
        true errors of the container centre (the control point) and the front bumper."""
        if not self._approaches:
            return
        c = self.cfg
        ctrl = make_controller(c.controller, dict(c.gains), c.limits, c.approach.dt_s, c.noise.delay_s)
        rows = [r for r, _ in self._approaches]
        out = final_approach(ctrl, c.limits.as_array(), c.noise, c.seed, [r["docking_id"] for r in rows],
                             np.array([e for _, e in self._approaches]), c.approach)
        half = 0.5 * c.vehicle.length_m
        for j, row in enumerate(rows):
            x, y, th = float(out["x_m"][j]), float(out["y_m"][j]), float(out["theta_rad"][j])
            pos_err, head_err = math.hypot(x, y), float(wrap_angle(th))
            row.update({"pos_err_m": pos_err, "heading_err_rad": head_err,
                        "leader_pos_err_m": math.hypot(x + half * math.cos(th) - half, y + half * math.sin(th)),
                        "leader_heading_err_rad": head_err,
                        "within_tol": bool(pos_err <= c.pos_tol_m and abs(head_err) <= c.heading_tol_rad)})
        self._approaches.clear()

    # ------------------------------------------------------------------ per step
    def _read_safety(self, t_s: float) -> None:
        self.recorder.sumo_collisions(t_s, self.bridge.collisions())

    def _update_faults(self, t_s: float, speeds: dict[str, float]) -> None:
        """Faults that begin or end now (logged); a faulty AGV's speed ramp."""
        if not self.cfg.faults:
            return
        now = active_faults(self.cfg.faults, t_s)
        b, log, a = self.bridge, self.recorder.faults, self.cfg.fault_settings.decel_mps2
        for agv in self.agvs:
            vid = agv.veh_id
            on_road = bool(b.vehicle_lane_position(vid)[0]) and agv.state != "parked"
            if vid in now and agv.fault_since_s is None:
                agv.fault_since_s, agv.fault_speed_mps = t_s, speeds[vid]
                where = b.vehicle_lane_position(vid)[0] if on_road else "buffer"
                fx, fy, _ = b.positions([vid]) if b.vehicle_lane_position(vid)[0] else ([math.nan], [math.nan], None)
                log.begin(vid, t_s, where, fx[0], fy[0], agv.task_id or "")
            elif vid not in now and agv.fault_since_s is not None:
                agv.fault_since_s = None
                log.end(vid, t_s)
                if b.vehicle_lane_position(vid)[0]:
                    b.set_speed(vid, -1.0)  # back to SUMO's car-following
                if agv.state == "faulted":
                    agv.state = "free"
                continue
            if agv.fault_since_s is not None and b.vehicle_lane_position(vid)[0]:
                b.set_speed(vid, max(agv.fault_speed_mps - a * (t_s - agv.fault_since_s), 0.0))

    def _reassign_faulty(self, t_s: float, speeds: dict[str, float]) -> None:
        """An AGV on its way to a leg with no box on board, in a fault for `reassign_after_s`:
        its task goes to another idle AGV."""
        for agv in self.agvs:
            if agv.fault_since_s is None or agv.state != "to_leg" or t_s - agv.fault_since_s < self.cfg.fault_settings.reassign_after_s:
                continue
            if speeds[agv.veh_id] > 1e-3 or not self.ops.can_reassign(agv.task_id):
                continue
            task = self.ops.reassign(t_s, agv.task_id, self._idle(), self.distance)
            if task is None:
                continue
            self.recorder.faults.reassigned(agv.veh_id)
            agv.state, agv.task_id, agv.point = "faulted", None, None
            self._send_to_leg(t_s, self.by_id[task.leader_id], task)

    def _update_agvs(self, t_s: float) -> None:
        b, ops = self.bridge, self.ops
        for agv in self.agvs:
            vid = agv.veh_id
            if agv.state == "to_leg":
                if b.is_stopped(vid):
                    agv.state = "docked"
                    self._log_docking(t_s, agv)
                    ops.carrier_docked(t_s, agv.task_id, agv.point.station_id)
                elif not agv.docking_reported:
                    road, _lane, pos = b.vehicle_lane_position(vid)
                    if road == agv.stop_edge and 0.0 <= agv.stop_end_m - pos <= self.cfg.approach_zone_m:
                        agv.docking_reported = True
                        ops.carrier_state(t_s, vid, "docking")
            elif agv.state == "docked":
                if agv.fault_since_s is None and ops.leg_done(t_s, agv.task_id):
                    self.spots.release(agv.task_id)
                    task = ops.task(agv.task_id)
                    if ops.current_leg(agv.task_id) is not None:
                        self._send_to_leg(t_s, agv, task)
                    else:
                        ops.task_done(t_s, agv.task_id)
                        agv.state, agv.task_id = "free", None
            elif agv.state == "to_depot":
                if b.is_stopped(vid):
                    agv.state = "parked"

    def _idle(self) -> list[str]:
        """AGVs the dispatcher may send: parked, free or on their way home (on a normal edge), in service."""
        idle = []
        for agv in self.agvs:
            if not self.bridge.vehicle_lane_position(agv.veh_id)[0] or agv.fault_since_s is not None:
                continue  # not inserted yet (SUMO inserts a bay's second row once the first has parked), or in a fault
            if agv.state in ("parked", "free"):
                idle.append(agv.veh_id)
            elif agv.state == "to_depot" and not self.bridge.vehicle_lane_position(agv.veh_id)[0].startswith(":"):
                idle.append(agv.veh_id)
        return idle

    def _dispatch_distance(self, veh_id: str, point_id: str) -> float:
        """The dispatcher's route length [m]: from where an idle AGV is, or, for one about to
        finish its task (soon-free), from the station of its last leg."""
        task_id = self.ops.carrier_task(veh_id)
        if task_id is not None:
            return self.point_distance(self.ops.task(task_id).legs[-1].point_id, point_id)
        return self.distance(veh_id, point_id)

    def _drive_left_s(self, agv: _Agv) -> float | None:
        """[s] to its stop at the fleet's `travel_s` (None inside a junction or not yet on a lane,
        leaving its bay: no route from there)."""
        road, _lane, pos = self.bridge.vehicle_lane_position(agv.veh_id)
        if not road or road.startswith(":"):
            return None
        speed = float(self.bridge.speeds([agv.veh_id])[0])
        return self.ops.travel_s(self._route(road, pos, speed, agv.stop_edge, agv.stop_end_m)[1])

    def _next_branch(self, veh_id: str, lane: str, pos_m: float) -> tuple[int | None, float]:
        """The junction branch the AGV enters next and its distance [m] to it (None, inf: none
        within its next two links)."""
        d = self._lane_len.get(lane, 0.0) - pos_m
        for to_lane, via in self.bridge.next_links(veh_id):
            if via:
                return self._branch_of_internal.get(via), d
            d += self._lane_len.get(to_lane, 0.0)  # out of a junction onto a (short) lane first
        return None, math.inf

    def _guard_junctions(self, speeds: dict[str, float]) -> None:
        """Hold AGVs before a junction branch while a rival branch has a standing body on it (the
        module docstring, "Junction guard")."""
        b, length_m = self.bridge, self.cfg.vehicle.length_m
        on_road = []
        for a in self.agvs:
            if a.state == "parked":
                continue
            road, idx, pos = b.vehicle_lane_position(a.veh_id)
            if road:
                on_road.append((a, f"{road}_{idx}", pos))
        standing: dict[int, set[str]] = {}
        for a, lane, pos in on_road:
            if speeds[a.veh_id] >= GUARD_STANDING_MPS:
                continue
            keys = [self._branch_of_internal[lane]] if lane in self._branch_of_internal else []
            if pos < length_m:  # its tail still back in the junction it came through
                keys += self._branches_into.get(lane, [])
            for k in keys:
                standing.setdefault(k, set()).add(a.veh_id)
        for a, lane, pos in on_road:
            vid = a.veh_id
            if a.fault_since_s is not None or a.state == "docked":
                self._held.discard(vid)  # the fault ramp / the stop owns its speed
                continue
            hold = False
            k, dist_m = self._next_branch(vid, lane, pos)
            if k is not None:
                v = speeds[vid]
                reach_m = GUARD_HOLD_WINDOW_M if vid in self._held else v * v / (2.0 * self.cfg.vehicle.decel_mps2) + GUARD_MARGIN_M
                hold = dist_m <= reach_m and any(other != vid for r in self._rivals[k] for other in standing.get(r, ()))
            if hold and vid not in self._held:
                b.set_speed(vid, 0.0)
                self._held.add(vid)
                self.junction_holds += 1
            elif not hold and vid in self._held:
                b.set_speed(vid, -1.0)
                self._held.discard(vid)

    def _soon_free(self, t_s: float, drive_left_s: Mapping[str, float | None]) -> dict[str, float]:
        """AGVs on their task's last leg -> seconds until they are free (`TerminalOps.free_in_s`;
        the rest of the drive, `drive_left_s` of the AGVs on their way, `_drive_left_s`)."""
        out = {}
        for agv in self.agvs:
            if agv.task_id is None or agv.state not in ("to_leg", "docked") or agv.fault_since_s is not None:
                continue
            if self.ops.current_leg(agv.task_id) is not self.ops.task(agv.task_id).legs[-1]:
                continue
            arrive_s = drive_left_s[agv.veh_id] if agv.state == "to_leg" else 0.0
            if arrive_s is None:
                continue  # inside a junction: no route from there, offered again a step later
            out[agv.veh_id] = self.ops.free_in_s(t_s, agv.veh_id, arrive_s)
        return out

    def _dispatch(self, t_s: float) -> None:
        idle = self._idle()
        if idle and self.ops.pending():
            left = {a.veh_id: self._drive_left_s(a) for a in self.agvs
                    if a.task_id is not None and a.state == "to_leg" and a.fault_since_s is None}
            for vid, left_s in left.items():  # the cranes' ready estimates with the AGVs on their way
                if left_s is not None:
                    self.ops.revise_eta(t_s, self.by_id[vid].task_id, left_s)
            soon = self._soon_free(t_s, left) if self.ops.policy.uses_soon_free else None
            for task in self.ops.dispatch(t_s, idle, self._dispatch_distance, soon_free=soon):
                self._send_to_leg(t_s, self.by_id[task.leader_id], task)
        for agv in self.agvs:
            if agv.state == "free" and agv.fault_since_s is None:  # no work: the bay nearest to it and its next work
                road, _lane, pos = self.bridge.vehicle_lane_position(agv.veh_id)
                agv.home = self.buffer.nearest_free(agv.veh_id, lambda e, p: self._route(road, pos, 0.0, e, p)[1],
                                                    self.ops.next_pickups(), self._onward_m)
                self._send(agv, agv.home[0], agv.home[1], parking=True)
                agv.state = "to_depot"

    def run(self, progress=None) -> FleetResult:
        c, b = self.cfg, self.bridge
        wall0 = time.perf_counter()
        if self.ops.point_distance_fn is None:
            self.ops.point_distance_fn = self.point_distance
        for agv in self.agvs:
            edge, pos = agv.home
            b.add_vehicle(agv.veh_id, c.vehicle.type_id, [edge], depart_pos_m=pos, controlled=False)
            b.set_stop(agv.veh_id, edge, pos, parking=True)
        b.step()
        footprint = c.vehicle.length_m * c.vehicle.width_m * c.sumo_step_s
        n_steps = int(round(c.duration_s / c.sumo_step_s))
        rec = self.recorder
        t_s = 0.0
        self.ops.step(t_s)
        self._dispatch(t_s)
        ids = [a.veh_id for a in self.agvs]
        rec.speeds(t_s, np.zeros(len(ids)))
        for k in range(n_steps):
            b.step()
            t_s = (k + 1) * c.sumo_step_s
            self._read_safety(t_s)
            speeds = b.speeds_on_road(ids)
            rec.speeds(t_s, speeds)
            by_id = dict(zip(ids, speeds))
            self._update_faults(t_s, by_id)
            self.ops.step(t_s)
            self._reassign_faulty(t_s, by_id)
            self._update_agvs(t_s)
            self._guard_junctions(by_id)
            self._dispatch(t_s)
            self.energy.step(speeds, [self.ops.carrier_payload_kg(v, c.container_mass_kg) for v in ids],
                             [self.ops.on_duty(v) for v in ids], c.sumo_step_s)
            self.standstill.step(t_s, speeds, [a.state == "parked" for a in self.agvs])
            rec.road_area(sum(1 for a in self.agvs if a.state != "parked"), footprint)
            if rec.lanes_due(t_s):
                rec.lanes(t_s, b.lane_occupancy(self.lane_ids))
            if progress is not None:
                progress.update(c.sumo_step_s)
            if c.stop_when_done and self.ops.all_done():
                break
        self._dock_approaches()
        return rec.result(t_s, time.perf_counter() - wall0, ids=ids, stats=
                          {"n_agvs": c.n_agvs, "depot": [list(a.home) for a in self.agvs], "all_done": self.ops.all_done(),
                           "junction_holds": self.junction_holds,
                           **self.standstill.totals(), **self.energy.totals()})


def run_baseline(config: BaselineConfig, net, ops: TerminalOps, bridge: SumoBridge, progress=None) -> FleetResult:
    """Run the single 15 m AGV fleet on `ops`' jobs in a running `bridge` (its own SUMO run on
    `config.net_file`; the bridge must know `config.vehicle`'s type, SINGLE_AGV by default).
    `ops` must be a TerminalOps(fleet="single", carrier_ids=baseline_carrier_ids(n_agvs)); its
    frames (jobs, cranes, carriers, queues) hold the job log afterwards."""
    return Baseline(config, net, ops, bridge).run(progress=progress)
