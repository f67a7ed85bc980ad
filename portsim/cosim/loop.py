"""The SUMO co-simulation: controller-driven small AGVs (lone or paired) on a terminal network.

Per SUMO step (0.1 s by default): `control_substeps` formation-control steps in numpy
(100 Hz by default, `portsim.cosim.fleet`), every AGV placed in SUMO with moveToXY at its front-bumper
pose (`portsim.sumo.bridge`), one SUMO step, then SUMO's collision list and our own body-outline
overlap check, the traffic layer (gap ahead, junction reservations: `portsim.cosim.traffic`), and a
*director* that decides where the AGVs go: `MissionDirector` (fixed units cycling through
handover points, this module) or the terminal-operations director (`portsim.terminal.dual_fleet`: jobs,
dispatch, pairing).

Everything SUMO-specific goes through `SumoBridge`; this module never imports libsumo.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from portsim.cosim.fleet import AgvFleet, FleetSettings
from portsim.util.errors import PortsimInputError
from portsim.core.geometry import body_overlaps, wrap_angle
from portsim.core.kinematics import AgvState
from portsim.network.net import HandoverPoint, lane_pose_at
from portsim.core.paths import speed_profile
from portsim.network.routes import RoutePath, approach_of, conflict_junctions, route_path, shortest_route
from portsim.sumo.bridge import SMALL_AGV, SumoBridge
from portsim.cosim.traffic import JunctionReservations, YieldSettings, body_samples, gap_ahead, speed_cap_from_gap

DOCKING_COLUMNS = ["docking_id", "fleet", "time_s", "point_id", "approach", "leader_id", "follower_id", "pos_err_m",
                   "heading_err_rad", "leader_pos_err_m", "leader_heading_err_rad", "follower_pos_err_m",
                   "follower_heading_err_rad", "gap_m", "gap_err_m", "within_tol"]
COLLISION_COLUMNS = ["time_s", "vehicle_a", "vehicle_b", "source", "detail"]


@dataclass(frozen=True)
class AgvGeometry:
    wheelbase_m: float = 5.0
    front_overhang_m: float = 0.6
    rear_overhang_m: float = 0.6
    width_m: float = 2.5

    @property
    def length_m(self) -> float:
        return self.wheelbase_m + self.front_overhang_m + self.rear_overhang_m


@dataclass(frozen=True)
class DrivingSettings:
    cruise_speed_mps: float = 6.0  # [m/s]
    accel_mps2: float = 1.0  # [m/s^2] of the reference profile
    decel_mps2: float = 0.5  # [m/s^2] braking to a handover point
    lateral_accel_mps2: float = 1.0  # [m/s^2] speed bound in curves


@dataclass(frozen=True)
class DockingSettings:
    pos_tol_m: float = 0.02
    heading_tol_rad: float = 0.035
    settle_speed_mps: float = 0.005  # [m/s] both AGVs slower than this: docked
    settle_timeout_s: float = 20.0  # [s] docked anyway after this long at the stop
    dwell_s: dict = field(default_factory=lambda: {"crane": 15.0, "block": 10.0})  # handover times [s]


@dataclass(frozen=True)
class UnitSpec:
    unit_id: str
    paired: bool
    start_edge: str
    start_pos_m: float  # [m] leader's front axle along the start lane
    missions: tuple[str, ...]  # handover point ids, visited in a cycle


@dataclass(frozen=True)
class CosimConfig:
    net_file: Path
    points: dict[str, HandoverPoint]
    units: tuple[UnitSpec, ...] = ()  # fixed units (mission mode)
    duration_s: float = 600.0
    sumo_step_s: float = 0.1
    control_substeps: int = 10
    seed: int = 1
    lane_interval_s: float = 10.0
    fcd_period_s: float = 1.0  # [s] SUMO FCD output interval
    geometry: AgvGeometry = AgvGeometry()
    fleet: FleetSettings = FleetSettings()
    driving: DrivingSettings = DrivingSettings()
    yielding: YieldSettings = YieldSettings()
    docking: DockingSettings = DockingSettings()
    workload: object = None  # portsim.terminal.workload.Workload: terminal operations instead of missions
    n_small_agvs: int = 0  # fleet sizes of the terminal-operations run
    n_single_agvs: int = 0


@dataclass
class CosimResult:
    dockings: pd.DataFrame
    lanes: pd.DataFrame
    collisions: pd.DataFrame
    wall_time_s: float = math.nan
    sim_time_s: float = math.nan
    stats: dict = field(default_factory=dict)
    emergency_stops: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=["time_s", "vehicle_id"]))
    road_area_m2s: float = 0.0  # [m^2 s] footprint of the AGVs on the road, integrated over time


@dataclass
class Drive:
    """A driver AGV's current trip."""

    route: RoutePath
    point: HandoverPoint | None
    s_stop_m: float
    approach: str
    t_start_s: float


