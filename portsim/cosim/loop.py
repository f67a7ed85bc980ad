"""The SUMO co-simulation: controller-driven small AGVs (lone or paired) on a terminal network.

Per SUMO step (0.1 s by default): `control_substeps` formation-control steps in one compiled call
(100 Hz by default, `portsim.cosim.fleet`), every AGV placed in SUMO with moveToXY at its front-bumper
pose (`portsim.sumo.bridge`), one SUMO step, then SUMO's collision list and our own body-outline
overlap check, the traffic layer (gap ahead, junction reservations: `portsim.cosim.traffic`), and a
*director* that decides where the AGVs go: `MissionDirector` (fixed units cycling through
handover points, this module) or the terminal-operations director (`portsim.terminal.dual_fleet`: jobs,
dispatch, pairing).

Everything SUMO-specific goes through `SumoBridge`; this module never imports libsumo.
"""
from __future__ import annotations

import bisect

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from portsim.cosim.fleet import AgvFleet, FleetSettings
from portsim.core.docking import docking_errors, leader_stop_offset, within_tolerance
from portsim.core.geometry import BodyGeometry
from portsim.core.kinematics import AgvState
from portsim.network.net import HandoverPoint, lane_pose_at
from portsim.core.paths import profile_time_s, speed_bound, speed_profile
from portsim.cosim.director import Director
from portsim.cosim.faults import FaultSettings, FaultSpec, active_faults, braking_distance_m
from portsim.cosim.recorder import FleetResult, Recorder
from portsim.network.routes import Router, RoutePath, approach_of, conflict_junctions, route_path
from portsim.network.clearance import entry_setbacks
from portsim.network.zones import network_lanes
from portsim.sumo.bridge import SumoBridge
from portsim.core.vehicle import SMALL_AGV, VehicleType
from portsim.util import signals
from portsim.cosim.traffic import (CompiledJunctionReservations, JunctionReservations, YieldSettings, body_overlaps,
                                   braking_cap_mps, traffic_caps)



@dataclass(frozen=True)
class DrivingSettings:
    cruise_speed_mps: float = 6.0  # [m/s]
    accel_mps2: float = 1.0  # [m/s^2] of the reference profile
    decel_mps2: float = 0.5  # [m/s^2] braking to a handover point
    lateral_accel_mps2: float = 1.0  # [m/s^2] speed bound in curves
    yaw_accel_radps2: float = np.inf  # [rad/s^2] speed bound where the curvature changes (v^2 |dkappa/ds|)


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
class FleetVariant:
    """Another fleet of the same scenario (the 15 m AGVs beside the small ones): its vehicle, its
    control settings (limits with its wheelbase and steering) and its driving envelope."""

    vehicle: VehicleType
    fleet: FleetSettings
    driving: DrivingSettings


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
    vehicle: VehicleType = SMALL_AGV  # the fleet's AGV: body, SUMO type; its fleet names the run
    fleet: FleetSettings = FleetSettings()
    driving: DrivingSettings = DrivingSettings()
    yielding: YieldSettings = YieldSettings()
    docking: DockingSettings = DockingSettings()
    faults: tuple[tuple[str, FaultSpec], ...] = ()  # (fleet "dual" / "single", fault) of a terminal scenario
    fault_settings: FaultSettings = FaultSettings()
    variants: tuple[FleetVariant, ...] = ()  # the scenario's other fleets (`of_fleet`)

    def of_fleet(self, name: str) -> "CosimConfig":
        """This scenario's configuration for the fleet `name` ("dual" / "single"): its vehicle,
        control settings and driving envelope; everything else (network, work, seed, docking,
        yielding, faults) is the scenario's, the same for every fleet."""
        if name == self.fleet_name:
            return self
        for v in self.variants:
            if v.vehicle.fleet == name:
                others = tuple(o for o in self.variants if o is not v)
                return replace(self, vehicle=v.vehicle, fleet=v.fleet, driving=v.driving,
                               variants=others + (FleetVariant(self.vehicle, self.fleet, self.driving),))
        raise ValueError(f"the scenario has no {name!r} fleet")

    @property
    def geometry(self) -> BodyGeometry:
        return self.vehicle.body

    @property
    def fleet_name(self) -> str:
        return self.vehicle.fleet

    def faults_of(self, fleet: str) -> tuple[FaultSpec, ...]:
        return tuple(f for fl, f in self.faults if fl == fleet)


@dataclass
class Drive:
    """A driver AGV's current trip."""

    route: RoutePath
    point: HandoverPoint | None
    s_stop_m: float
    approach: str
    t_start_s: float


