"""How far before a junction a vehicle must wait to be clear of the bodies turning through it.

A body is not its path: through a junction a long body's ends swing out of its lane, over the
stop lines of the other approaches (a 15 m AGV's 7.5 m front overhang on a left turn). A vehicle
waiting for the junction at a fixed stop line (`cosim.traffic.YieldSettings.stop_line_m`) can be
grazed by the one that holds it. `entry_setbacks` gives, per (junction, approach edge), the
distance before the junction's entry at which a waiting body (standing along its lane, its front
bumper there) keeps `margin_m` of clearance to every body of every movement through the junction
from the other approaches. The co-simulation moves that junction's reserved span back to it, so
a unit holds the junction before it enters the swept area and waits outside it.

The bodies are centre lines about a control point on the path, along the path's tangent there
(as `cosim.traffic`'s swept-path prediction moves them): a driver's front axle (front extent =
front overhang, rear extent = wheelbase + rear overhang) and, in a pair, a follower's rear axle.
Two bodies of width w are clear when their centre lines are at least w + margin apart: the
traffic layer's corridor (half of each width and the margin). Geometry from sumolib and `core.geometry`; no
SUMO, no vehicle layer.
"""
from __future__ import annotations

import numpy as np

from portsim.core.geometry import point_segment_distance, segment_distance
from portsim.network.net import lane_pose_at
from portsim.network.routes import route_path

SAMPLE_STEP_M = 0.5  # [m] between the bodies along a movement, and between the waiting places tried
SETBACK_MAX_M = 30.0  # [m] searched at most (the default request distance: a junction is asked for from there)


def _centre_lines(x, y, heading, front_m: float, rear_m: float) -> np.ndarray:
    """(K, 2, 2): front and rear ends of bodies about control points (x, y) along `heading`."""
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([np.stack([x + front_m * c, y + front_m * s], -1), np.stack([x - rear_m * c, y - rear_m * s], -1)], 1)


def movement_bodies(net, in_edge: str, out_edge: str, bodies, conflicts: set[str]) -> np.ndarray:
    """Centre lines (K, 2, 2) of every body (`bodies`: (front extent, rear extent) [m] about its
    control point) with its control point from the junction's entry to a body length past its
    exit, every SAMPLE_STEP_M, on the movement in_edge -> out_edge."""
    rp = route_path(net, [in_edge, out_edge], conflicts=conflicts)
    p = rp.path
    s_entry = rp.edge_start_s_m[0] + net.getEdge(in_edge).getLength()
    length_m = max(f + r for f, r in bodies)
    s = np.arange(s_entry, rp.edge_start_s_m[1] + length_m + 1e-9, SAMPLE_STEP_M)
    s = s[s <= p.s_m[-1]]
    x, y = np.interp(s, p.s_m, p.x_m), np.interp(s, p.s_m, p.y_m)
    heading = np.interp(s, p.s_m, np.unwrap(p.heading_rad))
    return np.concatenate([_centre_lines(x, y, heading, front, rear) for front, rear in bodies])


def entry_setbacks(net, conflicts: set[str], bodies, width_m: float, margin_m: float, stop_line_m: float,
                   setback_max_m: float = SETBACK_MAX_M) -> dict[tuple[str, str], float]:
    """(junction id, approach edge id) -> the distance [m] before the junction's entry (on the
    approach's lane 0) at which a waiting body's front bumper stands clear, for every conflict
    junction: `stop_line_m` where that is clear already; SAMPLE_STEP_M steps back from it
    otherwise, at most `setback_max_m` (or the lane's length less the body). The waiting body is
    the first of `bodies` (its whole length, front bumper first, along the lane)."""
    front0, rear0 = bodies[0]
    length0 = front0 + rear0
    corridor_m = width_m + margin_m
    out: dict[tuple[str, str], float] = {}
    for junction_id in sorted(conflicts):
        node = net.getNode(junction_id)
        approaches = [e for e in node.getIncoming() if e.getFunction() != "internal"]
        moves = {(e_in.getID(), e_out.getID()): movement_bodies(net, e_in.getID(), e_out.getID(), bodies, conflicts)
                 for e_in in approaches for e_out in e_in.getOutgoing()}
        for e_in in approaches:
            lane = e_in.getLane(0)
            lane_m = lane.getLength()
            others = [b for (a, _), b in moves.items() if a != e_in.getID()]
            d = np.arange(stop_line_m, min(setback_max_m, lane_m - length0) + 1e-9, SAMPLE_STEP_M)
            out[(junction_id, e_in.getID())] = stop_line_m
            if not others or not d.size:
                continue
            swept = np.concatenate(others)
            poses = np.array([lane_pose_at(lane, lane_m - k) for k in d])  # the front bumper's place
            waiting = _centre_lines(poses[:, 0], poses[:, 1], poses[:, 2], 0.0, length0)
            near = point_segment_distance(poses[0, :2], swept[:, 0], swept[:, 1]) <= d[-1] + length0 + corridor_m
            swept = swept[near]
            if not swept.size:
                continue
            gap = segment_distance(waiting[:, None, 0], waiting[:, None, 1], swept[None, :, 0], swept[None, :, 1])
            k = np.flatnonzero(gap.min(axis=1) >= corridor_m - 1e-9)  # (a touch of rounding: clear)
            out[(junction_id, e_in.getID())] = float(d[k[0]]) if k.size else float(d[-1])
    return out
