"""`portsim net check`: is a network (drawn in netedit, imported with netconvert, or generated)
fit for portsim's fleets? Pure sumolib + numpy; the report is a value, printing is the CLI's.

Checks, in this order (the first failure of a kind is what the CLI names):

1. **Reachability.** Every handover point reaches every other point and a buffer stretch, and
   every buffer stretch reaches every point, along one-way lanes (sumolib's shortest path over
   the lanes' connections, as the co-simulation routes).
2. **Lane widths.** Every lane (junction lanes included) at least `min_lane_width_m`: the widest
   vehicle plus a lateral margin.
3. **Corners.** On every route between those places, the tightest radius of the reference path
   the controllers track (`portsim.network.routes.route_path`: the lane centre lines, resampled
   and smoothed over 3 m as the controllers see them) against the small AGV's minimum turning
   radius (wheelbase / tan(max steering)): tighter is an error naming the edge or junction. Tighter
   than `pair_preferred_radius_m` (a pair's follower tracks its leader's path; the formation
   controller keeps its errors small above about 15 m) is listed as a warning.
4. **Handover footprints.** On every route to a handover point, the reference path is straight
   (it turns by at most `FOOTPRINT_TURN_MAX_RAD`) under the longest docked carrier, centred on the
   container's set-down point: a pair (control points `spacing_m` apart and two overhangs) or a
   15 m AGV (7.5 m each side with the defaults). On a bend a pair's two AGVs cannot both stand on
   the path, so it docks metres off (0.9 m measured on a 20 m arc) while a 15 m AGV docks within
   tolerance.
5. **Zones.** Every lane's edge names its zone (`portsim.network.zones`: the `zone` param); a
   lane without one would be counted apart from every zone in the KPIs.
6. **Buffer room.** Bays in the `[[buffer]]` stretches for each fleet (spot pitch = vehicle length
   + gap) against the fleet's size; on a network without stretches, the depot slots a run
   generates (`portsim net check` fills them in: `terminal.spots.depot_slots` is a layer up).

`portsim run` makes checks 1-4 too, with its scenario's vehicles (`CheckReport.fit_error`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from portsim.network.net import (BufferStretch, HandoverPoint, load_buffers, load_handover_points, load_net,
                                 require_net_file)
from portsim.network.routes import Router, conflict_junctions, route_path
from portsim.network.zones import ZONE_PARAM, network_lanes, unzoned_lanes, zone_names

SMALL_AGV_WHEELBASE_M = 5.0  # [m] seed paper
SMALL_AGV_STEER_MAX_DEG = 35.0  # [deg] seed paper's steering limit
PAIR_PREFERRED_RADIUS_M = 15.0  # [m] below this a pair's follower tracking errors grow (README)
LATERAL_MARGIN_M = 0.25  # [m] each side of the widest vehicle
MIN_LANE_WIDTH_M = 3.0 + 2 * LATERAL_MARGIN_M  # [m] the 15 m AGV's 3.0 m and the margins
# [m] half the longest docked carrier with the defaults: the 15 m AGV (a pair: its control points,
# the leader's front axle and the follower's rear axle, 12.2 m apart, and two 0.6 m overhangs)
DOCKED_HALF_SPAN_M = 0.5 * max(12.2 + 2 * 0.6, 15.0)
FOOTPRINT_TURN_MAX_RAD = 0.02  # [rad] the bound a pair's start must meet (`terminal.scenario`)


@dataclass(frozen=True)
class FleetRoom:
    name: str  # "small" | "single"
    n_vehicles: int
    vehicle_length_m: float
    pitch_m: float  # [m] bay pitch along a stretch


@dataclass(frozen=True)
class RouteCorner:
    origin: str
    target: str
    radius_m: float  # tightest radius on the route
    where: str  # "edge E" or "junction J" where it is


@dataclass(frozen=True)
class BentFootprint:
    point: str
    origin: str  # the route's start
    turn_rad: float  # the path's heading change under the docked carrier


@dataclass
class CheckReport:
    network: str
    n_points: int
    n_buffer_stretches: int
    unreachable: list[tuple[str, str]] = field(default_factory=list)
    narrow_lanes: list[tuple[str, float]] = field(default_factory=list)  # (lane id, width)
    min_lane_width_m: float = math.nan  # the narrowest lane's
    lane_width_needed_m: float = MIN_LANE_WIDTH_M
    corners: list[RouteCorner] = field(default_factory=list)  # one per checked route
    small_min_radius_m: float = math.nan  # the tightest radius the fleets steer
    min_radius_of: str = "the small AGV's"  # whose it is
    pair_preferred_radius_m: float = PAIR_PREFERRED_RADIUS_M
    bent: list[BentFootprint] = field(default_factory=list)  # routes whose point is on a bend
    docked_half_span_m: float = DOCKED_HALF_SPAN_M
    room: list[tuple[FleetRoom, int]] = field(default_factory=list)  # (fleet, bays)
    room_where: str = "buffer"  # "depot": no [[buffer]], the room is the run's generated depot slots
    zones: dict[str, float] = field(default_factory=dict)  # zone -> lane metres
    unzoned: list[str] = field(default_factory=list)  # lanes whose edge names no zone

    @property
    def tightest(self) -> RouteCorner | None:
        return min(self.corners, key=lambda c: c.radius_m, default=None)

    @property
    def too_tight(self) -> list[RouteCorner]:
        return [c for c in self.corners if c.radius_m < self.small_min_radius_m]

    @property
    def short_of_room(self) -> list[tuple[FleetRoom, int]]:
        return [(f, n) for f, n in self.room if n < f.n_vehicles]

    def fit_error(self) -> str | None:
        """Checks 1-4 (what `portsim run` requires): one line naming the first failing point, lane
        or edge; None when they pass."""
        if self.unreachable:
            a, b = self.unreachable[0]
            return f"{self.network}: {a} cannot reach {b} ({len(self.unreachable)} unreachable pairs)"
        if self.narrow_lanes:
            lane, w = min(self.narrow_lanes, key=lambda lw: (lw[1], lw[0].startswith(":")))  # an edge's before a junction's
            n = len(self.narrow_lanes)
            return (f"{self.network}: lane {lane} is {w:.2f} m wide, below {self.lane_width_needed_m:g} m (the widest "
                    f"AGV and {LATERAL_MARGIN_M:g} m each side)" + (f"; {n - 1} more lane{'s' * (n > 2)} too narrow" if n > 1 else ""))
        if self.too_tight:
            c = min(self.too_tight, key=lambda c: c.radius_m)
            return (f"{self.network}: {c.where}: radius {c.radius_m:.1f} m on the route {c.origin} -> {c.target} "
                    f"is below {self.min_radius_of} minimum {self.small_min_radius_m:.2f} m")
        if self.bent:
            b = max(self.bent, key=lambda b: b.turn_rad)
            return (f"{self.network}: point {b.point}: the path from {b.origin} turns {b.turn_rad:.2f} rad under a "
                    f"docked carrier ({2 * self.docked_half_span_m:.1f} m about pos_m); a handover needs a straight "
                    "stretch: move the point or straighten the lane")
        return None

    def first_error(self) -> str | None:
        """One line naming the first failing point, lane, edge or fleet; None when all pass."""
        fit = self.fit_error()
        if fit is not None:
            return fit
        if self.unzoned:
            return (f"{self.network}: lane {self.unzoned[0]} has no zone ({len(self.unzoned)} lanes without one; "
                    f"give each edge <param key=\"{ZONE_PARAM}\" value=\"...\"/> in the sources and rebuild)")
        if self.short_of_room:
            f, n = self.short_of_room[0]
            if self.room_where == "depot":
                return (f"{self.network}: the depot (no [[buffer]]: slots on the edges without a handover point) holds "
                        f"{n} slots for the {f.name} fleet's {f.n_vehicles} AGVs")
            return f"{self.network}: buffer holds {n} bays for the {f.name} fleet's {f.n_vehicles} AGVs"
        return None

    def lines(self) -> list[str]:
        out = [f"network {self.network}: {self.n_points} handover points, {self.n_buffer_stretches} buffer stretches"]
        n_routes = len(self.corners) + len(self.unreachable)
        out.append(f"reachability: {n_routes - len(self.unreachable)} of {n_routes} routes exist"
                   + ("" if not self.unreachable else "; unreachable: " + ", ".join(f"{a} -> {b}" for a, b in self.unreachable[:5])))
        out.append(f"lane widths: narrowest {self.min_lane_width_m:.2f} m (need >= {self.lane_width_needed_m:g} m)"
                   + ("" if not self.narrow_lanes else f"; too narrow: {', '.join(l for l, _ in self.narrow_lanes[:5])}"))
        t = self.tightest
        if t is not None:
            out.append(f"corners: tightest radius {t.radius_m:.1f} m at {t.where} ({t.origin} -> {t.target}); "
                       f"small AGV minimum {self.small_min_radius_m:.2f} m, pair preferred >= {self.pair_preferred_radius_m:g} m")
            below: dict[str, float] = {}
            for c in self.corners:
                if c.radius_m < self.pair_preferred_radius_m:
                    below[c.where] = min(below.get(c.where, math.inf), c.radius_m)
            for where, r in sorted(below.items(), key=lambda kv: kv[1]):
                tag = "ERROR" if r < self.small_min_radius_m else "below the pair's preferred radius"
                out.append(f"  {where}: {r:.1f} m ({tag})")
        if self.n_points:
            out.append(f"handover footprints: {'straight' if not self.bent else 'BENT'} under a docked carrier "
                       f"({2 * self.docked_half_span_m:.1f} m, at most {FOOTPRINT_TURN_MAX_RAD:g} rad)"
                       + ("" if not self.bent else "; " + ", ".join(sorted({f"{b.point} {b.turn_rad:.2f} rad" for b in self.bent}))))
        out.append("zones: " + ", ".join(f"{z} {m:.0f} m" for z, m in self.zones.items())
                   + ("" if not self.unzoned else f"; lanes without a zone: {', '.join(self.unzoned[:5])}"
                      + (f" and {len(self.unzoned) - 5} more" if len(self.unzoned) > 5 else "")))
        for f, n in self.room:
            if self.room_where == "depot":
                out.append(f"depot room (no [[buffer]]), {f.name} fleet: {n} generated slots for {f.n_vehicles} AGVs: "
                           f"{'ok' if n >= f.n_vehicles else 'TOO FEW'}")
                continue
            out.append(f"buffer room, {f.name} fleet: {n} bays ({f.vehicle_length_m:g} m AGVs, {f.pitch_m:g} m pitch) "
                       f"for {f.n_vehicles} AGVs: {'ok' if n >= f.n_vehicles else 'TOO FEW'}")
        err = self.first_error()
        out.append("result: ok" if err is None else f"result: FAILED: {err}")
        return out


def small_agv_min_radius_m(wheelbase_m: float = SMALL_AGV_WHEELBASE_M, steer_max_deg: float = SMALL_AGV_STEER_MAX_DEG) -> float:
    """[m] the tightest circle a kinematic bicycle can drive: wheelbase / tan(max steering)."""
    return wheelbase_m / math.tan(math.radians(steer_max_deg))


def buffer_bays(stretches: list[BufferStretch], vehicle_length_m: float, pitch_m: float) -> int:
    return sum(len(s.spots(pitch_m, vehicle_length_m)) for s in stretches)


def _locate(net, rp, s_m: float) -> str:
    """'edge E' when arc length s_m lies on a normal edge of the route, else 'junction J'."""
    for k, e in enumerate(rp.edges):
        start = rp.edge_start_s_m[k]
        if start - 1e-6 <= s_m <= start + net.getEdge(e).getLength() + 1e-6:
            return f"edge {e}"
        if k + 1 < len(rp.edges) and s_m < rp.edge_start_s_m[k + 1]:
            return f"junction {net.getEdge(e).getToNode().getID()}"
    return f"edge {rp.edges[-1]}"


def _places(points: list[HandoverPoint], stretches: list[BufferStretch]) -> list[tuple[str, str, float]]:
    """(name, edge id, position [m]) of every point and the middle of every buffer stretch."""
    out = [(p.point_id, p.edge_id, p.pos_m) for p in points]
    out += [(f"buffer {s.edge_id}", s.edge_id, 0.5 * (s.start_m + s.end_m)) for s in stretches]
    return out


def unreachable_pairs(net, points: list[HandoverPoint], stretches: list[BufferStretch], router: Router | None = None,
                      ) -> list[tuple[str, str]]:
    """(from, to) of every trip between the places (points, buffer stretches) with no route: the
    reachability check alone, cheap enough to run before a simulation (`portsim run`)."""
    router = Router.for_points(net, points) if router is None else router
    places = _places(points, stretches)
    point_names = {p.point_id for p in points}
    out = []
    for a, a_edge, a_pos in places:
        for b, b_edge, b_pos in places:
            if a == b or (a not in point_names and b not in point_names):
                continue  # buffer to buffer is not a trip anyone makes
            if router.route(a_edge, a_pos, b_edge, b_pos) is None:
                out.append((a, b))
    return out


def footprint_turn_rad(rp, s_m: float, half_span_m: float) -> float:
    """[rad] how far the heading of route path `rp` swings over [s_m - half_span_m, s_m + half_span_m]
    (clipped to the path)."""
    path = rp.path
    w = (path.s_m >= s_m - half_span_m) & (path.s_m <= s_m + half_span_m)
    if w.sum() < 2:
        return 0.0
    heading = np.unwrap(path.heading_rad[w])
    return float(heading.max() - heading.min())


def check_network(network_dir: Path | str, fleets: list[FleetRoom] = (), small_min_radius_m: float | None = None,
                  pair_preferred_radius_m: float = PAIR_PREFERRED_RADIUS_M, net=None,
                  lane_width_needed_m: float = MIN_LANE_WIDTH_M, docked_half_span_m: float = DOCKED_HALF_SPAN_M,
                  points: list[HandoverPoint] | None = None, min_radius_of: str = "the small AGV's") -> CheckReport:
    """Every check above; `small_min_radius_m` is the tightest radius the fleets can steer (the
    small AGV's by default), the other bounds default to the shipped vehicles'."""
    network_dir = Path(network_dir)
    net = load_net(require_net_file(network_dir)) if net is None else net
    points = load_handover_points(network_dir, net) if points is None else points
    stretches = load_buffers(network_dir, net)
    rep = CheckReport(network_dir.name, len(points), len(stretches),
                      small_min_radius_m=small_agv_min_radius_m() if small_min_radius_m is None else small_min_radius_m,
                      pair_preferred_radius_m=pair_preferred_radius_m, lane_width_needed_m=lane_width_needed_m,
                      docked_half_span_m=docked_half_span_m, min_radius_of=min_radius_of)
    widths = [(lane.getID(), lane.getWidth()) for e in net.getEdges(withInternal=True) for lane in e.getLanes()]
    rep.min_lane_width_m = min(w for _l, w in widths)
    rep.narrow_lanes = [(lane, w) for lane, w in widths if w < lane_width_needed_m - 1e-9]
    conflicts = conflict_junctions(net)
    router = Router.for_points(net, points)  # the co-simulation's route choice
    rep.unreachable = unreachable_pairs(net, points, stretches, router)
    places = _places(points, stretches)
    point_names = {p.point_id for p in points}
    for a, a_edge, a_pos in places:
        for b, b_edge, b_pos in places:
            if a == b or (a not in point_names and b not in point_names) or (a, b) in rep.unreachable:
                continue  # buffer to buffer is not a trip anyone makes
            routed = router.route(a_edge, a_pos, b_edge, b_pos)
            edges = routed[0]
            rp = route_path(net, edges, conflicts=conflicts)
            s0 = a_pos
            s1 = rp.edge_start_s_m[-1] + b_pos
            if b in point_names:
                turn = footprint_turn_rad(rp, s1, docked_half_span_m)
                if turn > FOOTPRINT_TURN_MAX_RAD:
                    rep.bent.append(BentFootprint(b, a, turn))
            path = rp.path
            w = (path.s_m >= s0) & (path.s_m <= s1)
            if w.sum() < 2:
                continue
            kappa = np.abs(path.curvature_per_m[w])
            k = int(np.argmax(kappa))
            radius = math.inf if kappa[k] <= 1e-9 else 1.0 / float(kappa[k])
            rep.corners.append(RouteCorner(a, b, radius, _locate(net, rp, float(path.s_m[w][k]))))
    lengths, zones = network_lanes(net, str(network_dir))
    rep.unzoned = unzoned_lanes(zones)
    rep.zones = {z: sum(lengths[l] for l, zz in zones.items() if zz == z) for z in zone_names(zones)}
    for f in fleets:
        rep.room.append((f, buffer_bays(stretches, f.vehicle_length_m, f.pitch_m)))
    return rep