ROUTE_MIN_AHEAD_M = 1.0  # [m] a target less than this ahead on the same edge is reached by going round


def route_distance_m(router: Router, edge: str, pos_m: float, point: HandoverPoint, stop_offset_m: float) -> float:
    """Dispatch distance of a resting small AGV's front axle to its stop at `point` [m]."""
    routed = router.route(edge, pos_m, point.edge_id, point.pos_m + stop_offset_m, min_ahead_m=ROUTE_MIN_AHEAD_M)
    return math.inf if routed is None else routed[1]


class Cosimulation:
    """Small AGVs in SUMO. `agv_starts`: (vehicle id, edge, front-axle pos) per AGV; `couples`:
    (leader index, follower index) pairs formed at the start (the follower standing L_lvf behind
    its leader on the same lane)."""

    def __init__(self, config: CosimConfig, net, bridge: SumoBridge, director: Director | None = None,
                 agv_starts=None, couples=(), router: Router | None = None):
        self.cfg = config
        self.net = net
        self.bridge = bridge
        self.conflicts = conflict_junctions(net)
        # where this fleet's units wait for a junction: clear of the bodies turning through it
        g, y = config.geometry, config.yielding
        bodies = [(g.front_overhang_m, g.wheelbase_m + g.rear_overhang_m)]  # a driver: its front axle on the path
        if not config.vehicle.carries_40ft:  # pairs: a follower, its rear axle on the path
            bodies.append((g.wheelbase_m + g.front_overhang_m, g.rear_overhang_m))
        self._span_shifts: dict[tuple[str, ...], tuple[float, ...]] = {}  # route -> each span's move back [m]
        self.entry_setbacks_m = entry_setbacks(net, self.conflicts, bodies, g.width_m, y.corridor_margin_m, y.stop_line_m)
        self.router = router if router is not None else Router.for_points(net, config.points.values())
        spacing = config.fleet.spacing_m
        if director is None:
            director = MissionDirector(config.units, config.docking.dwell_s)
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
        self._driving = None  # (drivers in the trips' order, their routes' junction spans): `_trips`, cleared with every change of drives
        self.reservations = (CompiledJunctionReservations(len(self.ids), self.conflicts) if config.fleet.backend == "kernel"
                             else JunctionReservations())
        self.lane_ids = list(network_lanes(net, str(config.net_file))[1])  # every lane, junctions included (zones.py)
        self.recorder = Recorder(config.fleet_name, self.lane_ids, config.lane_interval_s, config.sumo_step_s)
        self.faults = config.faults_of(config.fleet_name)
        unknown = sorted({f.agv_id for f in self.faults} - set(self.ids))
        if unknown:
            raise ValueError(f"fault on {unknown[0]!r}: no such AGV in the {config.fleet_name} fleet")
        self.fault_since_s_ = np.full(len(self.ids), np.nan)  # [s] start of each AGV's current fault
        self.fault_stop_m = np.full(len(self.ids), np.nan)  # [m] where a faulty unit's virtual leader stops
        self.extra_cap = np.full(len(self.ids), np.inf)  # [m/s] the director's own speed limits
        self.hold_cap_mps = np.full(len(self.ids), np.inf)  # [m/s] each driver's traffic cap (gap or junction) now
        self.hold_junction = np.zeros(len(self.ids), dtype=bool)  # that cap is a junction's stop line
        self._stops_m = np.full(len(self.ids), np.inf)  # [m] front to the stop line of a held junction
        self.partner = np.full(len(self.ids), -1, dtype=int)  # joining follower -> its leader (not an obstacle)
        self.parked = np.zeros(len(self.ids), dtype=bool)  # off the road, out of SUMO
        self._on_road_key, self._on_road_cache = None, None  # `_on_road`
        for i in director.parked_at_start():
            self.parked[i] = True
        self._body_length_m = np.full(len(self.ids), config.geometry.length_m)  # [m] per body, for the overlap check
        self._body_width_m = np.full(len(self.ids), config.geometry.width_m)  # [m]
        self._last_route: dict[int, RoutePath] = {}
        self._dist_cache: dict[tuple[str, float, str], float] = {}
        self._time_cache: dict[tuple[str, float, str, float, bool], float] = {}
        self._row_cache: dict[tuple, np.ndarray] = {}  # `dispatch_distances_m` rows
        self._paths: dict[tuple[str, ...], tuple[RoutePath, np.ndarray]] = {}  # `_route_path`
        self.t_s = 0.0

    # ------------------------------------------------------------------ the director's view (DirectorHost)
    @property
    def points(self) -> dict[str, HandoverPoint]:
        return self.cfg.points

    @property
    def geometry(self) -> BodyGeometry:
        return self.cfg.geometry

    @property
    def spacing_m(self) -> float:
        return self.cfg.fleet.spacing_m

    def dispatch_distance_m(self, agv: int, point_id: str, stop_offset_m: float = 0.0) -> float:
        """Route length from a resting driver's front axle to its stop at the point (front axle
        `stop_offset_m` past the container centre) [m] (`Router`), cached."""
        edge, pos = self.where[agv]
        key = (edge, round(pos, 1), point_id, stop_offset_m)
        if key not in self._dist_cache:
            self._dist_cache[key] = route_distance_m(self.router, edge, pos, self.cfg.points[point_id], stop_offset_m)
        return self._dist_cache[key]

    def dispatch_distances_m(self, agv: int, stop_offset_m: float, columns) -> np.ndarray:
        """[m] `dispatch_distance_m` to every point, in the order of `points`, kept per resting
        place (a dispatch round gathers its matrix from these rows): the entries at `columns`
        (indices into `points`) are filled, the others may be nan. Filled through
        `dispatch_distance_m` when first asked for, so its cache sees the same calls as when the
        round asked point by point."""
        edge, pos = self.where[agv]
        key = (edge, round(pos, 1), stop_offset_m)
        row = self._row_cache.get(key)
        if row is None:
            row = self._row_cache[key] = np.full(len(self.cfg.points), np.nan)
        missing = [k for k in columns if row[k] != row[k]]
        if missing:
            ids = list(self.cfg.points)
            for k in missing:
                row[k] = self.dispatch_distance_m(agv, ids[k], stop_offset_m)
        return row

    def resting_at(self, agv: int) -> tuple[str, float]:
        """(edge, front-axle position [m]) where the driver last came to rest: every estimate
        from where it stands (`dispatch_distance_m`, `drive_time_to_s`, ...) is made from here."""
        return self.where[agv]

    def stop_distances_m(self, stops: tuple[tuple[str, float], ...]) -> np.ndarray:
        """[m] `route_m` from every stop (edge, position) to every other: the router's table,
        computed once per set of stops."""
        return self.router.distance_table(stops, min_ahead_m=ROUTE_MIN_AHEAD_M)

    def distance_to_m(self, agv: int, edge_id: str, pos_m: float) -> float:
        """Route length from a resting driver's front axle to `pos_m` on `edge_id` [m] (inf: no way)."""
        return self.route_m(*self.where[agv], edge_id, pos_m)

    def drive_time_s(self, from_edge: str, from_pos_m: float, to_edge: str, to_pos_m: float,
                     paired: bool = False) -> float:
        """Seconds a driver resting at `from_pos_m` on `from_edge` needs to stop at `to_pos_m` on
        `to_edge` by the reference speed profile `drive` would give it (curves, acceleration and
        braking; not traffic); inf: no way. Cached: AGVs rest at few places (spots, bays)."""
        key = (from_edge, round(from_pos_m, 1), to_edge, round(to_pos_m, 1), paired)
        if key not in self._time_cache:
            routed = self.router.route(from_edge, from_pos_m, to_edge, to_pos_m, min_ahead_m=ROUTE_MIN_AHEAD_M)
            if routed is None:
                self._time_cache[key] = math.inf
            else:
                edges = routed[0]
                rp, bound = self._route_path(edges)
                s_stop = rp.edge_start_s_m[len(edges) - 1] + to_pos_m
                self._time_cache[key] = profile_time_s(rp.path.s_m, self._profile(rp, from_pos_m, s_stop, paired, bound))
        return self._time_cache[key]

    def drive_time_to_s(self, agv: int, edge_id: str, pos_m: float) -> float:
        """`drive_time_s` from where the driver rests (as a pair when it leads one)."""
        return self.drive_time_s(*self.where[agv], edge_id, pos_m, paired=self.fleet.follower_of(agv) is not None)

    def route_m(self, from_edge: str, from_pos_m: float, to_edge: str, to_pos_m: float) -> float:
        """Route length from one lane position to another [m] (inf: no way), as a resting AGV drives it."""
        routed = self.router.route(from_edge, from_pos_m, to_edge, to_pos_m, min_ahead_m=ROUTE_MIN_AHEAD_M)
        return math.inf if routed is None else routed[1]

    def stands_in_way(self, agv: int, edge_id: str, pos_m: float, other: int, margin_m: float) -> bool:
        """The resting AGV `other` stands on the stretch that `agv` would drive from where it rests
        to `pos_m` on `edge_id`: its control point ahead of agv's start and at most `margin_m`
        beyond the stop (its body reaches back that far)."""
        edge, pos = self.where[agv]
        routed = self.router.route(edge, pos, edge_id, pos_m, min_ahead_m=ROUTE_MIN_AHEAD_M)
        if routed is None or self.parked[other]:
            return False
        edges = routed[0]
        other_edge, other_pos = self.where[other]
        for k, e in enumerate(edges):
            lo = pos if k == 0 else -math.inf
            hi = pos_m if k == len(edges) - 1 else math.inf
            if e == other_edge and lo < other_pos <= hi + margin_m:
                return True
        return False

    def stopped(self, agv: int) -> bool:
        """The AGV (and its follower) slower than the docking settle speed."""
        return self.fleet.stopped(agv, self.cfg.docking.settle_speed_mps)

    def remaining_m(self, agv: int) -> float:
        """Reference travel left to the driver's stop [m]."""
        return float(self.fleet.s_stop[agv] - self.fleet.s_vl[agv])

    def odometer_m(self, agv: int) -> float:
        return float(self.fleet.distance_m[agv])

    def odometers_m(self, agvs) -> np.ndarray:
        """Distances driven [m] of the AGVs `agvs` (index array), a copy."""
        return self.fleet.distance_m[agvs]

    def clear_to_unpark(self, agv: int, radius_m: float, shield: int | None = None) -> bool:
        """No other on-road AGV within `radius_m` of the AGV; with a `shield` (an AGV waiting
        behind it) only AGVs ahead of its rear count."""
        st = self.fleet.state
        others = ~self.parked
        others[agv] = False
        if shield is not None:
            others[shield] = False
        if not others.any():
            return True
        dx, dy = st.x_m[others] - st.x_m[agv], st.y_m[others] - st.y_m[agv]
        near = np.hypot(dx, dy) < radius_m
        if shield is not None:
            along = dx * np.cos(st.theta_rad[agv]) + dy * np.sin(st.theta_rad[agv])
            near &= along > -self.cfg.geometry.length_m
        return not near.any()

    def fault_since_s(self, agv: int) -> float | None:
        """Start of the AGV's current fault [s], None when it is in service."""
        t = self.fault_since_s_[agv]
        return None if np.isnan(t) else float(t)

    def agvs_in_fault(self) -> set[int]:
        """The AGVs in a fault now (faults begin and end before the director's update)."""
        return set(np.flatnonzero(~np.isnan(self.fault_since_s_)).tolist()) if self.faults else set()

    def log_fault_reassigned(self, agv: int) -> None:
        """The director gave the faulty AGV's task to others (faults.csv outcome)."""
        self.recorder.faults.reassigned(self.ids[agv])

    def halt(self, agv: int) -> None:
        """End a driver's trip where it stands (at rest, e.g. stopped by a fault): it rests there."""
        drv = self.drives.pop(agv, None)
        self._driving = None
        if drv is not None:
            self._last_route[agv] = drv.route
            self.where[agv] = self._edge_pos(drv.route, float(self.fleet.s_vl[agv]))
        self.reservations.release_all(agv)
        self.fleet.release(agv)

    def join(self, follower: int, leader: int | None) -> None:
        """A follower driving to its leader is not an obstacle to it (None: no longer joining)."""
        self.partner[follower] = -1 if leader is None else leader

    def couple(self, leader: int, follower: int) -> None:
        """Form the pair (both at rest): the follower tracks its leader from now on."""
        self.partner[follower] = -1
        self.fleet.couple(leader, follower)

    def split(self, leader: int, follower: int) -> None:
        """Uncouple a pair at rest: the follower drives itself again from where it stands."""
        self.fleet.uncouple(follower)
        self.place_follower_after_uncouple(leader, follower)

    # ------------------------------------------------------------------ poses
    def front_bumpers(self):
        """(ids, x, y, heading, speed) of every AGV's front bumper."""
        g = self.cfg.geometry
        st = self.fleet.st  # the live state: every array returned is new (the kernel moves the state on in place)
        reach = np.where(st.leader_of >= 0, g.wheelbase_m + g.front_overhang_m, g.front_overhang_m)
        heading = st.theta_rad.copy()
        return (self.ids, st.x_m + reach * np.cos(heading), st.y_m + reach * np.sin(heading), heading,
                st.speed_mps.copy())

    # ------------------------------------------------------------------ trips
    def route_to(self, agv: int, edge_id: str, stop_pos_m: float):
        """Route from the driver's resting place to `stop_pos_m` on `edge_id`: (route, s_start, s_stop)
        of its front axle, or None when there is no way."""
        edge, pos = self.where[agv]
        routed = self.router.route(edge, pos, edge_id, stop_pos_m, min_ahead_m=ROUTE_MIN_AHEAD_M)
        if routed is None:
            return None
        edges = routed[0]
        rp = self._route_path(edges)[0]
        return rp, pos, rp.edge_start_s_m[len(edges) - 1] + stop_pos_m

    def _route_path(self, edges) -> tuple[RoutePath, np.ndarray]:
        """The reference path of a route and its envelope bound (`_bound`), built once per route:
        the dispatcher prices about six trips per route it knows (49 routes for 283 prices in the
        small fleet's first 10 s). Read-only arrays, shared by every trip on the route."""
        key = tuple(edges)
        hit = self._paths.get(key)
        if hit is None:
            rp = self._spans_from_setbacks(route_path(self.net, edges, conflicts=self.conflicts, extend_m=20.0))
            bound = self._bound(rp)
            for a in (*vars(rp.path).values(), bound):
                a.setflags(write=False)
            hit = self._paths[key] = (rp, bound)
        return hit

    def _spans_from_setbacks(self, rp: RoutePath) -> RoutePath:
        """The route with each junction's reserved span starting where this fleet's units must
        wait for it (`network.clearance.entry_setbacks`) less the stop line: a unit holds the
        junction before it enters the area the turning bodies sweep, and waits outside it."""
        if not rp.junctions:
            return rp
        stop_line_m = self.cfg.yielding.stop_line_m
        ends = [(rp.edge_start_s_m[k] + self.net.getEdge(e).getLength(), e) for k, e in enumerate(rp.edges[:-1])]
        spans, shifts = [], []
        for junction, s_in, s_out in rp.junctions:
            _end, edge = min(ends, key=lambda ee: abs(ee[0] - s_in))  # the route's edge into it
            shift_m = self.entry_setbacks_m.get((junction, edge), stop_line_m) - stop_line_m
            spans.append((junction, s_in - shift_m, s_out))
            shifts.append(shift_m)
        self._span_shifts[rp.edges] = tuple(shifts)
        return replace(rp, junctions=tuple(spans))

    def _spans_ahead_of_start(self, rp: RoutePath, s_front_m: float) -> RoutePath:
        """A trip whose unit starts inside a junction's moved-back span but before the junction
        itself (docked, parked or placed there): that span starts just ahead of its front. Taken
        as already in it, the unit would get no stop line and drive into the junction another
        unit holds; now it asks for it, and stays where it is while another holds it."""
        shifts = self._span_shifts.get(rp.edges, ())
        spans = list(rp.junctions)
        moved = False
        for k, ((junction, s_in, s_out), shift_m) in enumerate(zip(spans, shifts)):
            if shift_m > 0.0 and s_in <= s_front_m < s_in + shift_m:
                spans[k] = (junction, s_front_m + 1e-6, s_out)
                moved = True
        return replace(rp, junctions=tuple(spans)) if moved else rp

    def _bound(self, rp: RoutePath) -> np.ndarray:
        """The envelope's static bound along the trip's path (`core.paths.speed_bound`)."""
        d = self.cfg.driving
        return speed_bound(rp.path, min(d.cruise_speed_mps, self.cfg.fleet.limits.speed_max_mps), d.lateral_accel_mps2,
                           d.yaw_accel_radps2)

    def _profile(self, rp: RoutePath, s_start_m: float, s_stop_m: float, paired: bool,
                 bound_mps: np.ndarray) -> np.ndarray:
        """The reference speed profile of a trip from rest at s_start to rest at s_stop (`drive`,
        and `drive_time_s` for the dispatcher) on the bound (`_bound`); a pair holds each bound
        until its follower is past."""
        d, limits = self.cfg.driving, self.cfg.fleet.limits
        return speed_profile(rp.path, s_stop_m, min(d.cruise_speed_mps, limits.speed_max_mps), d.accel_mps2,
                             d.decel_mps2, d.lateral_accel_mps2, speed_start_mps=0.0, s_start_m=s_start_m,
                             backend=self.cfg.fleet.backend, yaw_accel_radps2=d.yaw_accel_radps2,
                             trailing_m=self.cfg.fleet.spacing_m if paired else 0.0,
                             bound_mps=bound_mps)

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
        rp = self._spans_ahead_of_start(rp, s_start + self.cfg.geometry.front_overhang_m)
        bound = self._route_path(rp.edges)[1]  # the profile is built on it, and every command is capped by it
        profile = self._profile(rp, s_start, s_stop, paired=self.fleet.follower_of(agv) is not None, bound_mps=bound)
        self.fleet.assign_path(agv, rp.path, profile, s_start, s_stop, bound)
        if not np.isnan(self.fault_stop_m[agv]):
            self.fault_stop_m[agv] = s_start  # a faulty unit sent on stays where it is
        approach = approach_of(rp.path, s_stop - stop_offset_m)  # the box's centre stops offset behind
        self.drives[agv] = Drive(rp, point, s_stop, approach, t_s)
        self._driving = None
        return True

    def arrived(self, agv: int) -> bool:
        """The driver's reference has reached its stop (the AGVs may still be settling)."""
        f = self.fleet
        # the speed first: while driving it is not 0, and the rest is not looked at
        return agv in self.drives and f.v_vl[agv] == 0.0 and f.s_vl[agv] >= self.drives[agv].s_stop_m - 1e-6

    def settled(self, agv: int, since_s: float, t_s: float) -> bool:
        dk = self.cfg.docking
        return self.fleet.stopped(agv, dk.settle_speed_mps) or t_s - since_s >= dk.settle_timeout_s

    def park_here(self, agv: int) -> None:
        """End the driver's trip: it rests at its stop (and its follower behind it)."""
        drv = self.drives.pop(agv, None)
        self._driving = None
        if drv is not None:
            self._last_route[agv] = drv.route  # to place its follower when they split
            self.where[agv] = self._edge_pos(drv.route, drv.s_stop_m)
        self.reservations.release_all(agv)
        self.fleet.release(agv)

    @staticmethod
    def _edge_pos(route: RoutePath, s_m: float) -> tuple[str, float]:
        k = max(bisect.bisect_right(route.edge_start_s_m, s_m) - 1, 0)  # searchsorted's "right", on the tuple
        return route.edges[k], s_m - route.edge_start_s_m[k]

    def park(self, agv: int) -> None:
        """Take a resting AGV off the road: out of SUMO and of the traffic checks."""
        if not self.parked[agv]:
            self.bridge.remove_vehicle(self.ids[agv])
            self.parked[agv] = True

    def unpark(self, agv: int) -> None:
        """Put a parked AGV back on its lane (placed at its pose from the next step)."""
        if self.parked[agv]:
            self.bridge.add_vehicle(self.ids[agv], self.cfg.vehicle.type_id, [self.where[agv][0]], controlled=True)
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
    def log_docking(self, agv: int, point: HandoverPoint, t_s: float) -> dict:
        """Log the docking of the driver `agv` (and its follower) at `point` (`portsim.core.docking`)."""
        st = self.fleet.state
        follower = self.fleet.follower_of(agv)
        pose = lambda i: (st.x_m[i], st.y_m[i], st.theta_rad[i])  # noqa: E731
        row = docking_errors((point.x_m, point.y_m), point.heading_rad, pose(agv),
                             None if follower is None else pose(follower), self.cfg.geometry, self.cfg.fleet.spacing_m)
        row.update({"time_s": round(t_s, 3), "point_id": point.point_id, "approach": self.drives[agv].approach,
                    "leader_id": self.ids[agv],
                    "follower_id": "" if follower is None else self.ids[follower]})
        row["within_tol"] = within_tolerance(row, self.cfg.docking.pos_tol_m, self.cfg.docking.heading_tol_rad)
        return self.recorder.docking(row)

    # ------------------------------------------------------------------ traffic
    def _trips(self) -> tuple[np.ndarray, list]:
        """The drivers with a trip in the trips' order (`drives`' order) and their routes'
        junction spans, made again only after a trip starts or ends."""
        if self._driving is None:
            units = list(self.drives)
            self._driving = (np.array(units, dtype=np.int64), [self.drives[i].route.junctions for i in units])
        return self._driving

    def _update_traffic(self, xf, yf, hf) -> None:
        c, g, f = self.cfg, self.cfg.geometry, self.fleet
        y = c.yielding
        gap = f.traffic_gap(xf, yf, hf, self.partner, self.parked, g, y)
        units, spans = self._trips()
        on = f.active[units]  # the trips' order; the reservations serve the refused first
        if on.any():
            if not on.all():
                spans = [sp for sp, a in zip(spans, on.tolist()) if a]
                units = units[on]
            s_front = f.s_vl + g.front_overhang_m
            s_rear = s_front - np.where(f.st.follower >= 0, c.fleet.spacing_m + g.front_overhang_m + g.rear_overhang_m,
                                        g.length_m)
            stops = self.reservations.update_all(units, spans, s_front, s_rear, gap, y)
        else:
            stops = np.full(len(self.ids), np.inf)
        # the caps of the gap and of a junction's stop line apart: the tighter is why a unit waits (`traffic_hold`)
        self.hold_junction, self.hold_cap_mps, cap = traffic_caps(gap, stops, self.extra_cap, y, c.fleet.backend)
        self._stops_m = stops
        if self.faults:  # a faulty unit brakes to its stop at the fault deceleration, then stands
            faulty = ~np.isnan(self.fault_stop_m)  # stops are set only by faults
            if faulty.any():
                cap[faulty] = np.minimum(cap[faulty], braking_cap_mps(self.fault_stop_m[faulty] - f.s_vl[faulty],
                                                                      c.fault_settings.decel_mps2))
        f.speed_cap = cap

    def _driver(self, agv: int) -> int:
        """The AGV that drives `agv`'s unit: its leader when it follows one, else itself."""
        lead = int(self.fleet.leader_of[agv])
        return lead if lead >= 0 else agv

    def traffic_hold(self, agv: int) -> tuple[float, str]:
        """(speed cap [m/s], junction id) the traffic layer set on the AGV's unit (its driver's)
        this step: the junction whose stop line it is, "" when the gap ahead is the tighter; (inf,
        "") for a unit not driving."""
        drv = self._driver(agv)
        cap = float(self.hold_cap_mps[drv])
        if drv not in self.drives or not self.hold_junction[drv]:
            return cap, ""
        # the stop line is stop_line_m before the first junction it may not enter
        s_in_m = float(self.fleet.s_vl[drv]) + self.cfg.geometry.front_overhang_m + float(self._stops_m[drv]) + \
            self.cfg.yielding.stop_line_m
        spans = self.drives[drv].route.junctions
        return cap, min(spans, key=lambda sp: abs(sp[1] - s_in_m))[0] if spans else ""

    def speeds_mps(self, agvs) -> np.ndarray:
        """Speeds [m/s] of the AGVs `agvs` (index array) now: the trace the recorder keeps."""
        return self.fleet.st.speed_mps[agvs]

    # ------------------------------------------------------------------ faults
    def where_is(self, agv: int) -> str:
        """The road an AGV stands on (its driver's edge), "buffer" when parked."""
        if self.parked[agv]:
            return "buffer"
        drv = self._driver(agv)
        if drv in self.drives:
            return self._edge_pos(self.drives[drv].route, float(self.fleet.s_vl[drv]))[0]
        return self.where[drv][0]

    def _update_faults(self, t_s: float) -> None:
        """Faults that begin or end now (logged), and the stop of every unit with a faulty AGV."""
        if not self.faults:
            return
        now = np.zeros(len(self.ids), dtype=bool)
        now[[self.index[a] for a in active_faults(self.faults, t_s)]] = True
        was = ~np.isnan(self.fault_since_s_)
        log, st = self.recorder.faults, self.fleet.state
        for i in np.flatnonzero(now & ~was):
            self.fault_since_s_[i] = t_s
            log.begin(self.ids[i], t_s, self.where_is(i), st.x_m[i], st.y_m[i], self.director.task_of(self.ids[i]))
        for i in np.flatnonzero(was & ~now):
            self.fault_since_s_[i] = np.nan
            log.end(self.ids[i], t_s)
        f = self.fleet
        unit = np.zeros(len(self.ids), dtype=bool)  # drivers of a unit with a faulty AGV (a pair brakes as one)
        unit[np.where(f.leader_of[now] >= 0, f.leader_of[now], np.flatnonzero(now))] = True
        self.fault_stop_m[~unit] = np.nan
        new = unit & np.isnan(self.fault_stop_m)
        v = np.where(f.active[new], f.v_vl[new], 0.0)
        self.fault_stop_m[new] = f.s_vl[new] + braking_distance_m(v, self.cfg.fault_settings.decel_mps2)

    # ------------------------------------------------------------------ main loop
    def _on_road(self) -> tuple[np.ndarray | None, list[str]]:
        """(indices of the AGVs on the road, None when all are; their ids), made again only when
        `parked` changed."""
        key = self.parked.tobytes()
        if key != self._on_road_key:
            on = np.flatnonzero(~self.parked) if self.parked.any() else None
            self._on_road_key, self._on_road_cache = key, (on, self.ids if on is None else [self.ids[i] for i in on])
        return self._on_road_cache

    def _check_collisions(self, t_s: float, xf, yf, hf) -> None:
        """SUMO's collision list and our own body-outline overlap check of the AGVs on the road."""
        rec = self.recorder
        rec.sumo_collisions(t_s, self.bridge.collisions())
        on, ids = self._on_road()
        if on is not None:
            xf, yf, hf = xf[on], yf[on], hf[on]
        m = len(xf)
        for a, b, clearance in body_overlaps(xf, yf, hf, self._body_length_m[:m], self._body_width_m[:m],
                                             backend=self.cfg.fleet.backend):
            rec.collision(t_s, ids[a], ids[b], "outline", f"overlap {-clearance:.3f} m")

    def _place(self, xf, yf, hf, vf) -> None:
        on, ids = self._on_road()
        if on is None:
            self.bridge.place(ids, xf, yf, hf, speed_mps=vf)
        elif on.size:
            self.bridge.place(ids, xf[on], yf[on], hf[on], speed_mps=vf[on])

    def run(self, progress=None, record_poses: list | None = None) -> FleetResult:
        """Run to the configured duration. `record_poses`, if a list, gets (x, y, heading, speed)
        arrays of every placement (the benchmark replays them without control)."""
        import time

        c = self.cfg
        wall0 = time.perf_counter()
        ids, xf, yf, hf, vf = self.front_bumpers()
        for k, (vid, edge) in enumerate(zip(ids, self.start_edges)):
            if not self.parked[k]:
                self.bridge.add_vehicle(vid, c.vehicle.type_id, [edge], controlled=True)
        self._place(xf, yf, hf, vf)
        self.bridge.step()
        n_steps = int(round(c.duration_s / c.sumo_step_s))
        rec = self.recorder
        footprint_m2s = c.geometry.length_m * c.geometry.width_m * c.sumo_step_s
        self.t_s = 0.0
        rec.speeds(0.0, self.fleet.st.speed_mps)
        self.director.update(self, 0.0)
        for k in range(n_steps):
            self.fleet.advance(c.control_substeps)
            ids, xf, yf, hf, vf = self.front_bumpers()
            self._place(xf, yf, hf, vf)
            if record_poses is not None:
                record_poses.append((xf, yf, hf, vf))
            self.bridge.step()
            t_s = self.t_s = (k + 1) * c.sumo_step_s
            rec.road_area(len(self.ids) - int(np.count_nonzero(self.parked)), footprint_m2s)
            rec.speeds(t_s, self.fleet.st.speed_mps)
            self._check_collisions(t_s, xf, yf, hf)
            self._update_faults(t_s)
            self._update_traffic(xf, yf, hf)
            self.director.update(self, t_s)
            if rec.lanes_due(t_s):
                rec.lanes(t_s, self.bridge.lane_occupancy(self.lane_ids))
            if progress is not None:
                progress.update(c.sumo_step_s)
            signals.check()
        return rec.result(self.t_s, time.perf_counter() - wall0, self.director.stats(), ids=self.ids)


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

    def __init__(self, units, dwell_s: dict[str, float] | None = None):
        self.specs = tuple(units)
        self.units: list[_Unit] = []
        # handover time per point kind [s]; a kind without one (a parking spot) has none
        self.dwell_s = dict(DockingSettings().dwell_s if dwell_s is None else dwell_s)

    def parked_at_start(self) -> list[int]:
        return []  # fixed units start on the road

    def stats(self) -> dict:
        return {"units": len(self.units), "finished": sum(u.state == "finished" for u in self.units)}

    def task_of(self, agv_id: str) -> str:
        """A fixed unit's task is its mission cycle: the unit id."""
        return agv_id.split(".")[0]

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
        point = sim.points[spec.missions[unit.mission_k % len(spec.missions)]]
        unit.mission_k += 1
        offset = leader_stop_offset(spec.paired, sim.geometry, sim.spacing_m)
        if unit.target is point or not sim.drive(unit.agv, point, offset, t_s):
            unit.state = "finished"  # already there, or no way on (a dead end)
            sim.park_here(unit.agv)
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
                    sim.log_docking(unit.agv, unit.target, t_s)
                    unit.state, unit.t_state_s = "dwelling", t_s
            elif unit.state == "dwelling":
                if t_s - unit.t_state_s >= self.dwell_s.get(unit.target.kind, 0.0):
                    sim.park_here(unit.agv)
                    self._start(sim, unit, t_s)
