"""The SUMO co-simulation: controller-driven small AGVs (lone or paired) on a terminal network.

Per SUMO step (0.1 s by default): `control_substeps` formation-control steps in numpy
(100 Hz by default, `portsim.fleet`), every AGV placed in SUMO with moveToXY at its front-bumper
pose (`portsim.sumo_bridge`), one SUMO step, then SUMO's collision list and our own body-outline
overlap check, the traffic layer (gap ahead, junction reservations: `portsim.traffic`), and the
units' state machine (drive -> settle at the handover point -> dwell -> next mission).

Everything SUMO-specific goes through `SumoBridge`; this module never imports libsumo.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from portsim.fleet import FleetFormation, FleetSettings
from portsim.errors import PortsimInputError
from portsim.geometry import body_overlaps, wrap_angle
from portsim.kinematics import AgvState
from portsim.network import HandoverPoint, lane_pose_at
from portsim.paths import speed_profile
from portsim.routes import RoutePath, conflict_junctions, route_path, shortest_route
from portsim.sumo_bridge import SMALL_AGV, SumoBridge
from portsim.traffic import JunctionReservations, YieldSettings, body_samples, gap_ahead, speed_cap_from_gap

DOCKING_COLUMNS = ["docking_id", "fleet", "time_s", "point_id", "approach", "leader_id", "follower_id", "pos_err_m",
                   "heading_err_rad", "leader_pos_err_m", "leader_heading_err_rad", "follower_pos_err_m",
                   "follower_heading_err_rad", "gap_m", "gap_err_m", "within_tol"]
COLLISION_COLUMNS = ["time_s", "vehicle_a", "vehicle_b", "source", "detail"]
TURNING_HEADING_CHANGE_RAD = 0.5  # [rad] over the last `APPROACH_WINDOW_M`: a turning approach
APPROACH_WINDOW_M = 60.0  # [m] before the container centre's target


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
    units: tuple[UnitSpec, ...]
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


@dataclass
class CosimResult:
    dockings: pd.DataFrame
    lanes: pd.DataFrame
    collisions: pd.DataFrame
    wall_time_s: float = math.nan
    sim_time_s: float = math.nan
    stats: dict = field(default_factory=dict)


@dataclass
class _Unit:
    spec: UnitSpec
    index: int
    state: str = "idle"  # idle | driving | settling | dwelling | finished
    edge: str = ""
    pos_m: float = 0.0  # leader's front axle on `edge`
    mission_k: int = 0
    route: RoutePath | None = None
    target: HandoverPoint | None = None
    s_stop_m: float = 0.0
    t_state_s: float = 0.0  # when the current state began
    approach: str = ""


def _leader_stop_offset(paired: bool, g: AgvGeometry, spacing_m: float) -> float:
    """Leader front axle ahead of the container centre: half the 40 ft span for a pair, half the
    wheelbase for a lone AGV (20 ft centred on its body)."""
    return 0.5 * spacing_m if paired else 0.5 * g.wheelbase_m


class Cosimulation:
    def __init__(self, config: CosimConfig, net, bridge: SumoBridge):
        self.cfg = config
        self.net = net
        self.bridge = bridge
        self.conflicts = conflict_junctions(net)
        self.units = [_Unit(spec, i, edge=spec.start_edge, pos_m=spec.start_pos_m) for i, spec in enumerate(config.units)]
        g = config.geometry
        paired = np.array([u.paired for u in config.units], dtype=bool)
        lead, foll = [], []
        spacing = config.fleet.spacing_m
        for spec in config.units:
            lane = net.getEdge(spec.start_edge).getLane(0)
            x, y, h = lane_pose_at(lane, spec.start_pos_m)
            lead.append((x, y, h))
            if spec.paired:
                foll.append(lane_pose_at(lane, spec.start_pos_m - spacing))
        la = np.array(lead, dtype=float).reshape(-1, 3)
        fa = np.array(foll, dtype=float).reshape(-1, 3)
        self.fleet = FleetFormation(config.fleet, paired, AgvState(la[:, 0], la[:, 1], la[:, 2]),
                                    AgvState(fa[:, 0], fa[:, 1], fa[:, 2]))
        self.reservations = JunctionReservations()
        # SUMO vehicle ids: leaders (or lone AGVs) then followers
        self.leader_ids = [f"{u.unit_id}.L" if u.paired else u.unit_id for u in config.units]
        self.follower_ids = [f"{u.unit_id}.F" for u in config.units if u.paired]
        self.docking_rows: list[dict] = []
        self.lane_rows: list[dict] = []
        self.collision_rows: list[dict] = []
        self._seen_collisions: set[tuple] = set()
        self.lane_ids = [lane.getID() for e in net.getEdges(withInternal=False) for lane in e.getLanes()]

    # ------------------------------------------------------------------ poses
    def front_bumpers(self):
        """(ids, x, y, heading) of every AGV's front bumper."""
        g = self.cfg.geometry
        L, F = self.fleet.leader, self.fleet.follower
        xl = L.x_m + g.front_overhang_m * np.cos(L.theta_rad)
        yl = L.y_m + g.front_overhang_m * np.sin(L.theta_rad)
        reach = g.wheelbase_m + g.front_overhang_m
        xf = F.x_m + reach * np.cos(F.theta_rad)
        yf = F.y_m + reach * np.sin(F.theta_rad)
        return (self.leader_ids + self.follower_ids, np.concatenate([xl, xf]), np.concatenate([yl, yf]),
                np.concatenate([L.theta_rad, F.theta_rad]), np.concatenate([L.speed_mps, F.speed_mps]))

    # ------------------------------------------------------------------ missions
    def _route_to(self, unit: _Unit, point: HandoverPoint) -> tuple[RoutePath, float, float]:
        """Route from the unit's edge to the point; (route, s_start, s_stop) of the leader."""
        offset = _leader_stop_offset(unit.spec.paired, self.cfg.geometry, self.cfg.fleet.spacing_m)
        stop_pos = point.pos_m + offset
        if unit.edge == point.edge_id and stop_pos > unit.pos_m + 1.0:
            edges = [unit.edge]
        else:
            best = None
            for nxt in self.net.getEdge(unit.edge).getOutgoing():
                try:
                    cand = [unit.edge] + shortest_route(self.net, nxt.getID(), point.edge_id)
                except PortsimInputError:
                    continue
                length = sum(self.net.getEdge(e).getLength() for e in cand)
                if best is None or length < best[0]:
                    best = (length, cand)
            if best is None:
                return None
            edges = best[1]
        rp = route_path(self.net, edges, conflicts=self.conflicts, extend_m=20.0)
        s_start = unit.pos_m
        s_stop = rp.edge_start_s_m[len(edges) - 1] + stop_pos
        return rp, s_start, s_stop

    def _start_mission(self, unit: _Unit, t_s: float) -> None:
        spec = unit.spec
        if not spec.missions:
            unit.state = "idle"
            return
        point = self.cfg.points[spec.missions[unit.mission_k % len(spec.missions)]]
        unit.mission_k += 1
        routed = None if (unit.target is point) else self._route_to(unit, point)
        if routed is None:  # already there, or no way on (a dead end): the unit is done
            unit.state = "finished"
            self.fleet.release(unit.index)
            return
        rp, s_start, s_stop = routed
        d = self.cfg.driving
        limits = self.cfg.fleet.limits
        profile = speed_profile(rp.path, s_stop, min(d.cruise_speed_mps, limits.speed_max_mps), d.accel_mps2,
                                d.decel_mps2, d.lateral_accel_mps2, speed_start_mps=0.0, s_start_m=s_start)
        self.fleet.assign_path(unit.index, rp.path, profile, s_start, s_stop)
        unit.route, unit.target, unit.s_stop_m = rp, point, s_stop
        unit.state, unit.t_state_s = "driving", t_s
        # the approach: how much the path turns over the last APPROACH_WINDOW_M before the box's centre
        s_box = s_stop - _leader_stop_offset(spec.paired, self.cfg.geometry, self.cfg.fleet.spacing_m)
        w = (rp.path.s_m >= max(s_box - APPROACH_WINDOW_M, 0.0)) & (rp.path.s_m <= s_box)
        swing = float(np.ptp(rp.path.heading_rad[w])) if w.sum() > 1 else 0.0
        unit.approach = "turning" if swing > TURNING_HEADING_CHANGE_RAD else "straight"

    # ------------------------------------------------------------------ docking
    def _log_docking(self, unit: _Unit, t_s: float) -> None:
        g, c = self.cfg.geometry, self.cfg
        p = unit.target
        i = unit.index
        L = self.fleet.leader
        spacing = c.fleet.spacing_m
        offset = _leader_stop_offset(unit.spec.paired, g, spacing)
        tgt_lx = p.x_m + offset * math.cos(p.heading_rad)
        tgt_ly = p.y_m + offset * math.sin(p.heading_rad)
        lx, ly, lth = float(L.x_m[i]), float(L.y_m[i]), float(L.theta_rad[i])
        row = {"docking_id": len(self.docking_rows) + 1, "fleet": "dual",  # the small-AGV fleet (pairs and lone AGVs)
               "time_s": round(t_s, 3), "point_id": p.point_id, "approach": unit.approach, "leader_id": self.leader_ids[i],
               "leader_pos_err_m": math.hypot(lx - tgt_lx, ly - tgt_ly),
               "leader_heading_err_rad": float(wrap_angle(lth - p.heading_rad))}
        if unit.spec.paired:
            k = int(np.flatnonzero(self.fleet.pair_units == i)[0])
            F = self.fleet.follower
            fx, fy, fth = float(F.x_m[k]), float(F.y_m[k]), float(F.theta_rad[k])
            tgt_fx = p.x_m - (spacing - offset) * math.cos(p.heading_rad)
            tgt_fy = p.y_m - (spacing - offset) * math.sin(p.heading_rad)
            cx, cy = 0.5 * (lx + fx), 0.5 * (ly + fy)  # container centre: midway between the axles it rests on
            ch = math.atan2(ly - fy, lx - fx)
            dist = math.hypot(lx - fx, ly - fy)
            gap = dist - 2.0 * (g.wheelbase_m + g.rear_overhang_m)  # between the bodies
            gap_nominal = spacing - 2.0 * (g.wheelbase_m + g.rear_overhang_m)
            row.update({"follower_id": self.follower_ids[k], "follower_pos_err_m": math.hypot(fx - tgt_fx, fy - tgt_fy),
                        "follower_heading_err_rad": float(wrap_angle(fth - p.heading_rad)), "gap_m": gap,
                        "gap_err_m": gap - gap_nominal})
        else:
            cx = lx - offset * math.cos(lth)
            cy = ly - offset * math.sin(lth)
            ch = lth
            row.update({"follower_id": "", "follower_pos_err_m": math.nan, "follower_heading_err_rad": math.nan,
                        "gap_m": math.nan, "gap_err_m": math.nan})
        row["pos_err_m"] = math.hypot(cx - p.x_m, cy - p.y_m)
        row["heading_err_rad"] = float(wrap_angle(ch - p.heading_rad))
        row["within_tol"] = bool(row["pos_err_m"] <= c.docking.pos_tol_m and abs(row["heading_err_rad"]) <= c.docking.heading_tol_rad)
        self.docking_rows.append(row)

    def _update_units(self, t_s: float) -> None:
        f = self.fleet
        for unit in self.units:
            i = unit.index
            if unit.state == "idle":
                self._start_mission(unit, t_s)
            elif unit.state == "driving":
                if f.s_vl[i] >= unit.s_stop_m - 1e-6 and f.v_vl[i] == 0.0:
                    unit.state, unit.t_state_s = "settling", t_s
            elif unit.state == "settling":
                speeds = [abs(f.leader.speed_mps[i])]
                if unit.spec.paired:
                    k = int(np.flatnonzero(f.pair_units == i)[0])
                    speeds.append(abs(f.follower.speed_mps[k]))
                if max(speeds) < self.cfg.docking.settle_speed_mps or t_s - unit.t_state_s >= self.cfg.docking.settle_timeout_s:
                    self._log_docking(unit, t_s)
                    unit.state, unit.t_state_s = "dwelling", t_s
            elif unit.state == "dwelling":
                if t_s - unit.t_state_s >= self.cfg.docking.dwell_s[unit.target.kind]:
                    # the leader now stands on the target edge at its stop position
                    unit.edge = unit.route.edges[-1]
                    unit.pos_m = unit.s_stop_m - unit.route.edge_start_s_m[-1]
                    unit.state = "idle"
                    self._start_mission(unit, t_s)

    # ------------------------------------------------------------------ traffic
    def _update_traffic(self, ids, xf, yf, hf) -> None:
        c, g, f = self.cfg, self.cfg.geometry, self.fleet
        n_lead = len(self.leader_ids)
        owner = np.concatenate([np.arange(n_lead), f.pair_units])  # unit of each vehicle
        lengths = np.full(len(ids), g.length_m)
        sx, sy, sv = body_samples(xf, yf, hf, lengths)
        s_owner = owner[sv]
        half_w = np.full(f.n, 0.5 * g.width_m)
        s_front = f.s_vl + g.front_overhang_m
        gap = gap_ahead(f.bank.lookup, s_front, half_w, sx, sy, np.full(sx.size, 0.5 * g.width_m), s_owner,
                        c.yielding, active=f.active)
        # front bumper of the leader to the rear bumper of the follower (or of the lone AGV)
        unit_len = np.where(f.paired, c.fleet.spacing_m + g.front_overhang_m + g.rear_overhang_m, g.length_m)
        for unit in self.units:
            i = unit.index
            if unit.route is None or not f.active[i]:
                continue
            s_rear = s_front[i] - unit_len[i]
            stop = self.reservations.update(i, unit.route.junctions, s_front[i], s_rear, c.yielding)
            gap[i] = min(gap[i], stop + c.yielding.standstill_gap_m)
        f.speed_cap = speed_cap_from_gap(gap, c.yielding)

    # ------------------------------------------------------------------ main loop
    def _check_collisions(self, t_s: float, ids, xf, yf, hf) -> None:
        for (_t, a, b, kind) in self.bridge.collisions():
            key = ("sumo", *sorted((a, b)))
            if key not in self._seen_collisions:
                self._seen_collisions.add(key)
                self.collision_rows.append({"time_s": round(t_s, 3), "vehicle_a": a, "vehicle_b": b, "source": "sumo", "detail": kind})
        g = self.cfg.geometry
        n = len(ids)
        for i, j, clearance in body_overlaps(xf, yf, hf, np.full(n, g.length_m), np.full(n, g.width_m)):
            key = ("outline", *sorted((ids[i], ids[j])))
            if key not in self._seen_collisions:
                self._seen_collisions.add(key)
                self.collision_rows.append({"time_s": round(t_s, 3), "vehicle_a": ids[i], "vehicle_b": ids[j],
                                            "source": "outline", "detail": f"overlap {-clearance:.3f} m"})

    def run(self, progress=None, record_poses: list | None = None) -> CosimResult:
        """Run to the configured duration. `record_poses`, if a list, gets (x, y, heading, speed)
        arrays of every placement (the benchmark replays them without control)."""
        import time

        c = self.cfg
        wall0 = time.perf_counter()
        ids, xf, yf, hf, vf = self.front_bumpers()
        for vid, spec_edge in zip(ids, [u.start_edge for u in c.units] + [u.start_edge for u in c.units if u.paired]):
            self.bridge.add_vehicle(vid, SMALL_AGV.type_id, [spec_edge], controlled=True)
        self.bridge.place(ids, xf, yf, hf, speed_mps=vf)
        self.bridge.step()
        t_s = 0.0
        n_steps = int(round(c.duration_s / c.sumo_step_s))
        next_lane_t = 0.0
        self._update_units(t_s)
        for k in range(n_steps):
            for _ in range(c.control_substeps):
                self.fleet.step()
            ids, xf, yf, hf, vf = self.front_bumpers()
            self.bridge.place(ids, xf, yf, hf, speed_mps=vf)
            if record_poses is not None:
                record_poses.append((xf, yf, hf, vf))
            self.bridge.step()
            t_s = (k + 1) * c.sumo_step_s
            self._check_collisions(t_s, ids, xf, yf, hf)
            self._update_traffic(ids, xf, yf, hf)
            self._update_units(t_s)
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
                           pd.DataFrame(self.collision_rows, columns=COLLISION_COLUMNS), wall, t_s)