def leader_stop_offset(paired: bool, g: AgvGeometry, spacing_m: float) -> float:
    """Leader front axle ahead of the container centre: half the 40 ft span for a pair, half the
    wheelbase for a lone AGV (20 ft centred on its body)."""
    return 0.5 * spacing_m if paired else 0.5 * g.wheelbase_m


class Cosimulation:
    """Small AGVs in SUMO. `agv_starts`: (vehicle id, edge, front-axle pos) per AGV; `couples`:
    (leader index, follower index) pairs formed at the start (the follower standing L_lvf behind
    its leader on the same lane)."""

    def __init__(self, config: CosimConfig, net, bridge: SumoBridge, director=None, agv_starts=None, couples=()):
        self.cfg = config
        self.net = net
        self.bridge = bridge
        self.conflicts = conflict_junctions(net)
        spacing = config.fleet.spacing_m
        if director is None:
            director = MissionDirector(config.units)
        self.director = director
        if agv_starts is None:
            agv_starts, couples = director.agv_layout(spacing, config.fleet.limits.wheelbase_m)
        self.ids = [a[0] for a in agv_starts]
        self.index = {vid: i for i, vid in enumerate(self.ids)}
        poses = []
        for _vid, edge, pos in agv_starts:
            poses.append(lane_pose_at(net.getEdge(edge).getLane(0), pos))
        pa = np.array(poses, dtype=float).reshape(-1, 3)
        self.fleet = AgvFleet(config.fleet, AgvState(pa[:, 0], pa[:, 1], pa[:, 2]))
        self.where = {i: (edge, pos) for i, (_v, edge, pos) in enumerate(agv_starts)}  # drivers at rest
        self.start_edges = [edge for _v, edge, _p in agv_starts]
        for leader, follower in couples:
            self.fleet.couple(leader, follower)
        self.drives: dict[int, Drive] = {}
        self.reservations = JunctionReservations()
        self.docking_rows: list[dict] = []
        self.lane_rows: list[dict] = []
        self.collision_rows: list[dict] = []
        self._seen_collisions: set[tuple] = set()
        self.lane_ids = [lane.getID() for e in net.getEdges(withInternal=False) for lane in e.getLanes()]
        self.extra_cap = np.full(len(self.ids), np.inf)  # [m/s] the director's own speed limits
        self.partner = np.full(len(self.ids), -1, dtype=int)  # joining follower -> its leader (not an obstacle)
        self.parked = np.zeros(len(self.ids), dtype=bool)  # off the road, out of SUMO
        for i in getattr(director, "parked_at_start", lambda: [])():
            self.parked[i] = True
        self._last_route: dict[int, RoutePath] = {}
        self.t_s = 0.0
        self.road_area_m2s = 0.0
        self.emergency_rows: list[dict] = []
        self._braking_hard = np.zeros(len(self.ids), dtype=bool)

    # ------------------------------------------------------------------ poses
    def front_bumpers(self):
        """(ids, x, y, heading, speed) of every AGV's front bumper."""
        g = self.cfg.geometry
        st = self.fleet.state
        reach = np.where(self.fleet.leader_of >= 0, g.wheelbase_m + g.front_overhang_m, g.front_overhang_m)
        return (self.ids, st.x_m + reach * np.cos(st.theta_rad), st.y_m + reach * np.sin(st.theta_rad),
                st.theta_rad, st.speed_mps)

    # ------------------------------------------------------------------ trips
    def route_to(self, agv: int, edge_id: str, stop_pos_m: float):
        """Route from the driver's resting place to `stop_pos_m` on `edge_id`: (route, s_start, s_stop)
        of its front axle, or None when there is no way."""
        edge, pos = self.where[agv]
        if edge == edge_id and stop_pos_m > pos + 1.0:
            edges = [edge]
        else:
            best = None
            for nxt in self.net.getEdge(edge).getOutgoing():
                try:
                    cand = [edge] + shortest_route(self.net, nxt.getID(), edge_id)
                except PortsimInputError:
                    continue
                length = sum(self.net.getEdge(e).getLength() for e in cand)
                if best is None or length < best[0]:
                    best = (length, cand)
            if best is None:
                return None
            edges = best[1]
        rp = route_path(self.net, edges, conflicts=self.conflicts, extend_m=20.0)
        return rp, pos, rp.edge_start_s_m[len(edges) - 1] + stop_pos_m

    def drive(self, agv: int, point: HandoverPoint | None, stop_offset_m: float, t_s: float,
              edge_id: str | None = None, pos_m: float | None = None) -> bool:
        """Send a driver (and its follower) to stop with its front axle `stop_offset_m` past the
        container centre of `point` (or at `pos_m` on `edge_id`). False when unreachable."""
        edge_id = point.edge_id if point is not None else edge_id
        stop_pos = (point.pos_m if point is not None else pos_m) + stop_offset_m
        routed = self.route_to(agv, edge_id, stop_pos)
        if routed is None:
            return False
        rp, s_start, s_stop = routed
        d = self.cfg.driving
        limits = self.cfg.fleet.limits
        profile = speed_profile(rp.path, s_stop, min(d.cruise_speed_mps, limits.speed_max_mps), d.accel_mps2,
                                d.decel_mps2, d.lateral_accel_mps2, speed_start_mps=0.0, s_start_m=s_start)
        self.fleet.assign_path(agv, rp.path, profile, s_start, s_stop)
        approach = approach_of(rp.path, s_stop - stop_offset_m)  # the box's centre stops offset behind
        self.drives[agv] = Drive(rp, point, s_stop, approach, t_s)
        return True

    def arrived(self, agv: int) -> bool:
        """The driver's reference has reached its stop (the AGVs may still be settling)."""
        f = self.fleet
        return agv in self.drives and f.s_vl[agv] >= self.drives[agv].s_stop_m - 1e-6 and f.v_vl[agv] == 0.0

    def settled(self, agv: int, since_s: float, t_s: float) -> bool:
        dk = self.cfg.docking
        return self.fleet.stopped(agv, dk.settle_speed_mps) or t_s - since_s >= dk.settle_timeout_s

    def park_here(self, agv: int) -> None:
        """End the driver's trip: it rests at its stop (and its follower behind it)."""
        drv = self.drives.pop(agv, None)
        if drv is not None:
            self.where[agv] = self._edge_pos(drv.route, drv.s_stop_m)
        self.reservations.release_all(agv)
        self.fleet.release(agv)

    @staticmethod
    def _edge_pos(route: RoutePath, s_m: float) -> tuple[str, float]:
        k = max(int(np.searchsorted(np.asarray(route.edge_start_s_m), s_m, side="right")) - 1, 0)
        return route.edges[k], s_m - route.edge_start_s_m[k]

    def remember_route(self, agv: int) -> None:
        """Keep the driver's current route (to place its follower when they split)."""
        if agv in self.drives:
            self._last_route[agv] = self.drives[agv].route

    def park(self, agv: int) -> None:
        """Take a resting AGV off the road: out of SUMO and of the traffic checks."""
        if not self.parked[agv]:
            self.bridge.remove_vehicle(self.ids[agv])
            self.parked[agv] = True

    def unpark(self, agv: int) -> None:
        """Put a parked AGV back on its lane (placed at its pose from the next step)."""
        if self.parked[agv]:
            self.bridge.add_vehicle(self.ids[agv], SMALL_AGV.type_id, [self.where[agv][0]], controlled=True)
            self.parked[agv] = False

    def place_follower_after_uncouple(self, leader: int, follower: int) -> None:
        """Where a follower rests once uncoupled: L_lvf - L behind its leader's front axle."""
        drv_edge, drv_pos = self.where[leader]
        back = self.cfg.fleet.spacing_m - self.cfg.fleet.limits.wheelbase_m
        route = self._last_route.get(leader)
        if route is not None:
            s_leader = route.edge_start_s_m[route.edges.index(drv_edge)] + drv_pos
            self.where[follower] = self._edge_pos(route, s_leader - back)
        else:
            self.where[follower] = (drv_edge, max(drv_pos - back, 0.0))

    # ------------------------------------------------------------------ docking
    def log_docking(self, agv: int, point: HandoverPoint, approach: str, t_s: float) -> dict:
        g, c = self.cfg.geometry, self.cfg
        st = self.fleet.state
        follower = self.fleet.follower_of(agv)
        spacing = c.fleet.spacing_m
        offset = leader_stop_offset(follower is not None, g, spacing)
        tgt_lx = point.x_m + offset * math.cos(point.heading_rad)
        tgt_ly = point.y_m + offset * math.sin(point.heading_rad)
        lx, ly, lth = float(st.x_m[agv]), float(st.y_m[agv]), float(st.theta_rad[agv])
        row = {"docking_id": len(self.docking_rows) + 1, "fleet": "dual",  # the small-AGV fleet (pairs and lone AGVs)
               "time_s": round(t_s, 3), "point_id": point.point_id, "approach": approach, "leader_id": self.ids[agv],
               "leader_pos_err_m": math.hypot(lx - tgt_lx, ly - tgt_ly),
               "leader_heading_err_rad": float(wrap_angle(lth - point.heading_rad))}
        if follower is not None:
            fx, fy, fth = float(st.x_m[follower]), float(st.y_m[follower]), float(st.theta_rad[follower])
            tgt_fx = point.x_m - (spacing - offset) * math.cos(point.heading_rad)
            tgt_fy = point.y_m - (spacing - offset) * math.sin(point.heading_rad)
            cx, cy = 0.5 * (lx + fx), 0.5 * (ly + fy)  # container centre: midway between the axles it rests on
            ch = math.atan2(ly - fy, lx - fx)
            gap = math.hypot(lx - fx, ly - fy) - 2.0 * (g.wheelbase_m + g.rear_overhang_m)  # between the bodies
            gap_nominal = spacing - 2.0 * (g.wheelbase_m + g.rear_overhang_m)
            row.update({"follower_id": self.ids[follower], "follower_pos_err_m": math.hypot(fx - tgt_fx, fy - tgt_fy),
                        "follower_heading_err_rad": float(wrap_angle(fth - point.heading_rad)), "gap_m": gap,
                        "gap_err_m": gap - gap_nominal})
        else:
            cx, cy, ch = lx - offset * math.cos(lth), ly - offset * math.sin(lth), lth
            row.update({"follower_id": "", "follower_pos_err_m": math.nan, "follower_heading_err_rad": math.nan,
                        "gap_m": math.nan, "gap_err_m": math.nan})
        row["pos_err_m"] = math.hypot(cx - point.x_m, cy - point.y_m)
        row["heading_err_rad"] = float(wrap_angle(ch - point.heading_rad))
        row["within_tol"] = bool(row["pos_err_m"] <= c.docking.pos_tol_m and abs(row["heading_err_rad"]) <= c.docking.heading_tol_rad)
        self.docking_rows.append(row)
        return row

    # ------------------------------------------------------------------ traffic
    def _update_traffic(self, xf, yf, hf) -> None:
        c, g, f = self.cfg, self.cfg.geometry, self.fleet
        n = len(self.ids)
        owner = np.where(f.leader_of >= 0, f.leader_of, np.arange(n))  # the driver each body belongs to
        owner = np.where(self.partner >= 0, self.partner, owner)  # a joining follower and its leader
        on_road = ~self.parked
        sx, sy, sv = body_samples(xf[on_road], yf[on_road], hf[on_road], np.full(int(on_road.sum()), g.length_m))
        s_owner = owner[np.flatnonzero(on_road)[sv]] if sv.size else sv
        s_front = f.s_vl + g.front_overhang_m
        drivers = f.leader_of < 0
        gap = gap_ahead(f.bank.lookup, s_front, np.full(n, 0.5 * g.width_m), sx, sy, np.full(sx.size, 0.5 * g.width_m),
                        s_owner, c.yielding, active=f.active & drivers & on_road, row_owner=owner)
        pair_len = c.fleet.spacing_m + g.front_overhang_m + g.rear_overhang_m
        for i, drv in self.drives.items():
            if not f.active[i]:
                continue
            unit_len = pair_len if f.follower_of(i) is not None else g.length_m
            stop = self.reservations.update(i, drv.route.junctions, s_front[i], s_front[i] - unit_len, c.yielding, gap[i])
            gap[i] = min(gap[i], stop + c.yielding.standstill_gap_m)
        f.speed_cap = np.minimum(speed_cap_from_gap(gap, c.yielding), self.extra_cap)

    # ------------------------------------------------------------------ main loop
    def _check_collisions(self, t_s: float, xf, yf, hf) -> None:
        ids = self.ids
        for (_t, a, b, kind) in self.bridge.collisions():
            key = ("sumo", *sorted((a, b)))
            if key not in self._seen_collisions:
                self._seen_collisions.add(key)
                self.collision_rows.append({"time_s": round(t_s, 3), "vehicle_a": a, "vehicle_b": b, "source": "sumo", "detail": kind})
        g = self.cfg.geometry
        on = np.flatnonzero(~self.parked)
        n = len(on)
        for a, b, clearance in body_overlaps(xf[on], yf[on], hf[on], np.full(n, g.length_m), np.full(n, g.width_m)):
            i, j = on[a], on[b]
            key = ("outline", *sorted((ids[i], ids[j])))
            if key not in self._seen_collisions:
                self._seen_collisions.add(key)
                self.collision_rows.append({"time_s": round(t_s, 3), "vehicle_a": ids[i], "vehicle_b": ids[j],
                                            "source": "outline", "detail": f"overlap {-clearance:.3f} m"})

    def _place(self, xf, yf, hf, vf) -> None:
        if self.parked.any():
            on = np.flatnonzero(~self.parked)
            if on.size:
                self.bridge.place([self.ids[i] for i in on], xf[on], yf[on], hf[on], speed_mps=vf[on])
        else:
            self.bridge.place(self.ids, xf, yf, hf, speed_mps=vf)

    def run(self, progress=None, record_poses: list | None = None) -> CosimResult:
        """Run to the configured duration. `record_poses`, if a list, gets (x, y, heading, speed)
        arrays of every placement (the benchmark replays them without control)."""
        import time

        c = self.cfg
        wall0 = time.perf_counter()
        ids, xf, yf, hf, vf = self.front_bumpers()
        for k, (vid, edge) in enumerate(zip(ids, self.start_edges)):
            if not self.parked[k]:
                self.bridge.add_vehicle(vid, SMALL_AGV.type_id, [edge], controlled=True)
        self._place(xf, yf, hf, vf)
        self.bridge.step()
        n_steps = int(round(c.duration_s / c.sumo_step_s))
        next_lane_t = 0.0
        self.t_s = 0.0
        self.director.update(self, 0.0)
        for k in range(n_steps):
            for _ in range(c.control_substeps):
                self.fleet.step()
            ids, xf, yf, hf, vf = self.front_bumpers()
            self._place(xf, yf, hf, vf)
            if record_poses is not None:
                record_poses.append((xf, yf, hf, vf))
            self.bridge.step()
            t_s = self.t_s = (k + 1) * c.sumo_step_s
            on_road = ~self.parked
            self.road_area_m2s += float(on_road.sum()) * c.geometry.length_m * c.geometry.width_m * c.sumo_step_s
            hard = self.fleet.hard_brake.copy()  # one event per episode of hard braking for traffic
            for i in np.flatnonzero(hard & ~self._braking_hard):
                self.emergency_rows.append({"time_s": round(t_s, 3), "vehicle_id": self.ids[i]})
            self._braking_hard = hard
            self.fleet.hard_brake[:] = False
            self._check_collisions(t_s, xf, yf, hf)
            self._update_traffic(xf, yf, hf)
            self.director.update(self, t_s)
            if t_s + 1e-9 >= next_lane_t:
                occ = self.bridge.lane_occupancy(self.lane_ids)
                for lane_id in self.lane_ids:
                    self.lane_rows.append({"time_s": round(t_s, 3), "lane_id": lane_id, "occupancy": occ[lane_id]})
                next_lane_t += c.lane_interval_s
            if progress is not None:
                progress.update(c.sumo_step_s)
        wall = time.perf_counter() - wall0
        return CosimResult(pd.DataFrame(self.docking_rows, columns=DOCKING_COLUMNS),
                           pd.DataFrame(self.lane_rows, columns=["time_s", "lane_id", "occupancy"]),
                           pd.DataFrame(self.collision_rows, columns=COLLISION_COLUMNS), wall, self.t_s,
                           stats=self.director.stats() if hasattr(self.director, "stats") else {},
                           emergency_stops=pd.DataFrame(self.emergency_rows, columns=["time_s", "vehicle_id"]),
                           road_area_m2s=self.road_area_m2s)


