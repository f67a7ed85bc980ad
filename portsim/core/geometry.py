"""Planar geometry of AGV bodies: outlines, signed clearance, pose conversions.

Pure numpy, vectorised over the leading axis. Angles in radians, maths convention
(0 = +x, counter-clockwise) unless a name says `nav_deg` (SUMO: 0 = north, clockwise).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


def wrap_angle(angle_rad):
    """Wrap to [-pi, pi)."""
    return (np.asarray(angle_rad) + np.pi) % (2.0 * np.pi) - np.pi


def offset_along_heading(x_m, y_m, theta_rad, offset_m):
    """Point `offset_m` ahead (negative: behind) of (x, y) along the heading."""
    return x_m + offset_m * np.cos(theta_rad), y_m + offset_m * np.sin(theta_rad)


def body_corners(x_m, y_m, theta_rad, rear_ext_m, front_ext_m, width_m):
    """Corners (..., 4, 2) of a rectangle around a reference point on the body axis.

    The body reaches `front_ext_m` ahead of the reference point and `rear_ext_m` behind it
    (both positive lengths). Corner order is counter-clockwise.
    """
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    th = np.asarray(theta_rad, dtype=float)
    c, s = np.cos(th), np.sin(th)
    half_w = 0.5 * np.asarray(width_m, dtype=float)
    front = np.asarray(front_ext_m, dtype=float)
    rear = -np.asarray(rear_ext_m, dtype=float)
    local = np.stack(
        [
            np.stack(np.broadcast_arrays(rear, -half_w), axis=-1),
            np.stack(np.broadcast_arrays(front, -half_w), axis=-1),
            np.stack(np.broadcast_arrays(front, half_w), axis=-1),
            np.stack(np.broadcast_arrays(rear, half_w), axis=-1),
        ],
        axis=-2,
    )  # (..., 4, 2) in the body frame
    lx, ly = local[..., 0], local[..., 1]
    cx, cy, xx, yy = c[..., None], s[..., None], x[..., None], y[..., None]
    return np.stack([xx + cx * lx - cy * ly, yy + cy * lx + cx * ly], axis=-1)


def point_segment_distance(p, a, b):
    """Distance from points p (..., 2) to segments a-b (..., 2)."""
    ab = b - a
    t = np.einsum("...i,...i->...", p - a, ab) / np.maximum(np.einsum("...i,...i->...", ab, ab), 1e-300)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1)


def segment_distance(a0, a1, b0, b1):
    """Distances between segments a0-a1 and b0-b1 (broadcast, (..., 2)): 0 where they cross."""
    d = np.minimum(np.minimum(point_segment_distance(a0, b0, b1), point_segment_distance(a1, b0, b1)),
                   np.minimum(point_segment_distance(b0, a0, a1), point_segment_distance(b1, a0, a1)))

    def side(p, q, r):  # the sign of (q - p) x (r - p)
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    crossing = (side(a0, a1, b0) * side(a0, a1, b1) < 0) & (side(b0, b1, a0) * side(b0, b1, a1) < 0)
    return np.where(crossing, 0.0, d)


def _sat_separation(poly_a, poly_b):
    """Largest separation over the edge normals of both convex polygons (..., K, 2).

    Negative when they overlap: then minus the smallest penetration depth.
    """
    best = None
    for poly in (poly_a, poly_b):
        edges = np.roll(poly, -1, axis=-2) - poly
        normals = np.stack([edges[..., 1], -edges[..., 0]], axis=-1)
        normals = normals / np.linalg.norm(normals, axis=-1, keepdims=True)
        proj_a = np.einsum("...kd,...md->...km", normals, poly_a)  # (..., K edges, M vertices)
        proj_b = np.einsum("...kd,...md->...km", normals, poly_b)
        gap = np.maximum(proj_b.min(-1) - proj_a.max(-1), proj_a.min(-1) - proj_b.max(-1))
        sep = gap.max(-1)
        best = sep if best is None else np.maximum(best, sep)
    return best


def polygon_clearance(poly_a, poly_b):
    """Signed clearance between convex polygons (..., K, 2): gap in m, negative = overlap depth.

    Separated: exact Euclidean distance (min over vertex-to-edge distances both ways).
    Overlapping: minus the minimum translation distance along an edge normal (SAT).
    """
    poly_a = np.asarray(poly_a, dtype=float)
    poly_b = np.asarray(poly_b, dtype=float)
    sep = _sat_separation(poly_a, poly_b)
    dists = []
    for p, q in ((poly_a, poly_b), (poly_b, poly_a)):
        a = q
        b = np.roll(q, -1, axis=-2)
        # every vertex of p against every edge of q
        d = point_segment_distance(p[..., :, None, :], a[..., None, :, :], b[..., None, :, :])
        dists.append(d.reshape(*d.shape[:-2], -1).min(-1))
    exact = np.minimum(dists[0], dists[1])
    return np.where(sep > 0.0, exact, sep)


def math_to_nav_deg(theta_rad):
    """Maths heading (rad, 0 = east, CCW) -> SUMO navigational angle (deg, 0 = north, CW), in [0, 360)."""
    return np.mod(90.0 - np.degrees(theta_rad), 360.0)


def nav_deg_to_math(angle_nav_deg):
    """SUMO navigational angle (deg) -> maths heading (rad) in [-pi, pi)."""
    return wrap_angle(np.radians(90.0 - np.asarray(angle_nav_deg, dtype=float)))


# --- SUMO pose conversions and whole-fleet overlap check (used by portsim.sumo.bridge) ---


def rear_axle_to_front_bumper(x_m, y_m, theta_rad, wheelbase_m, front_overhang_m):
    """Rear-axle pose (kinematic-model reference) -> SUMO pose (front-bumper centre, nav degrees).

    The front bumper lies `wheelbase_m + front_overhang_m` ahead of the rear-axle centre along
    the heading. Returns (x_front_m, y_front_m, angle_nav_deg).
    """
    theta = np.asarray(theta_rad, dtype=float)
    xf, yf = offset_along_heading(
        np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float), theta,
        np.asarray(wheelbase_m, dtype=float) + np.asarray(front_overhang_m, dtype=float),
    )
    return xf, yf, math_to_nav_deg(theta)


def front_bumper_to_rear_axle(x_front_m, y_front_m, angle_nav_deg, wheelbase_m, front_overhang_m):
    """Inverse of `rear_axle_to_front_bumper`: SUMO pose -> (x_m, y_m, theta_rad) of the rear axle."""
    theta = nav_deg_to_math(angle_nav_deg)
    x, y = offset_along_heading(
        np.asarray(x_front_m, dtype=float), np.asarray(y_front_m, dtype=float), theta,
        -(np.asarray(wheelbase_m, dtype=float) + np.asarray(front_overhang_m, dtype=float)),
    )
    return x, y, theta


@lru_cache(maxsize=16)
def _pair_index(n: int):
    """Every pair (i, j), i < j, of n bodies: built once per fleet size (np.triu_indices was half
    the cost of the overlap check when rebuilt every step)."""
    ii, jj = np.triu_indices(n, k=1)
    ii.setflags(write=False)
    jj.setflags(write=False)
    return ii, jj


def body_overlaps(x_front_m, y_front_m, heading_rad, lengths_m, widths_m, pairs_exempt=()):
    """Every pair (i, j, clearance_m), i < j, whose rectangular outlines overlap (clearance < 0).

    Poses are SUMO's: front-bumper centre and heading (maths radians); the body reaches
    `lengths_m` behind the bumper. `pairs_exempt` lists (i, j) pairs to skip in either order
    (e.g. the two halves of a mechanically coupled pair). Touching (clearance == 0) is not an
    overlap. All pairs are prefiltered by bounding circles, then the survivors go through
    `polygon_clearance` in one vectorised call. The compiled twin is `portsim.core.kernel.body_overlaps`
    (through `portsim.cosim.traffic.body_overlaps`).
    """
    x = np.atleast_1d(np.asarray(x_front_m, dtype=float))
    y = np.atleast_1d(np.asarray(y_front_m, dtype=float))
    th = np.atleast_1d(np.asarray(heading_rad, dtype=float))
    n = x.shape[0]
    length = np.broadcast_to(np.asarray(lengths_m, dtype=float), (n,))
    width = np.broadcast_to(np.asarray(widths_m, dtype=float), (n,))
    if n < 2:
        return []
    # bounding circle: centred on the body centre, radius = half the diagonal
    cx, cy = offset_along_heading(x, y, th, -0.5 * length)
    radius = 0.5 * np.hypot(length, width)
    ii, jj = _pair_index(n)
    close = np.hypot(cx[ii] - cx[jj], cy[ii] - cy[jj]) < radius[ii] + radius[jj]
    if pairs_exempt:
        exempt = {(min(int(a), int(b)), max(int(a), int(b))) for a, b in pairs_exempt}
        close &= np.array([(int(a), int(b)) not in exempt for a, b in zip(ii, jj)], dtype=bool)
    ii, jj = ii[close], jj[close]
    if ii.size == 0:
        return []
    corners = body_corners(x, y, th, length, 0.0, width)  # (n, 4, 2), front bumper = reference
    clearance = polygon_clearance(corners[ii], corners[jj])
    hit = clearance < 0.0
    return [(int(i), int(j), float(c)) for i, j, c in zip(ii[hit], jj[hit], clearance[hit])]


@dataclass(frozen=True)
class BodyGeometry:
    """One small AGV's body about its axles (the paper simulation and the co-simulation)."""

    wheelbase_m: float = 5.0  # [m]
    front_overhang_m: float = 0.6  # [m]
    rear_overhang_m: float = 0.6  # [m]
    width_m: float = 2.5  # [m]

    @property
    def length_m(self) -> float:
        return self.wheelbase_m + self.front_overhang_m + self.rear_overhang_m

    def leader_extents(self):
        """(rear, front) reach of the body from the leader's control point (front axle)."""
        return self.wheelbase_m + self.rear_overhang_m, self.front_overhang_m

    def follower_extents(self):
        """(rear, front) reach of the body from the follower's control point (rear axle)."""
        return self.rear_overhang_m, self.wheelbase_m + self.front_overhang_m
