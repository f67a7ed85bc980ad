"""Docking errors: where a lone AGV's or a pair's container ends up against a handover point.

Pure functions of poses (control points: a lone AGV's or leader's front axle, a follower's rear
axle). The container of a pair rests on both AGVs: its centre is midway between the two control
points and its heading is the line from the follower's to the leader's. A lone AGV carries its
container centred on its body (`body_centre_behind_front_axle_m`: half a wheelbase behind the front
axle of the small AGV; a wheelbase for the 15 m AGV's equivalent bicycle, `portsim.core.vehicle`).
"""
from __future__ import annotations

import math

from portsim.core.geometry import BodyGeometry, wrap_angle


def leader_stop_offset(paired: bool, body: BodyGeometry, spacing_m: float) -> float:
    """Leader front axle ahead of the container centre: half the 40 ft span L_lvf for a pair; for a
    lone AGV its body's centre, where its container sits [m]."""
    return 0.5 * spacing_m if paired else body_centre_behind_front_axle_m(body)


def body_centre_behind_front_axle_m(body: BodyGeometry) -> float:
    """[m] from the front axle back to the middle of the body (half the wheelbase when the
    overhangs are equal)."""
    return 0.5 * body.wheelbase_m + 0.5 * (body.rear_overhang_m - body.front_overhang_m)


def docking_errors(point_xy_m: tuple[float, float], point_heading_rad: float, leader_pose: tuple[float, float, float],
                   follower_pose: tuple[float, float, float] | None, body: BodyGeometry, spacing_m: float) -> dict:
    """Errors of one docking against the point's pose.

    Returns pos_err_m and heading_err_rad of the container centre, leader_* (front axle against
    its target, offset ahead of the point), and for a pair follower_* (rear axle against its
    target, L_lvf behind the leader's), gap_m between the two bodies and gap_err_m against the
    nominal gap; NaN for a lone AGV.
    """
    px, py = point_xy_m
    ch, sh = math.cos(point_heading_rad), math.sin(point_heading_rad)
    paired = follower_pose is not None
    offset = leader_stop_offset(paired, body, spacing_m)
    lx, ly, lth = (float(v) for v in leader_pose)
    row = {"leader_pos_err_m": math.hypot(lx - (px + offset * ch), ly - (py + offset * sh)),
           "leader_heading_err_rad": float(wrap_angle(lth - point_heading_rad))}
    if paired:
        fx, fy, fth = (float(v) for v in follower_pose)
        back = spacing_m - offset
        cx, cy = 0.5 * (lx + fx), 0.5 * (ly + fy)
        heading = math.atan2(ly - fy, lx - fx)
        reach = 2.0 * (body.wheelbase_m + body.rear_overhang_m)  # leader's rear + follower's front reach
        gap = math.hypot(lx - fx, ly - fy) - reach
        row.update({"follower_pos_err_m": math.hypot(fx - (px - back * ch), fy - (py - back * sh)),
                    "follower_heading_err_rad": float(wrap_angle(fth - point_heading_rad)),
                    "gap_m": gap, "gap_err_m": gap - (spacing_m - reach)})
    else:
        cx, cy, heading = lx - offset * math.cos(lth), ly - offset * math.sin(lth), lth
        row.update({"follower_pos_err_m": math.nan, "follower_heading_err_rad": math.nan,
                    "gap_m": math.nan, "gap_err_m": math.nan})
    row["pos_err_m"] = math.hypot(cx - px, cy - py)
    row["heading_err_rad"] = float(wrap_angle(heading - point_heading_rad))
    return row


def within_tolerance(row: dict, pos_tol_m: float, heading_tol_rad: float) -> bool:
    return bool(row["pos_err_m"] <= pos_tol_m and abs(row["heading_err_rad"]) <= heading_tol_rad)