@dataclass
class _Unit:
    spec: UnitSpec
    agv: int  # its driver AGV
    state: str = "idle"  # idle | driving | settling | dwelling | finished
    mission_k: int = 0
    target: HandoverPoint | None = None
    t_state_s: float = 0.0


class MissionDirector:
    """Fixed units (lone AGVs and pairs coupled at the start) cycling through their handover
    points: drive, settle and log the docking, dwell for the handover time, next point."""

    def __init__(self, units):
        self.specs = tuple(units)
        self.units: list[_Unit] = []

    def agv_layout(self, spacing_m: float, wheelbase_m: float = 5.0):
        starts, couples = [], []
        for spec in self.specs:
            lead = len(starts)
            starts.append((f"{spec.unit_id}.L" if spec.paired else spec.unit_id, spec.start_edge, spec.start_pos_m))
            self.units.append(_Unit(spec, lead))
            if spec.paired:
                # the follower's front axle L_lvf - L behind the leader's; coupling moves its
                # control point to its rear axle, L_lvf behind the leader's front axle
                starts.append((f"{spec.unit_id}.F", spec.start_edge, spec.start_pos_m - spacing_m + wheelbase_m))
                couples.append((lead, len(starts) - 1))
        return starts, couples

    def _start(self, sim: Cosimulation, unit: _Unit, t_s: float) -> None:
        spec = unit.spec
        if not spec.missions:
            unit.state = "finished"
            return
        point = sim.cfg.points[spec.missions[unit.mission_k % len(spec.missions)]]
        unit.mission_k += 1
        paired = sim.fleet.follower_of(unit.agv) is not None
        offset = leader_stop_offset(paired, sim.cfg.geometry, sim.cfg.fleet.spacing_m)
        if unit.target is point or not sim.drive(unit.agv, point, offset, t_s):
            unit.state = "finished"  # already there, or no way on (a dead end)
            sim.fleet.release(unit.agv)
            return
        unit.target = point
        unit.state, unit.t_state_s = "driving", t_s

    def update(self, sim: Cosimulation, t_s: float) -> None:
        for unit in self.units:
            if unit.state == "idle":
                self._start(sim, unit, t_s)
            elif unit.state == "driving":
                if sim.arrived(unit.agv):
                    unit.state, unit.t_state_s = "settling", t_s
            elif unit.state == "settling":
                if sim.settled(unit.agv, unit.t_state_s, t_s):
                    sim.log_docking(unit.agv, unit.target, sim.drives[unit.agv].approach, t_s)
                    unit.state, unit.t_state_s = "dwelling", t_s
            elif unit.state == "dwelling":
                if t_s - unit.t_state_s >= sim.cfg.docking.dwell_s[unit.target.kind]:
                    sim.remember_route(unit.agv)
                    sim.park_here(unit.agv)
                    self._start(sim, unit, t_s)
